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
//! handoff_dwell_s = 0.5          # both hold at least this long before arm 1 lets go (0.5)
//! handoff_turn_deg = 11.46       # arm 1 turns the needle on this far while both hold (0.2 rad)
//! grasp_reach_mm = 1.0           # a jaw closing this near the wire takes it (1)
//! slip_force_n = 3.0             # a grasp holding more lets go (3)
//! grasp_stiffness_n_mm = 0.3     # the compliant grasp of two (0.3)
//! puncture_force_n = 0.3         # the grape's skin gives at this (0.3)
//! load_lag_s = 0.08              # the rods' tip loads lag the grasps by this (0.08)
//! drop_at_s = 4.0                # fault injection: arm 1's jaw opens at this time (none)
//! ```

use crate::runner::suture::SutureSpec;
use crate::twin::DEFAULT_LOAD_LAG_S;
use ctwin_controller::task::{NeedleGeometry, SuturePlan};
use ctwin_controller::toml_location::{Fields, FileError};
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
    grasp_reach_mm: Option<Spanned<f64>>,
    #[serde(default)]
    slip_force_n: Option<Spanned<f64>>,
    #[serde(default)]
    grasp_stiffness_n_mm: Option<Spanned<f64>>,
    #[serde(default)]
    puncture_force_n: Option<Spanned<f64>>,
    #[serde(default)]
    load_lag_s: Option<Spanned<f64>>,
    #[serde(default)]
    drop_at_s: Option<Spanned<f64>>,
}

/// The jaw orientations the default scene's arms reach the needle with: arm 1 from +x
/// (its tip along −z_nd), arm 2 from −x; their rolls put each stem's rotation mid-range
/// over its turn of the needle.
pub const DEFAULT_JAW_RPY_DEG: [[f64; 3]; 2] = [[180.0, 0.0, 225.0], [0.0, 0.0, 270.0]];

impl SutureTable {
    /// The suture in SI, checked.
    pub(super) fn spec(&self, fields: &Fields<'_>) -> Result<SutureSpec, FileError> {
        let f = |name: &str| format!("suture.{name}");
        // An optional number within [lo, hi], in the file's unit, times `si`.
        let num = |v: &Option<Spanned<f64>>,
                   name: &str,
                   lo: f64,
                   hi: f64,
                   unit: &str,
                   default_si: f64,
                   si: f64|
         -> Result<f64, FileError> {
            match v {
                None => Ok(default_si),
                Some(v) => Ok(fields.within(v, &f(name), lo, hi, unit)? * si),
            }
        };
        let mm = 1e-3;
        let deg = std::f64::consts::PI / 180.0;
        let centre = fields.finite3(&self.phantom_centre_mm, &f("phantom_centre_mm"))?;
        let defaults = SuturePlan::default();
        let mut physics = TaskSpec::default();
        physics.phantom.centre = centre.map(|v| v * mm);
        physics.phantom.radius = num(
            &self.phantom_radius_mm,
            "phantom_radius_mm",
            2.0,
            50.0,
            " mm",
            physics.phantom.radius,
            mm,
        )?;
        physics.needle.radius = num(
            &self.needle_radius_mm,
            "needle_radius_mm",
            1.0,
            30.0,
            " mm",
            physics.needle.radius,
            mm,
        )?;
        physics.needle.wire_diameter = num(
            &self.needle_wire_mm,
            "needle_wire_mm",
            0.05,
            2.0,
            " mm",
            physics.needle.wire_diameter,
            mm,
        )?;
        physics.needle.arc = num(
            &self.needle_arc_deg,
            "needle_arc_deg",
            30.0,
            359.0,
            "°",
            physics.needle.arc,
            deg,
        )?;
        physics.grasp.reach = num(
            &self.grasp_reach_mm,
            "grasp_reach_mm",
            0.01,
            10.0,
            " mm",
            physics.grasp.reach,
            mm,
        )?;
        physics.grasp.slip_force = num(
            &self.slip_force_n,
            "slip_force_n",
            1e-6,
            100.0,
            " N",
            physics.grasp.slip_force,
            1.0,
        )?;
        physics.grasp.stiffness = num(
            &self.grasp_stiffness_n_mm,
            "grasp_stiffness_n_mm",
            1e-3,
            100.0,
            " N/mm",
            physics.grasp.stiffness,
            1e3,
        )?;
        physics.tissue.puncture_force = num(
            &self.puncture_force_n,
            "puncture_force_n",
            1e-3,
            20.0,
            " N",
            physics.tissue.puncture_force,
            1.0,
        )?;
        let needle = NeedleGeometry {
            radius: physics.needle.radius,
            arc: physics.needle.arc,
        };
        let point = |v: &Option<Spanned<[f64; 3]>>, name: &str, default: [f64; 3]| {
            v.as_ref().map_or(Ok(default), |v| {
                fields.finite3(v, &f(name)).map(|p| p.map(|x| x * mm))
            })
        };
        let entry = point(&self.entry_mm, "entry_mm", defaults.entry)?;
        let exit = point(&self.exit_mm, "exit_mm", defaults.exit)?;
        let chord = nalgebra::Point3::from(exit) - nalgebra::Point3::from(entry);
        if ctwin_controller::task::entry_pose(
            &needle,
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
                &f("exit_mm"),
                format!(
                    "entry and exit {:.2} mm apart: the needle's chord must be shorter than its \
                     diameter ({:.2} mm) and not zero",
                    chord.norm() / mm,
                    2.0 * needle.radius / mm
                ),
            ));
        }
        let height = num(
            &self.stand_height_mm,
            "stand_height_mm",
            0.0,
            100.0,
            " mm",
            12e-3,
            mm,
        )?;
        let grasp_at = match &self.grasp_at_deg {
            None => defaults.grasp_at,
            Some(v) => {
                let a = fields.finite_array(v, &f("grasp_at_deg"), "two angles (°)")?;
                let arc_deg = needle.arc / deg;
                if !a.iter().all(|x| (0.0..=arc_deg).contains(x)) || a[0] >= a[1] {
                    return Err(fields.error(
                        v.span(),
                        &f("grasp_at_deg"),
                        format!(
                            "expected arm 1 before arm 2 along the arc, within 0 to {arc_deg}°, got {a:?}"
                        ),
                    ));
                }
                a.map(|x| x * deg)
            }
        };
        let jaw_rpy = match &self.jaw_rpy_deg {
            None => DEFAULT_JAW_RPY_DEG,
            Some(v) => {
                let a = *v.get_ref();
                if !a.iter().flatten().all(|x| x.is_finite()) {
                    return Err(fields.error(
                        v.span(),
                        &f("jaw_rpy_deg"),
                        format!("expected two triples of finite angles (°), got {a:?}"),
                    ));
                }
                a
            }
        }
        .map(|r| r.map(|x| x * deg));
        let plan = SuturePlan {
            needle,
            ph_t_nd_start: SuturePlan::raised_entry_pose(&needle, &entry, &exit, height),
            entry,
            exit,
            grasp_at,
            jaw_rpy,
            speed: num(
                &self.speed_mm_s,
                "speed_mm_s",
                0.1,
                50.0,
                " mm/s",
                defaults.speed,
                mm,
            )?,
            turn_speed: num(
                &self.turn_speed_deg_s,
                "turn_speed_deg_s",
                0.5,
                180.0,
                "°/s",
                defaults.turn_speed,
                deg,
            )?,
            reach_tolerance: num(
                &self.reach_tolerance_mm,
                "reach_tolerance_mm",
                0.01,
                5.0,
                " mm",
                defaults.reach_tolerance,
                mm,
            )?,
            turn_tolerance: num(
                &self.turn_tolerance_deg,
                "turn_tolerance_deg",
                0.05,
                30.0,
                "°",
                defaults.turn_tolerance,
                deg,
            )?,
            entry_tolerance: num(
                &self.entry_tolerance_mm,
                "entry_tolerance_mm",
                0.01,
                10.0,
                " mm",
                defaults.entry_tolerance,
                mm,
            )?,
            overshoot: num(
                &self.overshoot_deg,
                "overshoot_deg",
                0.0,
                90.0,
                "°",
                defaults.overshoot,
                deg,
            )?,
            pull_overshoot: num(
                &self.pull_overshoot_deg,
                "pull_overshoot_deg",
                0.0,
                90.0,
                "°",
                defaults.pull_overshoot,
                deg,
            )?,
            phase_timeout: num(
                &self.phase_timeout_s,
                "phase_timeout_s",
                0.1,
                120.0,
                " s",
                defaults.phase_timeout,
                1.0,
            )?,
            handoff_dwell: num(
                &self.handoff_dwell_s,
                "handoff_dwell_s",
                0.0,
                30.0,
                " s",
                defaults.handoff_dwell,
                1.0,
            )?,
            handoff_turn: num(
                &self.handoff_turn_deg,
                "handoff_turn_deg",
                0.0,
                45.0,
                "°",
                defaults.handoff_turn,
                deg,
            )?,
            approach_height: defaults.approach_height,
            jaw_open: defaults.jaw_open,
        };
        let spec = SutureSpec {
            plan,
            physics,
            switch: self.switch.unwrap_or(true),
            load_lag: num(
                &self.load_lag_s,
                "load_lag_s",
                0.0,
                1.0,
                " s",
                DEFAULT_LOAD_LAG_S,
                1.0,
            )?,
            drop_at: match &self.drop_at_s {
                None => None,
                Some(v) => Some(fields.non_negative(v, &f("drop_at_s"))?),
            },
            duration: num(&self.duration_s, "duration_s", 1.0, 600.0, " s", 60.0, 1.0)?,
        };
        Ok(spec)
    }
}
