//! The gripper's two blades as rapier (parry) shapes, and what they touch: the wire of the
//! needle and the grape.
//!
//! The blades are the needle driver's jaws: two boxes hinged on the jaw's x axis
//! `hinge_behind` behind the grasp point (the instrument's tip), each turned away from the
//! other by half the opening, so that they close in the jaw's y–z plane and a wire along x
//! between them is clamped. They reach `blade_length` from the hinge, past the grasp point
//! (a wire held "1 mm inside the jaws"). Their contacts are penalty springs computed here
//! (rapier's solver has no say in them: the jaws are kinematic, the grape is fixed, the held
//! needle is kinematic too), so that each contact's force reaches the rod of the arm that
//! presses as a tip load, and the needle or the grape on the other side:
//! - blade on wire, `wire_stiffness` (a needle driver's tungsten-carbide inserts on a steel
//!   wire, the ~2000 N/m of [`GraspSpec`](super::GraspSpec)'s firm grasp);
//! - blade on grape, `tissue_stiffness` (a blunt 2 mm blade indenting a grape's flesh); a press
//!   beyond `bruise_force` bruises the grape: its indentation past that point is tissue damage,
//!   reported with the tear.
//!
//! Shapes are placed in the jaw's frame and measured in millimetres for the query: parry
//! computes in `f32` with tolerances made for shapes of about a unit (in metres its GJK/EPA
//! missed a 0.1 mm overlap of a blade and the wire), as rapier's `length_unit` is for.

use crate::SimError;
use crate::rod::Wrench;
use ctwin_geometry::Pose;
use nalgebra::{Point3, Rotation3, Vector3};
use rapier3d::math::{Pose as RPose, Rotation as RRotation, Vector as RVector};
use rapier3d::parry::query;
use rapier3d::parry::shape::{Ball, Cuboid};
use serde::{Deserialize, Serialize};

/// The blades and their contacts. Defaults from the instrument the renderer draws (the jaws
/// start 5.1 mm behind the tip): blades 6.1 mm long (1 mm past the grasp point), 2 mm wide,
/// 0.8 mm thick; 2000 N/m on the wire, 1000 N/m on the grape, which bruises beyond 0.5 N
/// (texture analysers break grape skin at tenths of a newton with a 2 mm probe).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JawSpec {
    /// Distance of the blades' hinge behind the grasp point, along the jaw's −z (m).
    pub hinge_behind: f64,
    /// Length of a blade from its hinge (m).
    pub blade_length: f64,
    /// Width of a blade along the jaw's x, the hinge axis (m).
    pub blade_width: f64,
    /// Thickness of a blade (m).
    pub blade_thickness: f64,
    /// Penalty stiffness of a blade on the needle's wire (N/m).
    pub wire_stiffness: f64,
    /// Penalty stiffness of a blade on the grape (N/m).
    pub tissue_stiffness: f64,
    /// A blade pressing the grape harder than this bruises it (N).
    pub bruise_force: f64,
}

impl Default for JawSpec {
    fn default() -> Self {
        Self {
            hinge_behind: 5.1e-3,
            blade_length: 6.1e-3,
            blade_width: 2.0e-3,
            blade_thickness: 0.8e-3,
            wire_stiffness: 2000.0,
            tissue_stiffness: 1000.0,
            bruise_force: 0.5,
        }
    }
}

impl JawSpec {
    /// Checks every number: finite and positive, the blades reaching past the grasp point.
    pub fn validate(&self) -> Result<(), SimError> {
        for (what, v) in [
            ("hinge_behind", self.hinge_behind),
            ("blade_length", self.blade_length),
            ("blade_width", self.blade_width),
            ("blade_thickness", self.blade_thickness),
            ("wire_stiffness", self.wire_stiffness),
            ("tissue_stiffness", self.tissue_stiffness),
            ("bruise_force", self.bruise_force),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(SimError::Task(format!(
                    "jaw {what}: must be finite and positive"
                )));
            }
        }
        if self.blade_length <= self.hinge_behind {
            return Err(SimError::Task(
                "jaw blade_length: the blades must reach past the grasp point".into(),
            ));
        }
        Ok(())
    }

    /// `jaw_T_blade` of both blades (the box's centre) at `opening` (rad): blade `s = 0` on
    /// the jaw's +y side, `1` on −y; at opening 0 their inner faces meet on the x–z plane.
    pub fn blades(&self, opening: f64) -> [Pose; 2] {
        let half = 0.5 * opening.max(0.0);
        [1.0, -1.0].map(|side: f64| {
            Pose::translation_z(-self.hinge_behind)
                * Pose::from_rotation(Rotation3::from_axis_angle(&Vector3::x_axis(), -side * half))
                * Pose::from_translation(Vector3::new(
                    0.0,
                    side * 0.5 * self.blade_thickness,
                    0.5 * self.blade_length,
                ))
        })
    }

    /// The opening at which both blades' inner faces touch a wire of radius `r` lying
    /// between them, centred, through `jaw_p_wire` (jaw frame): the faces pass through the
    /// hinge line, so a wire `d` along the blades from it stops them at `2 asin(r / d)`. A
    /// wire at the hinge (or behind it) would hold them wide open; it is taken a blade's
    /// thickness out.
    pub fn wire_opening(&self, r: f64, jaw_p_wire: &Point3<f64>) -> f64 {
        let d = (jaw_p_wire.z + self.hinge_behind).max(self.blade_thickness);
        2.0 * (r / d).min(1.0).asin()
    }

    /// A blade for parry, in millimetres.
    fn cuboid(&self) -> Cuboid {
        Cuboid::new(RVector::new(
            (0.5 * self.blade_width * MM) as f32,
            (0.5 * self.blade_thickness * MM) as f32,
            (0.5 * self.blade_length * MM) as f32,
        ))
    }
}

/// One penalty contact: where it acts and the force on the blade (the other body takes its
/// opposite), in the frame the shapes were given in.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BladeContact {
    /// The contact point (midway between the surfaces).
    pub at: Point3<f64>,
    /// Force on the blade (N).
    pub on_blade: Vector3<f64>,
    /// Penetration (m).
    pub depth: f64,
    /// Whether the contact is the wire on a blade's inner face, within the blade's length:
    /// the blade pushes the wire into the gap, towards the other blade (not out past an end
    /// or through its outer face). Always false on the grape.
    pub inner_face: bool,
}

/// Millimetres per metre: the unit of every parry query here.
const MM: f64 = 1e3;

/// A pose for parry, in millimetres.
fn pose32(p: &Pose) -> RPose {
    let q = nalgebra::UnitQuaternion::from_rotation_matrix(&p.rotation);
    RPose::from_parts(
        RVector::new(
            (p.translation.x * MM) as f32,
            (p.translation.y * MM) as f32,
            (p.translation.z * MM) as f32,
        ),
        RRotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32),
    )
}

fn vec64(v: RVector) -> Vector3<f64> {
    Vector3::new(v.x as f64, v.y as f64, v.z as f64)
}

/// The contact of blade `jaw_t_blade` with `shape` (in millimetres) at `jaw_t_shape`, if they
/// overlap, as a penalty of `stiffness`.
fn penalty(
    spec: &JawSpec,
    jaw_t_blade: &Pose,
    shape: &dyn rapier3d::parry::shape::Shape,
    jaw_t_shape: &Pose,
    stiffness: f64,
) -> Option<BladeContact> {
    let c = query::contact(
        &pose32(jaw_t_blade),
        &spec.cuboid(),
        &pose32(jaw_t_shape),
        shape,
        0.0,
    )
    .ok()??;
    let depth = -(c.dist as f64) / MM;
    if depth <= 0.0 {
        return None;
    }
    let at = Point3::from(0.5 * (vec64(c.point1) + vec64(c.point2)) / MM);
    // normal1 points from the blade to the other shape: the blade is pushed back.
    Some(BladeContact {
        at,
        on_blade: -vec64(c.normal1) * stiffness * depth,
        depth,
        inner_face: false,
    })
}

/// What one jaw's blades touch in a step, in the jaw's frame.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct JawContacts {
    /// Contacts with the wire, by blade (one per sample of the wire in contact).
    pub wire: [Vec<BladeContact>; 2],
    /// Contacts with the grape (both blades).
    pub grape: Vec<BladeContact>,
}

impl JawContacts {
    /// Whether both blades touch the wire: a jaw shut now holds it.
    pub fn clamps_wire(&self) -> bool {
        self.wire.iter().all(|c| !c.is_empty())
    }

    /// Whether a jaw shut now holds the wire: both blades touch it, or one blade's inner face
    /// presses it into the gap. A wire off the jaws' mid-plane is met by one blade first,
    /// which sweeps it over to the other (the needle and the arm both give); the penalty here
    /// cannot move a wire held still while the blades close, so that sweep is taken as done.
    /// A wire past the blades' ends, or pushed out through a blade's outer face, is not held.
    pub fn captures_wire(&self) -> bool {
        self.clamps_wire() || self.wire.iter().flatten().any(|c| c.inner_face)
    }

    /// The force the grape takes from the blades (N).
    pub fn grape_force(&self) -> f64 {
        self.grape
            .iter()
            .map(|c| c.on_blade)
            .sum::<Vector3<f64>>()
            .norm()
    }

    /// The force each blade presses the wire with (N).
    pub fn wire_force(&self) -> [f64; 2] {
        self.wire
            .clone()
            .map(|c| c.iter().map(|c| c.on_blade).sum::<Vector3<f64>>().norm())
    }

    /// The deepest indentation of the grape (m).
    pub fn grape_depth(&self) -> f64 {
        self.grape.iter().map(|c| c.depth).fold(0.0, f64::max)
    }

    /// The torque the contacts put on the blades about their hinge, opening them (N m): the
    /// mean of the two blades' (what one actuator driving both feels). A grape contact is
    /// the blade's on whose side of the jaw's x–z plane it lies.
    pub fn hinge_torque(&self, spec: &JawSpec) -> f64 {
        let hinge = Point3::new(0.0, 0.0, -spec.hinge_behind);
        let mut per_blade = [0.0f64; 2];
        let mut add = |side: usize, c: &BladeContact| {
            // Blade 0 lies on +y: a force on it towards +y turns it open about −x.
            let moment = (c.at - hinge).cross(&c.on_blade).x;
            per_blade[side] += if side == 0 { -moment } else { moment };
        };
        for (side, contacts) in self.wire.iter().enumerate() {
            for c in contacts {
                add(side, c);
            }
        }
        for c in &self.grape {
            add(usize::from(c.at.y < 0.0), c);
        }
        0.5 * (per_blade[0].max(0.0) + per_blade[1].max(0.0))
    }

    /// The wrench of every contact on the jaw, about the grasp point, in the jaw's frame.
    pub fn wrench_on_jaw(&self) -> Wrench {
        let mut w = Wrench::default();
        for c in self.wire.iter().flatten().chain(&self.grape) {
            w.force += c.on_blade;
            w.moment += c.at.coords.cross(&c.on_blade);
        }
        w
    }
}

/// The contact of the wire (its centre line sampled at `points` every `spacing`, jaw frame;
/// radius `r`) with blade `side` (0: +y, 1: −y) at `jaw_t_blade`: the blade's inner face, the
/// one towards the other blade, with rounded edges, pushing the wire into the gap between the
/// blades (or out of the jaw past an edge), as a distributed penalty along the wire in contact
/// (`wire_stiffness` over the blade's width per metre of wire). A general shape query finds the
/// least translation that separates a wire crossing a 0.8 mm blade, which flips from one face
/// to the other as the wire moves, and its deepest point jumps along a wire lying across the
/// face; the penalty would then jump, and no tip load would agree with it. Only a wire whose
/// centre is past the blade's mid-plane is pushed out through the outer face instead.
fn wire_contacts(
    spec: &JawSpec,
    side: usize,
    jaw_t_blade: &Pose,
    points: &[Point3<f64>],
    spacing: f64,
    r: f64,
) -> Vec<BladeContact> {
    let (hw, ht, hl) = (
        0.5 * spec.blade_width,
        0.5 * spec.blade_thickness,
        0.5 * spec.blade_length,
    );
    let per_length = spec.wire_stiffness / spec.blade_width;
    // Into the gap, in the blade's frame.
    let g = if side == 0 { -1.0 } else { 1.0 };
    let blade_t_jaw = jaw_t_blade.inverse();
    let mut out = Vec::new();
    for p in points {
        let q = blade_t_jaw.transform_point(p);
        // Height of the wire's centre over the inner face (into the gap), and how far it lies
        // beyond the face's edges.
        let h = g * q.y - ht;
        let ex = (q.x.abs() - hw).max(0.0) * q.x.signum();
        let ez = (q.z.abs() - hl).max(0.0) * q.z.signum();
        let inner = h >= -ht;
        let (up, sunk, dir) = if inner {
            (h.max(0.0), (-h).max(0.0), g)
        } else {
            // Past the mid-plane: against the outer face.
            let beyond = -h - 2.0 * ht;
            (beyond.max(0.0), (-beyond).max(0.0), -g)
        };
        let d = (up * up + ex * ex + ez * ez).sqrt();
        let depth = r - d + sunk;
        if depth <= 0.0 {
            continue;
        }
        // Out past an edge, or up off the face; a centre sunk below the face is pushed up the
        // more the deeper it is, so that the direction turns smoothly over the edges.
        let lift = up + sunk;
        let n = (lift * lift + ex * ex + ez * ez).sqrt();
        let push = if n > 1e-12 {
            Vector3::new(ex, dir * lift, ez) / n
        } else {
            Vector3::new(0.0, dir, 0.0)
        };
        // The wire is pushed along `push`; the blade takes the opposite, at the wire's surface.
        let at = q - push * (r - 0.5 * depth);
        out.push(BladeContact {
            at: jaw_t_blade.transform_point(&at),
            on_blade: -(jaw_t_blade.rotation * push) * per_length * spacing * depth,
            depth,
            inner_face: inner && ez == 0.0,
        });
    }
    out
}

/// The wire's centre line sampled every `spacing` (m) at `points`, with its `radius`.
#[derive(Clone, Copy, Debug)]
pub struct WireSamples<'a> {
    /// The points, in `{world}`.
    pub points: &'a [Point3<f64>],
    /// Their spacing along the wire (m).
    pub spacing: f64,
    /// The wire's radius (m).
    pub radius: f64,
}

/// The blades of a jaw at `world_t_jaw`, open by `opening`, against the needle's `wire`
/// (`None` where the jaw holds the needle, whose grasp then carries the contact) and the
/// grape (`centre`, `radius`).
pub fn jaw_contacts(
    spec: &JawSpec,
    world_t_jaw: &Pose,
    opening: f64,
    wire: Option<WireSamples<'_>>,
    grape: (&Point3<f64>, f64),
) -> JawContacts {
    let jaw_t_world = world_t_jaw.inverse();
    let blades = spec.blades(opening);
    let mut out = JawContacts::default();
    // The grape, if it is within reach of the blades at all.
    let centre = jaw_t_world.transform_point(grape.0);
    if centre.coords.norm() < grape.1 + spec.blade_length + spec.blade_width {
        let ball = Ball::new((grape.1 * MM) as f32);
        let at = Pose::from_translation(centre.coords);
        for blade in &blades {
            out.grape
                .extend(penalty(spec, blade, &ball, &at, spec.tissue_stiffness));
        }
    }
    if let Some(w) = wire {
        // Only the wire within reach of the blades.
        let reach = spec.blade_length + spec.blade_width + w.radius;
        let near: Vec<Point3<f64>> = w
            .points
            .iter()
            .map(|p| jaw_t_world.transform_point(p))
            .filter(|p| p.coords.norm() < reach)
            .collect();
        if !near.is_empty() {
            for (s, blade) in blades.iter().enumerate() {
                out.wire[s] = wire_contacts(spec, s, blade, &near, w.spacing, w.radius);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A wire along the jaw's x through `y`, `z` (jaw frame), sampled every 0.05 mm.
    fn wire_at(y: f64, z: f64) -> Vec<Point3<f64>> {
        (-60..=60)
            .map(|i| Point3::new(i as f64 * 0.05e-3, y, z))
            .collect()
    }

    fn samples(points: &[Point3<f64>]) -> WireSamples<'_> {
        WireSamples {
            points,
            spacing: 0.05e-3,
            radius: 0.2e-3,
        }
    }

    #[test]
    fn shut_blades_clamp_a_wire_between_them_and_miss_one_beside_them() {
        let spec = JawSpec::default();
        let far = (&Point3::new(1.0, 0.0, 0.0), 0.01);
        let shut = 2f64.to_radians();
        let on = jaw_contacts(
            &spec,
            &Pose::identity(),
            shut,
            Some(samples(&wire_at(0.0, 0.0))),
            far,
        );
        assert!(on.clamps_wire(), "{on:?}");
        // Centred, the two blades squeeze it equally from either side: no net force across;
        // along the jaw only what the wedge of the 2° opening pushes it out with.
        let w = on.wrench_on_jaw();
        let squeeze = on.wire_force()[0];
        // The wire across the whole blade, 0.11 mm deep: the wire stiffness times that, and
        // up to a wire's radius more of it on the rounded edges either side (≤ 20 %).
        let expected = spec.wire_stiffness * (0.2e-3 - spec.hinge_behind * (0.5 * shut).tan());
        assert!(
            squeeze > expected && squeeze < 1.2 * expected,
            "squeeze {squeeze} N against {expected} N"
        );
        assert!(squeeze > 0.05, "squeeze {squeeze} N");
        assert!(w.force.y.abs() < 1e-3 * squeeze, "{w:?}");
        let wedge = 2.0 * squeeze * (0.5 * shut).sin();
        assert!(w.force.z.abs() < 1.1 * wedge, "{w:?} against {wedge}");
        // 0.5 mm to the side, only one blade touches it.
        let beside = jaw_contacts(
            &spec,
            &Pose::identity(),
            shut,
            Some(samples(&wire_at(0.5e-3, 0.0))),
            far,
        );
        assert!(!beside.clamps_wire());
        assert!(beside.wire[0].len() + beside.wire[1].len() >= 1);
        // 3 mm past the blades' ends, none.
        let past = jaw_contacts(
            &spec,
            &Pose::identity(),
            shut,
            Some(samples(&wire_at(0.0, 4e-3))),
            far,
        );
        assert_eq!(past, JawContacts::default());
    }

    #[test]
    fn a_thin_wire_off_the_mid_plane_is_captured_by_the_blade_that_meets_it_first() {
        let spec = JawSpec::default();
        let far = (&Point3::new(1.0, 0.0, 0.0), 0.01);
        let shut = crate::manipulator::SimulatedJaw::HOLDING;
        // A 0.3 mm wire 0.3 mm to the +y side of the shut jaws' mid-plane, 1 mm inside them:
        // the +y blade presses it (into the gap), the −y blade does not reach it.
        let thin = |y: f64, z: f64| {
            let points = wire_at(y, z);
            jaw_contacts(
                &spec,
                &Pose::identity(),
                shut,
                Some(WireSamples {
                    points: &points,
                    spacing: 0.05e-3,
                    radius: 0.15e-3,
                }),
                far,
            )
        };
        let off = thin(0.3e-3, 0.0);
        assert!(!off.clamps_wire(), "{off:?}");
        assert!(!off.wire[0].is_empty() && off.wire[1].is_empty());
        assert!(off.captures_wire(), "{off:?}");
        // Past the blade's mid-plane it is pushed out through the outer face: not held.
        let outside = thin(0.7e-3, 0.0);
        assert!(!outside.captures_wire(), "{outside:?}");
        // Past the blades' ends (they reach 1 mm past the grasp point) by more than its
        // radius, not held either.
        let beyond = thin(0.0, 1.2e-3);
        assert!(!beyond.captures_wire(), "{beyond:?}");
        // Centred, it is clamped as before.
        assert!(thin(0.0, 0.0).clamps_wire());
    }

    #[test]
    fn a_blade_in_the_grape_is_pushed_out_along_the_normal_in_proportion_to_its_depth() {
        let spec = JawSpec::default();
        // The grape's surface 0.2 mm behind the blades' ends (+z of the jaw).
        let r = 11e-3;
        let ends = spec.blade_length - spec.hinge_behind;
        let centre = Point3::new(0.0, 0.0, ends - 0.2e-3 + r);
        let c = jaw_contacts(&spec, &Pose::identity(), 0.0, None, (&centre, r));
        assert!(!c.grape.is_empty());
        let w = c.wrench_on_jaw();
        // Back along −z, about 1000 N/m × 0.2 mm on each blade.
        assert!(w.force.z < 0.0, "{w:?}");
        let expected = 2.0 * spec.tissue_stiffness * 0.2e-3;
        assert!(
            (w.force.norm() - expected).abs() < 0.1 * expected,
            "{} N against {expected} N",
            w.force.norm()
        );
        assert!(
            (c.grape_depth() - 0.2e-3).abs() < 2e-5,
            "{}",
            c.grape_depth()
        );
    }

    #[test]
    fn bad_jaws_are_refused_by_name() {
        let bad = JawSpec {
            blade_length: 1e-3,
            ..JawSpec::default()
        };
        assert!(
            bad.validate()
                .unwrap_err()
                .to_string()
                .contains("blade_length")
        );
        let bad = JawSpec {
            wire_stiffness: f64::NAN,
            ..JawSpec::default()
        };
        assert!(
            bad.validate()
                .unwrap_err()
                .to_string()
                .contains("wire_stiffness")
        );
    }

    #[test]
    fn the_hinge_torque_is_the_blades_mean_opening_moment() {
        let spec = JawSpec::default();
        // 0.1 N pushing the +y blade open 5 mm from its hinge, nothing on the other blade.
        let lever = 5e-3;
        let push = |side: f64| BladeContact {
            at: Point3::new(0.0, side * 0.4e-3, lever - spec.hinge_behind),
            on_blade: Vector3::new(0.0, side * 0.1, 0.0),
            depth: 0.0,
            inner_face: true,
        };
        let one = JawContacts {
            wire: [vec![push(1.0)], Vec::new()],
            grape: Vec::new(),
        };
        assert!((one.hinge_torque(&spec) - 0.5 * 0.1 * lever).abs() < 1e-12);
        // Both blades pushed open alike: each feels the same moment, and so does the servo.
        let both = JawContacts {
            wire: [vec![push(1.0)], vec![push(-1.0)]],
            grape: Vec::new(),
        };
        assert!((both.hinge_torque(&spec) - 0.1 * lever).abs() < 1e-12);
        // A grape contact counts on the blade of its side; a pull (closing) counts nothing.
        let grape = JawContacts {
            wire: Default::default(),
            grape: vec![push(-1.0)],
        };
        assert!((grape.hinge_torque(&spec) - 0.5 * 0.1 * lever).abs() < 1e-12);
        let mut pull = push(1.0);
        pull.on_blade = -pull.on_blade;
        let closing = JawContacts {
            wire: [vec![pull], Vec::new()],
            grape: Vec::new(),
        };
        assert_eq!(closing.hinge_torque(&spec), 0.0);
        assert_eq!(JawContacts::default().hinge_torque(&spec), 0.0);
    }
}
