//! What one run does: its arms, camera, seeds, occlusion, recording, suture and faults (SI).
//! The scenario files parse into these; the runner, a robot run and the sandbox run them.

mod faults;
mod images;
mod suture;

pub use faults::Faults;
pub use images::{ImageEncoding, ImageOptions};
pub use suture::{SutureDraw, SutureSpec};

use ctwin_controller::control::{ArmGoal, ControllerConfig};
use ctwin_geometry::Pose;
use ctwin_geometry::camera::StereoRig;
use ctwin_render::RenderSettings;
use ctwin_sim::manipulator::ArmParameters;
use ctwin_tracker::TrackerConfig;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use std::ops::Range;
use std::path::PathBuf;

/// One arm of a run. [`ArmSpec::default`] is the documented default arm (default plant with
/// its mismatch, marker 3, no load, closed loop); set `targets` at least.
#[derive(Clone, Debug)]
pub struct ArmSpec {
    /// Name (topics, summaries), unique in the run.
    pub name: String,
    /// Tip load (kg).
    pub load_kg: f64,
    /// The simulated arm (mounting, geometry, mismatch); its geometry is also the
    /// controller's model.
    pub params: ArmParameters,
    /// Marker on the wrist.
    pub marker_id: u32,
    /// Closed loop (vision feedback) or open loop throughout.
    pub closed_loop: bool,
    /// The controller's settings (its `dt` is replaced by the run's).
    pub control: ControllerConfig,
    /// Target `tc_T_tip` per frame (the believed trocar frame); after the last, it is held.
    pub targets: Vec<Pose>,
    /// Frames (half-open ranges) in which an operation transition forces open loop (the
    /// paper's dual-arm hand-over), closed loop again after each.
    pub operation_transitions: Vec<Range<usize>>,
    /// The registration `tc_T_ll` the controller believes, when it is not the one the
    /// mountings imply (`world_T_tc⁻¹ · world_T_ll`): e.g. one `ctwin identify` estimated.
    pub believed_tc_t_ll: Option<Pose>,
    /// A registered controller by name in place of the built-in law of `control.law`.
    pub controller: Option<String>,
}

impl Default for ArmSpec {
    fn default() -> Self {
        Self {
            name: "arm".into(),
            load_kg: 0.0,
            params: ArmParameters::default(),
            marker_id: 3,
            closed_loop: true,
            control: ControllerConfig::default(),
            targets: Vec::new(),
            operation_transitions: Vec::new(),
            believed_tc_t_ll: None,
            controller: None,
        }
    }
}

/// A hex key over one arm's marker during `frames` (half-open); it slides in during the
/// [`OCCLUDER_TRANSIT_S`] before and out during the same time after.
#[derive(Clone, Debug, PartialEq)]
pub struct Occlusion {
    /// Which arm's marker.
    pub arm: usize,
    /// The frames it hides the marker.
    pub frames: Range<usize>,
}

/// What one run does.
#[derive(Clone, Debug)]
pub struct LoopSpec {
    /// The arms (one at least).
    pub arms: Vec<ArmSpec>,
    /// Control and camera period (s).
    pub dt: f64,
    /// The rig that renders.
    pub rig: StereoRig,
    /// The calibration the tracker uses.
    pub tracker_rig: StereoRig,
    /// The endoscope's left lens, `world_T_ll`. Each arm's controller believes the
    /// registration `tc_T_ll = world_T_tc⁻¹ · world_T_ll` with its believed mounting.
    pub world_t_ll: Pose,
    /// Sensor-noise seed.
    pub seed: u64,
    /// Render settings.
    pub render: RenderSettings,
    /// The tracker's settings.
    pub tracker: TrackerConfig,
    /// A hex key over a marker.
    pub occlusion: Option<Occlusion>,
    /// Write an MCAP file here, with images every this many frames (0: none), naming the
    /// scenario.
    pub record: Option<Recording>,
    /// The dual-arm suture: its task gives the two arms' goals (their `targets` hold only
    /// where each waits at the start).
    pub suture: Option<SutureSpec>,
    /// Injected faults (none by default).
    pub faults: Faults,
    /// A registered marker source by name in place of ctwin's tracker.
    pub marker_source: Option<String>,
    /// The camera's own clock (`None`: an exposure every control period, arriving at once).
    pub camera_clock: Option<ctwin_twin::CameraClock>,
}

/// Where and what to record.
#[derive(Clone, Debug)]
pub struct Recording {
    /// The MCAP file (must not exist).
    pub path: PathBuf,
    /// The images it keeps (whole views, tracker regions).
    pub images: ImageOptions,
    /// The scenario's name, recorded with the setup.
    pub scenario: String,
}

impl LoopSpec {
    /// One arm seen by the documented default endoscope (docs/design.md §5) placed at the default
    /// registration [`default_tc_t_ll`] from its believed trocar; 60 Hz, seed 0,
    /// default rendering, nothing recorded.
    pub fn single_arm(arm: ArmSpec) -> Self {
        let world_t_ll = arm.params.world_t_tc * default_tc_t_ll();
        Self {
            arms: vec![arm],
            dt: 1.0 / 60.0,
            rig: StereoRig::default_endoscope(),
            tracker_rig: StereoRig::default_endoscope(),
            world_t_ll,
            seed: 0,
            render: RenderSettings::default(),
            tracker: TrackerConfig::default(),
            occlusion: None,
            record: None,
            suture: None,
            faults: Faults::default(),
            marker_source: None,
            camera_clock: None,
        }
    }

    /// Frames in the run: the longest arm's targets, or at most the suture's duration.
    pub fn frames(&self) -> usize {
        match &self.suture {
            Some(s) => (s.duration / self.dt).round() as usize,
            None => self.arms.iter().map(|a| a.targets.len()).max().unwrap_or(0),
        }
    }

    /// Each arm's goal in frame `k` of a run without a task: its target then (the last one
    /// held after the path), open loop where the arm runs open loop or an operation transition
    /// covers the frame.
    pub fn path_goals(&self, k: usize) -> Vec<ArmGoal> {
        self.arms
            .iter()
            .map(|a| ArmGoal {
                target: a.targets[k.min(a.targets.len().saturating_sub(1))],
                operation_transition: !a.closed_loop
                    || a.operation_transitions.iter().any(|w| w.contains(&k)),
            })
            .collect()
    }

    /// `tc_T_ll` that arm `k`'s controller believes: its own when given, else the one its
    /// believed mounting implies.
    pub fn registration(&self, k: usize) -> Option<Pose> {
        let arm = self.arms.get(k)?;
        Some(
            arm.believed_tc_t_ll
                .unwrap_or_else(|| arm.params.world_t_tc.inverse() * self.world_t_ll),
        )
    }

    /// Each arm's load as an experimenter knows it: the tip mass and gravity in the left lens.
    pub fn known_loads(&self) -> Vec<KnownLoad> {
        let ll_r_world = self.world_t_ll.rotation.inverse();
        self.arms
            .iter()
            .map(|a| KnownLoad {
                tip_mass_kg: a.load_kg,
                gravity_ll: (ll_r_world * a.params.gravity).into(),
            })
            .collect()
    }
}

/// Seconds the occluding key takes to slide over the marker (and away again).
pub const OCCLUDER_TRANSIT_S: f64 = 0.25;

/// Default `camera.position_mm`, `look_at_mm` and `down`: 60 mm to the −x side of
/// (25, 0, 100) mm, looking along +x_tc with image-down along +y_tc (gravity in the default
/// mounting). The cube scenarios put the camera the same way beside their cube: every tip
/// orientation of the cube path is a rotation about x_tc, so the marker axis stays across the
/// line of sight (60–90° from the optical axis) on the whole path; a camera above would see the
/// far face's rot_x(45°) nearly end-on, where the tracker fails.
pub const DEFAULT_CAMERA_MM: [[f64; 3]; 3] =
    [[-35.0, 0.0, 100.0], [25.0, 0.0, 100.0], [0.0, 1.0, 0.0]];

/// The default `tc_T_ll` ([`DEFAULT_CAMERA_MM`]).
pub fn default_tc_t_ll() -> Pose {
    let [p, a, d] = DEFAULT_CAMERA_MM.map(Vector3::from);
    Pose::looking_at(p * 1e-3, a * 1e-3, d).expect("the default camera is not degenerate")
}

/// The load on an arm as the experimenter knows it: what hangs at the tip, and which way
/// gravity points in the camera (the left lens), so that its direction in the trocar frame
/// follows from whatever registration is being estimated.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct KnownLoad {
    /// Mass hanging at the tip (kg).
    pub tip_mass_kg: f64,
    /// Gravity in `{ll}` (m/s²).
    pub gravity_ll: [f64; 3],
}
