//! The `[suture]` table of a scenario file (mm, degrees, newtons and seconds at this edge):
//! the dual-arm suture of paper §V.C on two `[[arm]]`s, which then have no `path`. Every key
//! but `phantom_centre_mm` is optional; the comments give the defaults.
//!
//! ```toml
//! [suture]
//! phantom_centre_mm = [-140.0, 0.0, -20.0]  # the grape's centre in {world}; {ph} has the
//!                                           #   world's axes (z up)
//! switch = true                  # arm 2 open loop while both hold (the paper's) (true)
//! duration_s = 60.0              # longest the run may take (60)
//! phantom_radius_mm = 11.0       # the grape (11)
//! entry_mm = [0.0, -4.5, 10.04]  # planned entry in {ph}, on the grape
//! exit_mm = [0.0, 4.5, 10.04]    # planned exit in {ph}
//! needle_radius_mm = 6.0         # arc radius (6)
//! needle_wire_mm = 0.4           # wire diameter (0.4)
//! needle_arc_deg = 180.0         # the arc (180: a half circle)
//! stand_height_mm = 12.0         # the needle waits in a stand this far above its entry pose
//! grasp_at_deg = [20.05, 159.95] # where along the arc each arm grasps, from the tail
//! jaw_rpy_deg = [[180.0, 0.0, 225.0], [0.0, 0.0, 270.0]]  # each jaw against the needle
//! speed_mm_s = 3.0               # along the paths (3)
//! turn_speed_deg_s = 15.0        # turning, and the needle about its centre (15)
//! reach_tolerance_mm = 0.25      # a goal is reached within this (0.25)
//! turn_tolerance_deg = 2.0       #   and this (2)
//! entry_tolerance_mm = 1.0       # the tip this near the entry, or the task fails (1)
//! overshoot_deg = 40.11          # the insertion drives the tip this far past the exit (0.7 rad)
//! pull_overshoot_deg = 11.46     # the pull drives the tail this far past the exit (0.2 rad)
//! phase_timeout_s = 8.0          # a phase may overrun its plan by this (8)
//! handoff_dwell_s = 1.5          # both hold at least this long before arm 1 lets go (1.5)
//! handoff_turn_deg = 11.46       # arm 1 turns the needle on this far while both hold (0.2 rad)
//! slip_force_n = 3.0             # a grasp holding more lets go (3)
//! grasp_stiffness_n_mm = 0.3     # the compliant grasp of two (0.3)
//! puncture_force_n = 0.3         # the grape's skin gives at this (0.3)
//! drop_at_s = 4.0                # fault injection: arm 1's jaw opens at this time (none)
//! ```

use crate::spec::SutureSpec;
use ctwin_controller::task::{NeedleGeometry, SuturePlan};
use ctwin_geometry::toml_location::{Fields, FileError};
use ctwin_sim::task::TaskSpec;
use serde::Deserialize;
use toml::Spanned;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct SutureTable {
    phantom_centre_mm: Spanned<[f64; 3]>,
    #[serde(default)]
    switch: Option<bool>,
    #[serde(default)]
    duration_s: Option<Spanned<f64>>,
    #[serde(default)]
    phantom_radius_mm: Option<Spanned<f64>>,
    #[serde(default)]
    entry_mm: Option<Spanned<[f64; 3]>>,
    #[serde(default)]
    exit_mm: Option<Spanned<[f64; 3]>>,
    #[serde(default)]
    needle_radius_mm: Option<Spanned<f64>>,
    #[serde(default)]
    needle_wire_mm: Option<Spanned<f64>>,
    #[serde(default)]
    needle_arc_deg: Option<Spanned<f64>>,
    #[serde(default)]
    stand_height_mm: Option<Spanned<f64>>,
    #[serde(default)]
    grasp_at_deg: Option<Spanned<[f64; 2]>>,
    #[serde(default)]
    jaw_rpy_deg: Option<Spanned<[[f64; 3]; 2]>>,
    #[serde(default)]
    speed_mm_s: Option<Spanned<f64>>,
    #[serde(default)]
    turn_speed_deg_s: Option<Spanned<f64>>,
    #[serde(default)]
    reach_tolerance_mm: Option<Spanned<f64>>,
    #[serde(default)]
    turn_tolerance_deg: Option<Spanned<f64>>,
    #[serde(default)]
    entry_tolerance_mm: Option<Spanned<f64>>,
    #[serde(default)]
    overshoot_deg: Option<Spanned<f64>>,
    #[serde(default)]
    pull_overshoot_deg: Option<Spanned<f64>>,
    #[serde(default)]
    phase_timeout_s: Option<Spanned<f64>>,
    #[serde(default)]
    handoff_dwell_s: Option<Spanned<f64>>,
    #[serde(default)]
    handoff_turn_deg: Option<Spanned<f64>>,
    #[serde(default)]
    slip_force_n: Option<Spanned<f64>>,
    #[serde(default)]
    grasp_stiffness_n_mm: Option<Spanned<f64>>,
    #[serde(default)]
    puncture_force_n: Option<Spanned<f64>>,
    #[serde(default)]
    drop_at_s: Option<Spanned<f64>>,
}

/// The jaw orientations the default scene's arms reach the needle with: arm 1 from +x
/// (its tip along −z_nd), arm 2 from −x; their rolls put each stem's rotation mid-range
/// over its turn of the needle.
pub const DEFAULT_JAW_RPY_DEG: [[f64; 3]; 2] = [[180.0, 0.0, 290.0], [0.0, 0.0, 250.0]];

/// A unit of the file: how messages write it, and its size in SI.
#[derive(Clone, Copy)]
struct Unit {
    label: &'static str,
    si: f64,
}

const MM: Unit = Unit {
    label: " mm",
    si: 1e-3,
};
const DEG: Unit = Unit {
    label: "°",
    si: std::f64::consts::PI / 180.0,
};
const MM_S: Unit = Unit {
    label: " mm/s",
    si: 1e-3,
};
const DEG_S: Unit = Unit {
    label: "°/s",
    si: std::f64::consts::PI / 180.0,
};
const NEWTON: Unit = Unit {
    label: " N",
    si: 1.0,
};
const N_PER_MM: Unit = Unit {
    label: " N/mm",
    si: 1e3,
};
const SECOND: Unit = Unit {
    label: " s",
    si: 1.0,
};

/// An optional number of the table within `[lo, hi]` in the file's `unit`, in SI (`default_si`
/// when absent); its field is named after the table's field.
macro_rules! number {
    ($table:expr, $fields:expr, $key:ident, [$lo:expr, $hi:expr], $unit:expr, $default_si:expr) => {
        match &$table.$key {
            None => Ok::<f64, FileError>($default_si),
            Some(v) => Ok($fields.within(
                v,
                concat!("suture.", stringify!($key)),
                $lo,
                $hi,
                $unit.label,
            )? * $unit.si),
        }
    };
}

impl SutureTable {
    /// The suture in SI, checked.
    pub(super) fn spec(&self, fields: &Fields<'_>) -> Result<SutureSpec, FileError> {
        let physics = self.physics(fields)?;
        let plan = self.plan(fields, &physics)?;
        Ok(SutureSpec {
            plan,
            physics,
            switch: self.switch.unwrap_or(true),
            drop_at: match &self.drop_at_s {
                None => None,
                Some(v) => Some(fields.non_negative(v, "suture.drop_at_s")?),
            },
            duration: number!(self, fields, duration_s, [1.0, 600.0], SECOND, 60.0)?,
        })
    }

    /// The task physics: the phantom, the needle, the grasps and the tissue.
    fn physics(&self, fields: &Fields<'_>) -> Result<TaskSpec, FileError> {
        let centre = fields.finite3(&self.phantom_centre_mm, "suture.phantom_centre_mm")?;
        let mut p = TaskSpec::default();
        p.phantom.centre = centre.map(|v| v * MM.si);
        p.phantom.radius = number!(
            self,
            fields,
            phantom_radius_mm,
            [2.0, 50.0],
            MM,
            p.phantom.radius
        )?;
        p.needle.radius = number!(
            self,
            fields,
            needle_radius_mm,
            [1.0, 30.0],
            MM,
            p.needle.radius
        )?;
        p.needle.wire_diameter = number!(
            self,
            fields,
            needle_wire_mm,
            [0.05, 2.0],
            MM,
            p.needle.wire_diameter
        )?;
        p.needle.arc = number!(
            self,
            fields,
            needle_arc_deg,
            [30.0, 359.0],
            DEG,
            p.needle.arc
        )?;
        p.grasp.slip_force = number!(
            self,
            fields,
            slip_force_n,
            [1e-6, 100.0],
            NEWTON,
            p.grasp.slip_force
        )?;
        p.grasp.stiffness = number!(
            self,
            fields,
            grasp_stiffness_n_mm,
            [1e-3, 100.0],
            N_PER_MM,
            p.grasp.stiffness
        )?;
        p.tissue.puncture_force = number!(
            self,
            fields,
            puncture_force_n,
            [1e-3, 20.0],
            NEWTON,
            p.tissue.puncture_force
        )?;
        Ok(p)
    }

    /// The task's plan with the needle of `physics`: entry and exit, the stand, the grasps,
    /// the jaws, speeds, tolerances and the hand-over.
    fn plan(&self, fields: &Fields<'_>, physics: &TaskSpec) -> Result<SuturePlan, FileError> {
        let defaults = SuturePlan::default();
        let needle = NeedleGeometry {
            radius: physics.needle.radius,
            arc: physics.needle.arc,
        };
        let (entry, exit) = self.entry_and_exit(fields, &needle, &defaults)?;
        let height = number!(self, fields, stand_height_mm, [0.0, 100.0], MM, 12e-3)?;
        let d = &defaults;
        Ok(SuturePlan {
            needle,
            ph_t_nd_start: SuturePlan::raised_entry_pose(&needle, &entry, &exit, height),
            entry,
            exit,
            grasp_at: self.grasp_at(fields, &needle, d.grasp_at)?,
            jaw_rpy: self.jaw_rpy(fields)?,
            speed: number!(self, fields, speed_mm_s, [0.1, 50.0], MM_S, d.speed)?,
            turn_speed: number!(
                self,
                fields,
                turn_speed_deg_s,
                [0.5, 180.0],
                DEG_S,
                d.turn_speed
            )?,
            reach_tolerance: number!(
                self,
                fields,
                reach_tolerance_mm,
                [0.01, 5.0],
                MM,
                d.reach_tolerance
            )?,
            turn_tolerance: number!(
                self,
                fields,
                turn_tolerance_deg,
                [0.05, 30.0],
                DEG,
                d.turn_tolerance
            )?,
            entry_tolerance: number!(
                self,
                fields,
                entry_tolerance_mm,
                [0.01, 10.0],
                MM,
                d.entry_tolerance
            )?,
            overshoot: number!(self, fields, overshoot_deg, [0.0, 90.0], DEG, d.overshoot)?,
            pull_overshoot: number!(
                self,
                fields,
                pull_overshoot_deg,
                [0.0, 90.0],
                DEG,
                d.pull_overshoot
            )?,
            phase_timeout: number!(
                self,
                fields,
                phase_timeout_s,
                [0.1, 120.0],
                SECOND,
                d.phase_timeout
            )?,
            handoff_dwell: number!(
                self,
                fields,
                handoff_dwell_s,
                [0.0, 30.0],
                SECOND,
                d.handoff_dwell
            )?,
            handoff_turn: number!(
                self,
                fields,
                handoff_turn_deg,
                [0.0, 45.0],
                DEG,
                d.handoff_turn
            )?,
            approach_height: d.approach_height,
            jaw_open: d.jaw_open,
        })
    }

    /// The planned entry and exit points (m, `{ph}`); the needle must be able to join them.
    fn entry_and_exit(
        &self,
        fields: &Fields<'_>,
        needle: &NeedleGeometry,
        defaults: &SuturePlan,
    ) -> Result<([f64; 3], [f64; 3]), FileError> {
        let point = |v: &Option<Spanned<[f64; 3]>>, name: &str, default: [f64; 3]| {
            v.as_ref().map_or(Ok(default), |v| {
                fields
                    .finite3(v, &format!("suture.{name}"))
                    .map(|p| p.map(|x| x * MM.si))
            })
        };
        let entry = point(&self.entry_mm, "entry_mm", defaults.entry)?;
        let exit = point(&self.exit_mm, "exit_mm", defaults.exit)?;
        let chord = nalgebra::Point3::from(exit) - nalgebra::Point3::from(entry);
        if ctwin_controller::task::entry_pose(
            needle,
            &nalgebra::Point3::from(entry),
            &nalgebra::Point3::from(exit),
        )
        .is_none()
        {
            let span = self
                .exit_mm
                .as_ref()
                .or(self.entry_mm.as_ref())
                .map_or(self.phantom_centre_mm.span(), |v| v.span());
            return Err(fields.error(
                span,
                "suture.exit_mm",
                format!(
                    "entry and exit {:.2} mm apart: the needle's chord must be shorter than its \
                     diameter ({:.2} mm) and not zero",
                    chord.norm() / MM.si,
                    2.0 * needle.radius / MM.si
                ),
            ));
        }
        Ok((entry, exit))
    }

    /// Where along the arc each arm grasps (rad from the tail), arm 1 before arm 2.
    fn grasp_at(
        &self,
        fields: &Fields<'_>,
        needle: &NeedleGeometry,
        default: [f64; 2],
    ) -> Result<[f64; 2], FileError> {
        let Some(v) = &self.grasp_at_deg else {
            return Ok(default);
        };
        let a = fields.finite_array(v, "suture.grasp_at_deg", "two angles (°)")?;
        let arc_deg = needle.arc / DEG.si;
        if !a.iter().all(|x| (0.0..=arc_deg).contains(x)) || a[0] >= a[1] {
            return Err(fields.error(
                v.span(),
                "suture.grasp_at_deg",
                format!(
                    "expected arm 1 before arm 2 along the arc, within 0 to {arc_deg}°, got {a:?}"
                ),
            ));
        }
        Ok(a.map(|x| x * DEG.si))
    }

    /// Each jaw's roll, pitch and yaw at its grasp (rad).
    fn jaw_rpy(&self, fields: &Fields<'_>) -> Result<[[f64; 3]; 2], FileError> {
        let rpy_deg = match &self.jaw_rpy_deg {
            None => DEFAULT_JAW_RPY_DEG,
            Some(v) => {
                let a = *v.get_ref();
                if !a.iter().flatten().all(|x| x.is_finite()) {
                    return Err(fields.error(
                        v.span(),
                        "suture.jaw_rpy_deg",
                        format!("expected two triples of finite angles (°), got {a:?}"),
                    ));
                }
                a
            }
        };
        Ok(rpy_deg.map(|r| r.map(|x| x * DEG.si)))
    }
}
