//! What the renderer draws, in the world frame (m), with no dependency on the simulator: the
//! simulator (or the kinematics, or a recording) fills it.

use ctwin_geometry::Pose;
use nalgebra::Point3;

/// A continuum instrument: its sampled centre line and what hangs on it.
#[derive(Clone, Debug, PartialEq)]
pub struct Instrument {
    /// Centre-line frames, base to the end ring of the last segment (z = backbone tangent).
    pub centerline: Vec<Pose>,
    /// Outer radius (m).
    pub radius: f64,
    /// Arc-length spacing of the spacer disks drawn along the centre line (m); 0 for none.
    pub disk_spacing: f64,
    /// Pose of the wrist base (the end ring of segment 2), world frame.
    pub world_t_wrist: Pose,
    /// Length of the wrist (marker carrier) and gripper beyond the wrist base (m).
    pub wrist_length: f64,
    /// The tip frame `{tip}`, world frame.
    pub world_t_tip: Pose,
    /// Opening of the gripper's jaws (rad): each turns by half of it about the wrist's x.
    pub jaw_opening: f64,
}

/// The gripper's blades, in the tip frame: hinged on the tip's x `hinge_behind` behind it,
/// reaching `length` from the hinge (past the tip), `width` along x, `thickness` across.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JawBlades {
    /// Hinge behind the tip (m).
    pub hinge_behind: f64,
    /// Blade length from the hinge (m).
    pub length: f64,
    /// Blade width (m).
    pub width: f64,
    /// Blade thickness (m).
    pub thickness: f64,
}

/// The blades drawn: those of the task physics' default jaw (`ctwin_sim::task::JawSpec`; the
/// twin's tests hold the two equal), so that what the camera shows is what touches.
pub const JAW_BLADES: JawBlades = JawBlades {
    hinge_behind: 5.1e-3,
    length: 6.1e-3,
    width: 2.0e-3,
    thickness: 0.8e-3,
};

/// A wrist marker: catalog id and its frame `{wm}` in the world.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MarkerInstance {
    /// Marker id in the catalog.
    pub id: u32,
    /// `world_T_wm`.
    pub world_t_wm: Pose,
}

/// Something that hides what is behind it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Occluder {
    /// A hex key: a hexagonal prism along its z axis, centred on its frame.
    HexKey {
        /// Pose of the key's centre, world frame.
        world_t_key: Pose,
        /// Width across flats (m).
        across_flats: f64,
        /// Length (m).
        length: f64,
    },
    /// A flap of tissue (the grape's side, a fold of an organ): a square of the tissue's
    /// texture in its frame's xy plane, centred on it, seen from both sides.
    TissueFlap {
        /// Pose of the flap's centre, world frame.
        world_t_flap: Pose,
        /// Side of the square (m).
        size: f64,
    },
}

/// A sphere (a grape; calibration dots when emissive).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sphere {
    /// Centre, world frame (m).
    pub centre: Point3<f64>,
    /// Radius (m).
    pub radius: f64,
    /// Emissive white (unlit) instead of a lit grape.
    pub emissive: bool,
}

/// A curved needle: a tube along sampled frames.
#[derive(Clone, Debug, PartialEq)]
pub struct Needle {
    /// Frames along the needle, world frame.
    pub frames: Vec<Pose>,
    /// Wire radius (m).
    pub radius: f64,
}

/// Tissue behind the instruments: a textured plane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tissue {
    /// Pose of the plane's centre; the plane is its xy plane, facing +z.
    pub world_t_plane: Pose,
    /// Side of the square patch (m).
    pub size: f64,
}

impl Tissue {
    /// A square of side `size` (m) facing a lens at the world origin (looking along +z), at
    /// `distance` (m) along its optical axis.
    pub fn facing_lens(distance: f64, size: f64) -> Self {
        Self {
            world_t_plane: Pose::from_rpy(
                std::f64::consts::PI,
                0.0,
                0.0,
                nalgebra::Vector3::new(0.0, 0.0, distance),
            ),
            size,
        }
    }
}

/// Everything in view.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Scene {
    /// Instruments.
    pub instruments: Vec<Instrument>,
    /// Wrist markers.
    pub markers: Vec<MarkerInstance>,
    /// Occluders.
    pub occluders: Vec<Occluder>,
    /// Spheres.
    pub spheres: Vec<Sphere>,
    /// Needles.
    pub needles: Vec<Needle>,
    /// Tissue background, if any.
    pub tissue: Option<Tissue>,
}

/// Distance from the end ring of segment 2 to the marker frame `{wm}` along `z_2e` (m): the
/// marker carrier sits on the wrist, its distinctive row towards the gripper.
pub const MARKER_OFFSET: f64 = 4.5e-3;

/// An instrument in the pose the constant-curvature model gives for `q`, mounted at
/// `world_t_tc`, and its marker frame `world_T_wm` (marker `MARKER_OFFSET` past `2e`).
pub fn instrument_from_kinematics(
    geometry: &ctwin_controller::kinematics::ManipulatorGeometry,
    q: &ctwin_controller::kinematics::Configuration,
    world_t_tc: &Pose,
) -> (Instrument, Pose) {
    use ctwin_controller::kinematics::{forward_kinematics, sample_centerline};
    let frames = forward_kinematics(geometry, q);
    let c = sample_centerline(geometry, q, 24);
    let mut centerline = vec![*world_t_tc];
    centerline.extend(c.segment1.iter().map(|p| *world_t_tc * *p));
    centerline.extend(c.segment2.iter().map(|p| *world_t_tc * *p));
    Instrument::with_marker(
        geometry,
        centerline,
        *world_t_tc * frames.tc_t_2e,
        *world_t_tc * frames.tc_t_tip,
    )
}

impl Instrument {
    /// An instrument of `geometry` along `centerline` (world frame), with its wrist base at
    /// `world_t_2e` and tip at `world_t_tip`, spacer disks every 5 mm; also its marker frame
    /// `world_T_wm`, `MARKER_OFFSET` past `2e`. Kinematic and simulated shapes both come here.
    pub fn with_marker(
        geometry: &ctwin_controller::kinematics::ManipulatorGeometry,
        centerline: Vec<Pose>,
        world_t_2e: Pose,
        world_t_tip: Pose,
    ) -> (Instrument, Pose) {
        let instrument = Instrument {
            centerline,
            radius: geometry.outer_diameter / 2.0,
            disk_spacing: 5e-3,
            world_t_wrist: world_t_2e,
            wrist_length: geometry.tip_offset,
            world_t_tip,
            jaw_opening: 0.0,
        };
        (instrument, world_t_2e * Pose::translation_z(MARKER_OFFSET))
    }
}

/// A typical view: one instrument crossing the view from the left with marker `marker_id`
/// about 62 mm in front of the left lens, tissue 160 mm from the lens, optionally a hex key in
/// front of the marker. The world frame is the left lens frame.
pub fn example_scene(marker_id: u32, with_occluder: bool) -> Scene {
    use ctwin_controller::kinematics::{Configuration, ManipulatorGeometry};
    use nalgebra::Vector3;
    let geometry = ManipulatorGeometry::default();
    // Stem along +x of the lens frame, 62 mm deep, entering from the left.
    let world_t_tc = Pose::new(
        nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::new(
            0.0, 0.0, 1.0, 0.0, 1.0, 0.0, -1.0, 0.0, 0.0,
        )),
        Vector3::new(-0.075, -0.014, 0.062),
    );
    // An S-curve in the image plane (bending along ±y of the lens) keeps the marker ~62 mm deep;
    // the same as `render/scenes/example.toml`.
    let q = Configuration::new(
        0.0,
        0.0,
        25f64.to_radians(),
        90f64.to_radians(),
        25f64.to_radians(),
        270f64.to_radians(),
    );
    let (instrument, world_t_wm) = instrument_from_kinematics(&geometry, &q, &world_t_tc);
    let mut scene = Scene {
        instruments: vec![instrument],
        markers: vec![MarkerInstance {
            id: marker_id,
            world_t_wm,
        }],
        tissue: Some(Tissue::facing_lens(0.16, 0.4)),
        ..Scene::default()
    };
    if with_occluder {
        let marker_centre = world_t_wm.translation;
        scene.occluders.push(Occluder::HexKey {
            world_t_key: Pose::from_rpy(
                0.0,
                0.0,
                0.5,
                Vector3::new(
                    marker_centre.x + 0.003,
                    marker_centre.y,
                    marker_centre.z - 0.02,
                ),
            ) * Pose::from_rpy(
                std::f64::consts::FRAC_PI_2,
                0.0,
                0.0,
                Vector3::zeros(),
            ),
            across_flats: 3e-3,
            length: 0.08,
        });
    }
    scene
}

/// A solid piece of an instrument, in the world frame: what the mesh draws and what a line of
/// sight can meet.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Solid {
    /// A straight tube from frame `a` to frame `b` (along their z), capped.
    Tube {
        /// One end.
        a: Pose,
        /// The other end.
        b: Pose,
        /// Its radius (m).
        radius: f64,
    },
    /// A box about `world_t_centre`, `half` its half extents along the box's axes (m).
    Cuboid {
        /// The box's centre and axes.
        world_t_centre: Pose,
        /// Half extents (m).
        half: nalgebra::Vector3<f64>,
    },
}

impl Solid {
    /// Whether the segment `from`–`to` passes through the solid (its ends left out by a
    /// micrometre, so that a point on a surface does not hide itself).
    pub fn blocks(&self, from: &Point3<f64>, to: &Point3<f64>) -> bool {
        let (frame, half_z, radius, half_xy) = match *self {
            Solid::Tube { a, b, radius } => {
                let axis = b.translation - a.translation;
                let length = axis.norm();
                if length < 1e-12 {
                    return false;
                }
                let z = axis / length;
                let x = if z.x.abs() < 0.9 {
                    nalgebra::Vector3::x()
                } else {
                    nalgebra::Vector3::y()
                };
                let x = (x - z * z.dot(&x)).normalize();
                let rotation = nalgebra::Rotation3::from_basis_unchecked(&[x, z.cross(&x), z]);
                let centre = a.translation + 0.5 * axis;
                (
                    Pose::new(rotation, centre),
                    0.5 * length,
                    Some(radius),
                    None,
                )
            }
            Solid::Cuboid {
                world_t_centre,
                half,
            } => (world_t_centre, half.z, None, Some([half.x, half.y])),
        };
        let inv = frame.inverse();
        let (p, q) = (inv.transform_point(from), inv.transform_point(to));
        let d = q - p;
        let length = d.norm();
        if length < 2e-6 {
            return false;
        }
        let eps = 1e-6 / length;
        let (mut t0, mut t1) = (eps, 1.0 - eps);
        // The z slab, then the x–y cross-section: a box's two slabs, or a circle.
        let slab = |p: f64, v: f64, h: f64, t0: &mut f64, t1: &mut f64| {
            if v.abs() < 1e-15 {
                return p.abs() <= h;
            }
            let (a, b) = ((-h - p) / v, (h - p) / v);
            *t0 = t0.max(a.min(b));
            *t1 = t1.min(a.max(b));
            *t0 <= *t1
        };
        if !slab(p.z, d.z, half_z, &mut t0, &mut t1) {
            return false;
        }
        if let Some([hx, hy]) = half_xy {
            return slab(p.x, d.x, hx, &mut t0, &mut t1) && slab(p.y, d.y, hy, &mut t0, &mut t1);
        }
        let r = radius.unwrap_or(0.0);
        // |p_xy + t d_xy|² ≤ r²
        let a = d.x * d.x + d.y * d.y;
        let b = 2.0 * (p.x * d.x + p.y * d.y);
        let c = p.x * p.x + p.y * p.y - r * r;
        if a < 1e-24 {
            return c <= 0.0;
        }
        let disc = b * b - 4.0 * a * c;
        if disc < 0.0 {
            return false;
        }
        let s = disc.sqrt();
        let (ta, tb) = ((-b - s) / (2.0 * a), (-b + s) / (2.0 * a));
        t0.max(ta) <= t1.min(tb)
    }
}

impl Instrument {
    /// The spacer disks' frames along the centre line, every `disk_spacing`: short rings
    /// (0.6 mm long) 6 % wider than the instrument.
    pub fn disk_frames(&self) -> Vec<Pose> {
        let mut out = Vec::new();
        if self.disk_spacing <= 0.0 {
            return out;
        }
        let mut s_next = self.disk_spacing;
        let mut s = 0.0;
        for w in self.centerline.windows(2) {
            let ds = (w[1].translation - w[0].translation).norm();
            while s + ds >= s_next {
                let t = (s_next - s) / ds.max(1e-12);
                let mut f = w[0];
                f.translation += (w[1].translation - w[0].translation) * t;
                out.push(f);
                s_next += self.disk_spacing;
            }
            s += ds;
        }
        out
    }

    /// Every solid piece the mesh draws of the instrument besides its marker: the centre
    /// line's tube, piece by piece; the spacer disks; the wrist (the marker carrier, 2 %
    /// thinner than the marker) to the jaws' hinge; the gripper's two blades
    /// ([`JAW_BLADES`], in the tip frame).
    pub fn solids(&self) -> Vec<Solid> {
        let mut out: Vec<Solid> = self
            .centerline
            .windows(2)
            .map(|w| Solid::Tube {
                a: w[0],
                b: w[1],
                radius: self.radius,
            })
            .collect();
        let half = 0.3e-3;
        out.extend(self.disk_frames().into_iter().map(|f| Solid::Tube {
            a: f * Pose::translation_z(-half),
            b: f * Pose::translation_z(half),
            radius: self.radius * 1.06,
        }));
        let b = JAW_BLADES;
        let w0 = self.world_t_wrist;
        let jaw_start = (self.wrist_length - b.hinge_behind).max(0.0);
        out.push(Solid::Tube {
            a: w0,
            b: w0 * Pose::translation_z(jaw_start),
            radius: self.radius * 0.98,
        });
        for side in [1.0, -1.0] {
            // Each blade turns about the hinge (the tip's x, `hinge_behind` behind it) by half
            // the opening, away from the other; shut, their inner faces meet on the axis.
            let f = self.world_t_tip
                * Pose::translation_z(-b.hinge_behind)
                * Pose::from_rotation(nalgebra::Rotation3::from_axis_angle(
                    &nalgebra::Vector3::x_axis(),
                    -side * 0.5 * self.jaw_opening,
                ))
                * Pose::from_translation(nalgebra::Vector3::new(
                    0.0,
                    side * 0.5 * b.thickness,
                    0.5 * b.length,
                ));
            out.push(Solid::Cuboid {
                world_t_centre: f,
                half: nalgebra::Vector3::new(0.5 * b.width, 0.5 * b.thickness, 0.5 * b.length),
            });
        }
        out
    }
}
