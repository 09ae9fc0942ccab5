//! The grape's tissue, after iMSTK's needle-puncture model: a compliant contact on the needle's
//! tip until the force it takes passes the puncture threshold, then the needle held to its track
//! — the tissue point where it entered (and, once the tip is out again, where it exits) pulled
//! onto the needle's arc by a spring across it, with drag along it. A track point the needle
//! pulls harder than the tissue can bear slides (the tissue tears) by as much as it must; the
//! summed slide is the tear. A track point ends when the needle's tail has passed it.
//!
//! The forces are applied to the needle's rigid body by [`super::TaskWorld`]; the grape itself
//! takes no part in rapier's contacts (only the tip meets it before puncture).

use super::needle::NeedleSpec;
use crate::SimError;
use ctwin_geometry::Pose;
use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

/// The tissue's mechanics. Defaults: the grape's skin puncture at 0.3 N (texture analysers
/// measure skin break forces of grape berries of the order of tenths of a newton with a 2 mm
/// needle probe; a sharp 0.4 mm suture needle needs less), 200 N/m indentation stiffness
/// (~1.5 mm of indentation at puncture), 400 N/m across the track, drag 0.5 N s/m along it,
/// and tissue that tears under 0.4 N across the track.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TissueSpec {
    /// Stiffness of the skin under the tip before puncture (N/m).
    pub contact_stiffness: f64,
    /// Damping of that contact (N s/m).
    pub contact_damping: f64,
    /// Force on the tip at which the skin gives (N).
    pub puncture_force: f64,
    /// Stiffness pulling a track point onto the needle, across it (N/m).
    pub track_stiffness: f64,
    /// Drag along the needle at each track point (N s/m).
    pub drag: f64,
    /// Force across the track beyond which the tissue tears (N).
    pub tear_force: f64,
}

impl Default for TissueSpec {
    fn default() -> Self {
        Self {
            contact_stiffness: 200.0,
            contact_damping: 0.02,
            puncture_force: 0.3,
            track_stiffness: 400.0,
            drag: 0.5,
            tear_force: 0.4,
        }
    }
}

impl TissueSpec {
    /// Checks every number (positive, finite; damping and drag may be zero).
    pub fn validate(&self) -> Result<(), SimError> {
        for (what, v, zero_ok) in [
            ("contact_stiffness", self.contact_stiffness, false),
            ("contact_damping", self.contact_damping, true),
            ("puncture_force", self.puncture_force, false),
            ("track_stiffness", self.track_stiffness, false),
            ("drag", self.drag, true),
            ("tear_force", self.tear_force, false),
        ] {
            if !(v.is_finite() && (v > 0.0 || (zero_ok && v == 0.0))) {
                return Err(SimError::Task(format!(
                    "tissue {what}: must be finite and {}",
                    if zero_ok { "not negative" } else { "positive" }
                )));
            }
        }
        Ok(())
    }
}

/// One point of the needle's track through the tissue.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct TrackPoint {
    /// Where the tissue point is now, in `{world}` (m).
    pub anchor: Point3<f64>,
    /// Where it was made (m).
    pub made_at: Point3<f64>,
    /// How far it has slid (m).
    pub torn: f64,
    /// Whether the needle's tail has passed it (the needle is out there).
    pub passed: bool,
}

impl TrackPoint {
    fn new(at: Point3<f64>) -> Self {
        Self {
            anchor: at,
            made_at: at,
            torn: 0.0,
            passed: false,
        }
    }
}

/// Where the needle stands with the tissue.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(tag = "state", rename_all = "snake_case")]
pub enum TissueState {
    /// Not punctured.
    Intact,
    /// In the tissue: entered at `entry`, and out again at `exit` once the tip has come out.
    Punctured {
        /// The entry point.
        entry: TrackPoint,
        /// The exit point.
        exit: Option<TrackPoint>,
    },
}

/// What the tissue did in a step.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum TissueEvent {
    /// The skin gave at `at` under `force` (N).
    Punctured {
        /// Entry point (m, `{world}`).
        at: [f64; 3],
        /// Force on the tip (N).
        force: f64,
    },
    /// The tip came out at `at`.
    Exited {
        /// Exit point (m, `{world}`).
        at: [f64; 3],
    },
    /// The tail passed the entry point (the needle is through).
    PulledThrough,
}

/// What a tissue spring does: the skin pushes the tip back along its normal; a track point
/// pulls the needle across itself and drags it along.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SpringKind {
    /// The skin under the tip before puncture: a spring along `axis` (the outward normal).
    Skin,
    /// A track point: springs across `axis` (the needle's direction there), drag along it.
    Track,
}

/// One of the tissue's springs on the needle, as the physics makes it a joint for the next
/// step (solved implicitly: a 19 mg needle on a 400 N/m spring would need steps of
/// microseconds if the force were applied explicitly).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TissueSpring {
    /// Skin or track.
    pub kind: SpringKind,
    /// The tissue point, in `{world}` (m).
    pub anchor: Point3<f64>,
    /// The needle's point it acts on, in `{nd}` (m).
    pub at_nd: Point3<f64>,
    /// The skin's outward normal, or the needle's direction at the track point (`{world}`).
    pub axis: Vector3<f64>,
    /// Stiffness (N/m): along the axis for the skin, across it for a track point.
    pub stiffness: f64,
    /// Damping (N s/m): along the axis (the skin's damping, the track's drag).
    pub damping: f64,
    /// The spring's force on the needle in the present geometry (N, `{world}`), for reports.
    pub force: Vector3<f64>,
}

/// The tissue of a sphere (the grape) and the needle's state in it.
#[derive(Clone, Debug, PartialEq)]
pub struct Tissue {
    spec: TissueSpec,
    centre: Point3<f64>,
    radius: f64,
    state: TissueState,
    /// Largest force across the track or on the tip so far (N).
    peak_force: f64,
}

impl Tissue {
    /// Intact tissue of the sphere at `centre` (m) of `radius` (m).
    pub fn new(spec: TissueSpec, centre: Point3<f64>, radius: f64) -> Result<Self, SimError> {
        spec.validate()?;
        if !(centre.iter().all(|v| v.is_finite()) && radius.is_finite() && radius > 0.0) {
            return Err(SimError::Task("tissue sphere must be finite".into()));
        }
        Ok(Self {
            spec,
            centre,
            radius,
            state: TissueState::Intact,
            peak_force: 0.0,
        })
    }

    /// The needle's state in the tissue.
    pub fn state(&self) -> &TissueState {
        &self.state
    }

    /// Summed slide of the track points (m): the tissue tear.
    pub fn tear(&self) -> f64 {
        match &self.state {
            TissueState::Intact => 0.0,
            TissueState::Punctured { entry, exit } => entry.torn + exit.map_or(0.0, |e| e.torn),
        }
    }

    /// Largest tissue force so far (N).
    pub fn peak_force(&self) -> f64 {
        self.peak_force
    }

    /// Whether the needle is in the tissue (punctured and not pulled through).
    pub fn holds_needle(&self) -> bool {
        matches!(&self.state, TissueState::Punctured { entry, .. } if !entry.passed)
    }

    fn inside(&self, p: &Point3<f64>) -> bool {
        (p - self.centre).norm() < self.radius
    }

    /// The tissue's discrete state: punctured, the tip out, the tail past the entry and past
    /// the exit. What a step did to it can differ between two steps from nearly the same
    /// place: the coupling with the rods looks for that.
    pub fn phase(&self) -> [bool; 4] {
        match self.state {
            TissueState::Intact => [false; 4],
            TissueState::Punctured { entry, exit } => [
                true,
                exit.is_some(),
                entry.passed,
                exit.is_some_and(|e| e.passed),
            ],
        }
    }

    /// The tissue's springs on the needle at `world_t_nd` for the next step; updates the state
    /// (puncture, exit, tears, pull-through) and reports what changed.
    pub fn springs(
        &mut self,
        needle: &NeedleSpec,
        world_t_nd: &Pose,
        events: &mut Vec<TissueEvent>,
    ) -> Vec<TissueSpring> {
        let tip = world_t_nd.transform_point(&needle.tip());
        let mut out = Vec::new();
        match self.state {
            TissueState::Intact => {
                let d = tip - self.centre;
                let depth = self.radius - d.norm();
                if depth <= 0.0 || d.norm() < 1e-12 {
                    return out;
                }
                let n = d / d.norm();
                let push = self.spec.contact_stiffness * depth;
                self.peak_force = self.peak_force.max(push);
                if self.spec.contact_stiffness * depth >= self.spec.puncture_force {
                    // The skin opens where the arc crosses it, so that the needle runs on
                    // along its own track.
                    let at = self
                        .crossing_back_from_tip(needle, world_t_nd)
                        .map_or(self.centre + n * self.radius, |a| {
                            world_t_nd.transform_point(&needle.point(a))
                        });
                    self.state = TissueState::Punctured {
                        entry: TrackPoint::new(at),
                        exit: None,
                    };
                    events.push(TissueEvent::Punctured {
                        at: [at.x, at.y, at.z],
                        force: push,
                    });
                } else {
                    out.push(TissueSpring {
                        kind: SpringKind::Skin,
                        anchor: self.centre + n * self.radius,
                        at_nd: needle.tip(),
                        axis: n,
                        stiffness: self.spec.contact_stiffness,
                        damping: self.spec.contact_damping,
                        force: n * push,
                    });
                }
            }
            TissueState::Punctured {
                mut entry,
                mut exit,
            } => {
                // The tip out again: the exit is where the arc crosses the surface last.
                if exit.is_none()
                    && !self.inside(&tip)
                    && let Some(a) = self.crossing_back_from_tip(needle, world_t_nd)
                {
                    let at = world_t_nd.transform_point(&needle.point(a));
                    exit = Some(TrackPoint::new(at));
                    events.push(TissueEvent::Exited {
                        at: [at.x, at.y, at.z],
                    });
                }
                let was_through = entry.passed;
                for point in std::iter::once(&mut entry).chain(exit.as_mut()) {
                    if point.passed {
                        continue;
                    }
                    if let Some(f) = self.track_spring(needle, world_t_nd, point) {
                        out.push(f);
                    }
                }
                if entry.passed && !was_through {
                    events.push(TissueEvent::PulledThrough);
                }
                self.state = TissueState::Punctured { entry, exit };
            }
        }
        out
    }

    /// The arc angle nearest the tip where the needle crosses the surface: walking back from
    /// the tip to the first point on the other side of the surface, then bisecting.
    fn crossing_back_from_tip(&self, needle: &NeedleSpec, world_t_nd: &Pose) -> Option<f64> {
        let inside = |a: f64| self.inside(&world_t_nd.transform_point(&needle.point(a)));
        let tip_inside = inside(needle.arc);
        let steps = 400;
        let mut near = needle.arc;
        for k in 1..=steps {
            let a = needle.arc * (1.0 - k as f64 / steps as f64);
            if inside(a) != tip_inside {
                let (mut far, mut near) = (a, near);
                for _ in 0..40 {
                    let mid = 0.5 * (far + near);
                    if inside(mid) == tip_inside {
                        near = mid;
                    } else {
                        far = mid;
                    }
                }
                return Some(0.5 * (far + near));
            }
            near = a;
        }
        None
    }

    /// The spring across the needle and the drag along it at one track point; slides the point
    /// when the tissue cannot bear the pull, and marks it passed once the tail is beyond it.
    fn track_spring(
        &mut self,
        needle: &NeedleSpec,
        world_t_nd: &Pose,
        point: &mut TrackPoint,
    ) -> Option<TissueSpring> {
        let nd_anchor = world_t_nd.inverse().transform_point(&point.anchor);
        let (a, _) = needle.nearest(&nd_anchor);
        let on_arc = world_t_nd.transform_point(&needle.point(a));
        let tangent = world_t_nd.transform_vector(&needle.tangent(a));
        let offset = point.anchor - on_arc;
        // Past the tail: the needle has left the tissue here.
        if a <= 0.0 && offset.dot(&tangent) < 0.0 {
            point.passed = true;
            return None;
        }
        let mut across = offset - tangent * offset.dot(&tangent);
        let k = self.spec.track_stiffness;
        if k * across.norm() > self.spec.tear_force {
            // The tissue gives: the point slides towards the needle until it bears the limit.
            let slide = across.norm() - self.spec.tear_force / k;
            let dir = across / across.norm();
            point.anchor -= dir * slide;
            point.torn += slide;
            across -= dir * slide;
        }
        self.peak_force = self.peak_force.max(k * across.norm());
        Some(TissueSpring {
            kind: SpringKind::Track,
            anchor: point.anchor,
            at_nd: needle.point(a),
            axis: tangent,
            stiffness: k,
            damping: self.spec.drag,
            force: across * k,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;

    fn grape() -> Tissue {
        Tissue::new(TissueSpec::default(), Point3::origin(), 11e-3).unwrap()
    }

    /// The needle's arc in the x–z plane, its tip at angle π pointing down −z into the grape's
    /// top when the centre is at height `h`.
    fn needle_at(h: f64) -> Pose {
        // {nd}: tail at +x, tip at −x; turned so the arc is in the x–z plane, bulging up.
        Pose::new(
            Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
            Vector3::new(6e-3, 0.0, h),
        )
    }

    #[test]
    fn the_skin_pushes_back_until_the_puncture_force_then_gives() {
        let n = NeedleSpec::default();
        let mut t = grape();
        let mut events = Vec::new();
        // Tip at the grape's top point (0, 0, 11 mm) when the centre is at 11 mm: pressed 1 mm in.
        let f = t.springs(&n, &needle_at(10e-3), &mut events);
        assert!(events.is_empty());
        assert_eq!(f.len(), 1);
        // 200 N/m × 1 mm = 0.2 N, outwards.
        assert!(
            (f[0].force - Vector3::new(0.0, 0.0, 0.2)).norm() < 1e-6,
            "{:?}",
            f[0]
        );
        // 1.6 mm in: 0.32 N ≥ 0.3 N, the skin gives at the top.
        t.springs(&n, &needle_at(9.4e-3), &mut events);
        // Where the arc crosses the skin: on the sphere and on the needle.
        let [TissueEvent::Punctured { at, .. }] = events[..] else {
            panic!("{events:?}");
        };
        let at = Point3::from(at);
        assert!((at.coords.norm() - 11e-3).abs() < 1e-9, "{at:?}");
        let nd_at = needle_at(9.4e-3).inverse().transform_point(&at);
        assert!(n.nearest(&nd_at).1 < 1e-9);
        assert!(t.holds_needle());
    }

    #[test]
    fn the_track_holds_the_needle_across_and_tears_when_pulled_too_hard() {
        let n = NeedleSpec::default();
        let mut t = grape();
        let mut events = Vec::new();
        t.springs(&n, &needle_at(9.4e-3), &mut events);
        // Deeper along the arc's own path: no force across the track.
        let f = t.springs(&n, &needle_at(9.4e-3), &mut events);
        assert!(f[0].force.norm() < 1e-9, "{:?}", f);
        // Pushed 0.5 mm sideways (y): 400 N/m × 0.5 mm = 0.2 N back, no tear.
        let mut side = needle_at(9.4e-3);
        side.translation.y = 0.5e-3;
        let f = t.springs(&n, &side, &mut events);
        assert!(
            (f[0].force - Vector3::new(0.0, -0.2, 0.0)).norm() < 1e-6,
            "{:?}",
            f
        );
        assert_eq!(t.tear(), 0.0);
        // 2 mm sideways: the tissue bears 0.4 N (1 mm) and tears by the rest.
        side.translation.y = 2e-3;
        let f = t.springs(&n, &side, &mut events);
        assert!((f[0].force.norm() - 0.4).abs() < 1e-6, "{:?}", f);
        assert!((t.tear() - 1e-3).abs() < 1e-9, "{}", t.tear());
        // Drag along the needle (its direction at the point), springs across.
        assert_eq!(f[0].kind, SpringKind::Track);
        assert!((f[0].axis.norm() - 1.0).abs() < 1e-12 && f[0].axis.dot(&f[0].force).abs() < 1e-9);
        assert_eq!(f[0].damping, TissueSpec::default().drag);
    }

    #[test]
    fn bad_tissue_is_refused_by_name() {
        let spec = TissueSpec {
            puncture_force: -1.0,
            ..TissueSpec::default()
        };
        let e = Tissue::new(spec, Point3::origin(), 0.01).unwrap_err();
        assert!(e.to_string().contains("puncture_force"), "{e}");
        assert!(Tissue::new(TissueSpec::default(), Point3::origin(), f64::NAN).is_err());
    }
}
