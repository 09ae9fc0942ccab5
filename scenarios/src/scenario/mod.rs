//! Closed-loop scenario files (TOML; mm, degrees, grams and seconds at this edge). Every key
//! but `name`, `manipulator.load_g`, `control.mode` and `path.kind` (with what its kind needs)
//! is optional; the comments give the defaults.
//!
//! One arm:
//!
//! ```toml
//! name = "cube-120g-closed"
//! seed = 1                       # sensor noise (0)
//! frame_rate_hz = 60             # control rate, and the camera's unless [camera] gives its own (60)
//! duration_s = 30.0              # cut the paths, or hold their last targets, to this length
//! [manipulator]
//! load_g = 120.0                 # tip load
//! mismatch = true                # the simulator's documented plant mismatch (true)
//! marker_id = 3                  # catalog marker on the wrist (3)
//! plant = "plant.toml"           # the plant's parameters from a plant file (`ctwin identify`
//!                                #   writes one), over the default plant; with mismatch = true
//! mounting_position_mm = [0.0, 0.0, 0.0]   # world_T_tc (stem along world −x, gravity
//! mounting_rpy_deg = [-90.0, 0.0, 90.0]    #   along +y_tc: the simulator's default)
//! [manipulator.geometry]         # the nominal geometry (docs/design.md §3), shared by plant and model
//! outer_diameter_mm = 8.0
//! segment1_length_mm = 40.0
//! rigid_link_mm = 10.0
//! segment2_length_mm = 25.0
//! tip_offset_mm = 15.0
//! [camera]
//! rig = "../../geometry/rigs/default.toml"   # stereo rig file, relative to this file
//! tracker_rig = "wrong.toml"     # the calibration the tracker believes (the rig)
//! position_mm = [-35.0, 0.0, 100.0]  # left lens in {tc} (in {world} with [[arm]])
//! look_at_mm = [25.0, 0.0, 100.0]    # where its optical axis points
//! down = [0.0, 1.0, 0.0]             # image-down direction
//! registration = "plant.toml"        # the registration the controller believes: a plant
//!                                    #   file's [registration] ll_T_tc (single-arm form; the
//!                                    #   lens pose above still places the camera)
//! rate_hz = 15.0                     # the camera's own clock: its frame rate (frame_rate_hz)
//! latency_ms = 100.0                 #   from mid-exposure to arrival (0; ≥ half the exposure)
//! latency_jitter_ms = 10.0           #   seeded spread added to it, uniform in [0, jitter] (0)
//! exposure_ms = 0.0                  #   exposure: the motion over it blurs the image, at the
//!                                    #   control period's instants within it (0)
//! [control]
//! mode = "closed"                # "closed" (vision feedback) or "open"
//! vision_timeout_s = 2.0         # predicted (eq. 10) this long without vision, then open (2)
//! feed_forward = 0.0             # target-velocity feed-forward, 0 (eq. 9) to 1 (0)
//! law = "paper_pd"               # "paper_pd" (eq. 9), "tracking", or a registered
//!                                #   controller's name ("paper_pd"; `ctwin run --law` overrides)
//! gains = "derived"              # "derived": P capped at what the camera's timing allows
//!                                #   (docs/closed-loop.md); "fixed": as given ("derived")
//! p_position_per_s = 6.0         # the file's law's P on position (paper_pd 6, tracking 12)
//! p_orientation_per_s = 6.0      #   and on orientation (paper_pd 6, tracking 12)
//! d_position = 0.5               # D of eq. (9) on position and orientation (0.5)
//! d_orientation = 0.5
//! delay_compensation = true      # judge each frame at its stamp, carry its correction to
//!                                #   now (true; false: the paper's law as published)
//! [tracker]
//! source = "ctwin"               # ctwin's tracker, or a registered marker source ("ctwin")
//! [path]
//! kind = "cube"                  # "cube" (the paper's box), "hold" or "waypoints"
//! size_mm = [20.0, 40.0, 40.0]   # cube: x (between the two orientation faces), y, z
//! centre_mm = [25.0, 0.0, 95.0]  # cube: centre in {tc}
//! speed_mm_s = 10.0              # cube, waypoints: tip speed along the path
//! tilt_deg = 45.0                # cube: R_t = rot_x(tilt) on the far x face, I on the near (45)
//! position_mm = [0.0, 0.0, 110.0]  # hold: target position in {tc}
//! rpy_deg = [0.0, 0.0, 0.0]        # hold: target orientation
//! duration_s = 3.0                 # hold: how long
//! angular_speed_deg_s = 30.0       # waypoints: turning speed (30)
//! [[path.waypoints]]               # waypoints: the first is the start
//! position_mm = [25.0, 0.0, 95.0]
//! rpy_deg = [0.0, 0.0, 0.0]        # (0, 0, 0)
//! speed_mm_s = 5.0                 # to reach this one (the path's speed)
//! hold_s = 0.5                     # stay this long once there (0)
//! [occlusion]                    # optional: a hex key slides in over the marker, hides it
//! start_s = 2.0                  #   from start_s to end_s, and slides out again
//! end_s = 2.5
//! arm = "left"                   #   with [[arm]]: whose marker (the first arm's)
//! [render]                       # as in scene files
//! supersampling = 2              # 1 (no anti-aliasing) to 4 (2)
//! msaa_samples = 1               # 1 (off) or 4 (1)
//! marker_anisotropy = 8          # the labels' anisotropic filter: 1 (off), 2, 4, 8, 16 (8)
//! sensor = "endoscope"           # "endoscope" (noise, blur) or "ideal"
//! [[operation_transition]]      # optional, any number: the arm forced into open loop (the
//! start_s = 10.0                 #   paper's dual-arm hand-over), closed loop again after
//! end_s = 12.0
//! [output]
//! mcap = true                    # write run.mcap (true)
//! images_every = 30              # frames between recorded whole views of both lenses; 0: none (30)
//! image_format = "jpeg"          # their encoding: "jpeg" or "png" ("jpeg")
//! jpeg_quality = 85              # 1 to 100 (85)
//! image_scale = 0.5              # their resolution against the camera's, (0, 1] (0.5)
//! regions_every = 0              # frames between recorded tracker regions (lossless grey);
//!                                #   0: none; 1 for `ctwin replay` (0)
//! plots = true                   # write path.png and errors.png (true)
//! ```
//!
//! Several arms under one endoscope: instead of the top-level `manipulator`, `control`, `path`
//! and `operation_transition`, one `[[arm]]` table per arm with a unique `name` and those four
//! under it (`[arm.manipulator]`, `[arm.control]`, `[arm.path]`,
//! `[[arm.operation_transition]]`), each trocar's mounting `world_T_tc` given by its
//! `manipulator.mounting_*`. The camera is then placed in `{world}`, and each arm's controller
//! believes the registration `tc_T_ll = world_T_tc⁻¹ · world_T_ll`. Marker ids must differ.
//!
//! The dual-arm suture: a `[suture]` table (its keys are documented in `suture_file.rs`)
//! with exactly two `[[arm]]`s and no `path` under them: the task plans each arm's motion.
//!
//! A `[randomize]` and a `[campaign]` table say what `ctwin campaign` draws afresh for each
//! run and what a run's success is (`campaign_file.rs`); a `[faults]` table injects seeded
//! faults into the twin's devices (`faults_file.rs`). `ctwin run` runs a scenario's faults;
//! its randomisation is drawn only by a campaign.
//!
//! Bad files are reported as `file:line: field: what was expected`.

mod arm_file;
mod camera_file;
mod campaign_file;
mod faults_file;
mod file;
mod output_file;
mod path_file;
mod paths;
mod reader;
mod suture_file;
mod tables;

pub use suture_file::DEFAULT_JAW_RPY_DEG;

pub use campaign_file::{Randomize, SuccessCriterion};
pub use file::{load_scenario, parse_scenario};
pub use paths::{cube_path, waypoint_path};

use crate::spec::{ArmSpec, Faults, ImageOptions, LoopSpec, Occlusion, Recording};
use ctwin_controller::control::ControllerConfig;
use ctwin_geometry::Pose;
use ctwin_geometry::camera::StereoRig;
use ctwin_render::RenderSettings;
use ctwin_sim::manipulator::{ArmParameters, Mismatch};
use ctwin_tracker::TrackerConfig;

/// Seconds a cube or waypoint run holds its first target before the path starts; the
/// following error is taken after it (the paper's runs start from a settled tip).
pub const SETTLE_S: f64 = 2.0;

/// Default turning speed of a waypoint path (rad/s).
pub const DEFAULT_ANGULAR_SPEED: f64 = 30.0 * std::f64::consts::PI / 180.0;

/// One leg of a waypoint path.
#[derive(Clone, Debug, PartialEq)]
pub struct Leg {
    /// `tc_T_tip` at its end.
    pub target: Pose,
    /// Tip speed on the way (m/s).
    pub speed: f64,
    /// Hold at the end (s).
    pub hold: f64,
}

/// The target path.
#[derive(Clone, Debug, PartialEq)]
pub enum PathKind {
    /// The paper's cube: the edges of a box, orientation `rot_x(tilt)` on the far x face and
    /// `I` on the near one (slerped along the edges between them).
    Cube {
        /// Extent along x, y, z of `{tc}` (m).
        size: [f64; 3],
        /// Centre in `{tc}` (m).
        centre: [f64; 3],
        /// Tip speed along the edges (m/s).
        speed: f64,
        /// Orientation on the far face (rad).
        tilt: f64,
    },
    /// One pose held.
    Hold {
        /// `tc_T_tip` target.
        target: Pose,
        /// Duration (s).
        duration: f64,
    },
    /// Straight legs between poses, the orientation slerped along each leg.
    Waypoints {
        /// `tc_T_tip` at the start.
        start: Pose,
        /// The legs.
        legs: Vec<Leg>,
        /// Turning speed (rad/s): a leg lasts as long as its longer of moving and turning.
        angular_speed: f64,
    },
}

/// What a run writes besides `summary.json`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OutputOptions {
    /// Write `run.mcap`.
    pub mcap: bool,
    /// The images the recording keeps.
    pub images: ImageOptions,
    /// Write the PNG plots.
    pub plots: bool,
}

impl Default for OutputOptions {
    fn default() -> Self {
        Self {
            mcap: true,
            images: ImageOptions::default(),
            plots: true,
        }
    }
}

/// One arm of a scenario (SI).
#[derive(Clone, Debug, PartialEq)]
pub struct ArmScenario {
    /// Name (`"arm"` in the single-arm form).
    pub name: String,
    /// Tip load (kg).
    pub load_kg: f64,
    /// The simulated arm: mounting, geometry, mismatch.
    pub params: ArmParameters,
    /// Catalog marker on the wrist.
    pub marker_id: u32,
    /// Closed loop?
    pub closed_loop: bool,
    /// The controller's settings (`dt` from the frame rate).
    pub control: ControllerConfig,
    /// Path.
    pub path: PathKind,
    /// Windows (s) in which an operation transition forces open loop.
    pub operation_transitions: Vec<(f64, f64)>,
    /// The registration `tc_T_ll` the controller believes, when the scenario gives one
    /// (`camera.registration`), instead of the one the mountings imply.
    pub believed_tc_t_ll: Option<Pose>,
    /// A registered controller (`control.law` naming one) in place of the built-in law.
    pub controller: Option<String>,
}

/// A hex key over one arm's marker from `start` to `end` (s).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OcclusionWindow {
    /// Whose marker (index into the arms).
    pub arm: usize,
    /// Start (s).
    pub start: f64,
    /// End (s).
    pub end: f64,
}

/// A parsed scenario (SI).
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    /// Name.
    pub name: String,
    /// Seed.
    pub seed: u64,
    /// What `ctwin campaign` draws afresh per run (`[randomize]`).
    pub randomize: Option<Randomize>,
    /// When a campaign's run succeeds (`[campaign]`).
    pub success: SuccessCriterion,
    /// The devices' injected faults (`[faults]`; none by default).
    pub faults: Faults,
    /// Control and camera period (s).
    pub dt: f64,
    /// The arms (one in the single-arm form).
    pub arms: Vec<ArmScenario>,
    /// Whether the file used `[[arm]]` tables.
    pub multi_arm: bool,
    /// The rig that renders.
    pub rig: StereoRig,
    /// The calibration the tracker uses (the rig unless the scenario gives another).
    pub tracker_rig: StereoRig,
    /// The endoscope's left lens `world_T_ll`.
    pub world_t_ll: Pose,
    /// Length of the run (s), when it is not the paths' own.
    pub duration: Option<f64>,
    /// Occlusion window.
    pub occlusion: Option<OcclusionWindow>,
    /// How the endoscope images are rendered.
    pub render: RenderSettings,
    /// Outputs.
    pub output: OutputOptions,
    /// The dual-arm suture (`[suture]`): its task drives the two arms, which wait at their
    /// `path`s' hold targets (where the task starts them).
    pub suture: Option<crate::spec::SutureSpec>,
    /// A registered marker source (`[tracker] source`) in place of ctwin's tracker.
    pub marker_source: Option<String>,
    /// The camera's own clock (`[camera] rate_hz`, `latency_ms`, …), when the file gives one.
    pub camera_clock: Option<ctwin_twin::CameraClock>,
}

impl ArmScenario {
    /// Whether the plant differs from the model (`manipulator.mismatch`).
    pub fn has_mismatch(&self) -> bool {
        self.params.mismatch != Mismatch::none()
    }

    /// Frames at the start that are settling, not following (a path's initial hold).
    pub fn settle_frames(&self, dt: f64) -> usize {
        match self.path {
            PathKind::Cube { .. } | PathKind::Waypoints { .. } => (SETTLE_S / dt).round() as usize,
            PathKind::Hold { .. } => 0,
        }
    }

    /// The target of every frame at period `dt`, cut or held to `duration` when given.
    /// `fast` shrinks a cube to a quarter of its size (same speed) and halves a hold, a
    /// waypoint path's holds and the duration: the CI-sized run, labelled as such by the caller.
    pub fn targets(&self, dt: f64, duration: Option<f64>, fast: bool) -> Vec<Pose> {
        let mut targets = match &self.path {
            PathKind::Hold { target, duration } => {
                let n = (duration / dt).round().max(1.0) as usize;
                let n = if fast { n.div_ceil(2) } else { n };
                vec![*target; n]
            }
            PathKind::Cube {
                size,
                centre,
                speed,
                tilt,
            } => {
                let scale = if fast { 0.25 } else { 1.0 };
                cube_path(size.map(|s| s * scale), *centre, *speed, *tilt, dt)
            }
            PathKind::Waypoints {
                start,
                legs,
                angular_speed,
            } => {
                let hold_scale = if fast { 0.5 } else { 1.0 };
                waypoint_path(start, legs, *angular_speed, hold_scale, dt)
            }
        };
        if let Some(d) = duration {
            let d = if fast { d / 2.0 } else { d };
            let n = (d / dt).round().max(1.0) as usize;
            let last = *targets.last().expect("every path has a target");
            targets.resize(n, last);
        }
        targets
    }
}

impl Scenario {
    /// Frames (half-open) of a window given in seconds.
    pub fn frames_of(&self, (a, b): (f64, f64)) -> std::ops::Range<usize> {
        let f = |t: f64| (t / self.dt).round() as usize;
        f(a)..f(b)
    }

    /// `tc_T_ll` that arm `k`'s controller believes.
    pub fn tc_t_ll(&self, k: usize) -> Option<Pose> {
        let arm = self.arms.get(k)?;
        Some(
            arm.believed_tc_t_ll
                .unwrap_or_else(|| arm.params.world_t_tc.inverse() * self.world_t_ll),
        )
    }

    /// Frames of settling at the start: the longest of the arms' (see
    /// [`ArmScenario::settle_frames`]).
    pub fn settle_frames(&self) -> usize {
        self.arms
            .iter()
            .map(|a| a.settle_frames(self.dt))
            .max()
            .unwrap_or(0)
    }

    /// The run this scenario describes (`fast`: the CI-sized form), recording into `record`.
    pub fn loop_spec(&self, fast: bool, record: Option<Recording>) -> LoopSpec {
        let arms = self
            .arms
            .iter()
            .map(|a| ArmSpec {
                name: a.name.clone(),
                load_kg: a.load_kg,
                params: a.params.clone(),
                marker_id: a.marker_id,
                closed_loop: a.closed_loop,
                control: a.control,
                targets: a.targets(self.dt, self.duration, fast),
                operation_transitions: a
                    .operation_transitions
                    .iter()
                    .map(|w| self.frames_of(*w))
                    .collect(),
                believed_tc_t_ll: a.believed_tc_t_ll,
                controller: a.controller.clone(),
            })
            .collect();
        LoopSpec {
            arms,
            dt: self.dt,
            rig: self.rig.clone(),
            tracker_rig: self.tracker_rig.clone(),
            world_t_ll: self.world_t_ll,
            seed: self.seed,
            render: self.render,
            tracker: TrackerConfig::default(),
            occlusion: self.occlusion.map(|o| Occlusion {
                arm: o.arm,
                frames: self.frames_of((o.start, o.end)),
            }),
            record,
            suture: self.suture.clone(),
            faults: self.faults.clone(),
            marker_source: self.marker_source.clone(),
            camera_clock: self.camera_clock,
        }
    }

    /// Run every arm under the law `name` (`ctwin run --law`): a built-in one or a registered
    /// controller. The error lists the laws there are.
    pub fn set_law(&mut self, name: &str) -> Result<(), String> {
        for arm in &mut self.arms {
            arm.controller = arm_file::choose_law(name, &mut arm.control)?;
        }
        Ok(())
    }

    /// The law every arm runs under, by name, when they agree (`None`: they differ).
    pub fn law(&self) -> Option<String> {
        let name = |a: &ArmScenario| {
            a.controller
                .clone()
                .unwrap_or_else(|| a.control.law.name().to_string())
        };
        let first = name(self.arms.first()?);
        self.arms.iter().all(|a| name(a) == first).then_some(first)
    }
}

#[cfg(test)]
mod camera_clock_tests;
#[cfg(test)]
mod law_tests;
#[cfg(test)]
mod multi_arm_tests;
#[cfg(test)]
mod suture_draw_tests;
#[cfg(test)]
mod tests;
