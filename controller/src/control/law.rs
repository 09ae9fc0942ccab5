//! The plug-in point for a control law: what one arm's controller is given each cycle and what
//! it must answer. [`PoseController`](super::PoseController) (the paper's law and ctwin's
//! `tracking`) implements it; a lab's own controller implements it too and then runs in the
//! identical cycle — on the twin, a recording, a robot over the transport — in the sandbox,
//! replay and campaigns (registered by name with
//! [`register_controller`](crate::plugin::register_controller)).

use super::config::ControllerConfig;
use super::mode::{Mode, ModeEvent};
use crate::driver::{JointState, Timestamp};
use crate::error::ControlError;
use crate::kinematics::{Configuration, ManipulatorGeometry};
use ctwin_assets::catalog::MarkerDesign;
use ctwin_geometry::Pose;
use nalgebra::Vector6;

/// One arm as the cycle runs it.
#[derive(Clone, Debug)]
pub struct ArmSetup {
    /// A short name (`"left"`, `"psm1"`), unique in the cycle.
    pub name: String,
    /// The wrist marker on its tip (ids unique in the cycle).
    pub marker: MarkerDesign,
    /// The controller's kinematic model.
    pub geometry: ManipulatorGeometry,
    /// `tc_T_ll`: the endoscope's registration to this arm's trocar.
    pub tc_t_ll: Pose,
    /// `wm_T_tip`: the marker's installation on the tip.
    pub wm_t_tip: Pose,
    /// Gains, dead-zones, switching and limits; its `dt` is the nominal period.
    pub config: ControllerConfig,
    /// A controller registered by this name ([`crate::plugin::register_controller`]) in
    /// place of the built-in law of `config.law`; `None` for the built-in one.
    pub controller: Option<String>,
}

/// What an arm is asked to do this cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmGoal {
    /// The wanted `tc_T_tip`.
    pub target: Pose,
    /// Force open loop (the paper's operation transition, e.g. both grippers on the needle).
    pub operation_transition: bool,
}

/// What one control cycle decided.
#[derive(Clone, Debug, PartialEq)]
pub struct ControlOutput {
    /// The configuration rate to command (within every limit).
    pub rate: Vector6<f64>,
    /// The mode the cycle ran in.
    pub mode: Mode,
    /// `tc_T_tip` the cycle fed back (vision, prediction, or the kinematics in open loop).
    pub current: Pose,
    /// `tc_T_tip` from vision this cycle, when accepted.
    pub vision: Option<Pose>,
    /// The error of eq. (8) `[ε_p; ε_R]` (m, rad) against the fed-back pose.
    pub error: Vector6<f64>,
    /// Mode changes and rejected measurements of this cycle.
    pub events: Vec<ModeEvent>,
}

/// The tracker's pose of an arm's marker in one frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VisionPose {
    /// The frame's mid-exposure stamp.
    pub stamp: Timestamp,
    /// `ll_T_wm`, as the tracker reported it.
    pub ll_t_wm: Pose,
    /// `tc_T_tip` from it by eq. (7), with the arm's registration.
    pub tc_t_tip: Pose,
    /// The fit's standard deviation of position (m) and orientation (rad); `NaN` when the
    /// source gives none.
    pub std: [f64; 2],
    /// The measured configuration at the frame's stamp (interpolated in the cycle's joint
    /// history): what the arm was doing when the frame was exposed, against which its pose
    /// is judged.
    pub configuration_at_stamp: Configuration,
}

/// One arm's inputs to a control cycle.
#[derive(Clone, Copy, Debug)]
pub struct ControlInput<'a> {
    /// The cycle's time: the joint state's stamp in seconds since the first joint state the
    /// cycle heard (now, on the arms' clock). Later every cycle.
    pub time: f64,
    /// From the frame's mid-exposure stamp to the joint state's (s, ≥ 0): how old the vision
    /// pose is now (0 in lock-step, and on cycles without a new frame).
    pub latency: f64,
    /// A new frame came this cycle (whether or not it showed this arm's marker): without
    /// one, a missing `vision` says nothing about the marker.
    pub frame_arrived: bool,
    /// The camera's frame period as the cycle measures it (s; the control period until two
    /// frames have come): how long a frame's correction stands before the next is due.
    pub frame_period: f64,
    /// The joint state read this cycle.
    pub measured: &'a JointState,
    /// The tracker's pose of this arm's marker, or `None` (not seen, no frame, frozen camera).
    pub vision: Option<VisionPose>,
    /// What the arm is asked to do.
    pub goal: &'a ArmGoal,
}

/// One arm's controller as the cycle drives it. Every method is called from the cycle's
/// thread; `Send` lets a session move the cycle to a worker.
pub trait ArmController: Send {
    /// The law's name (`"paper_pd"`, `"tracking"`, a plug-in's registered name): summaries
    /// and recordings say which law ran.
    fn law_name(&self) -> &str;

    /// One cycle: decide the configuration rate to command, within the arm's limits.
    fn step(&mut self, input: &ControlInput<'_>) -> Result<ControlOutput, ControlError>;

    /// A cycle without a joint state (`measured_js` failed) at `time`: what to command (a law
    /// must ramp towards rest, never jump).
    fn hold(&mut self, time: f64) -> Result<ControlOutput, ControlError>;

    /// The driver refused the last command: the device still runs `running`.
    fn command_refused(&mut self, running: Vector6<f64>) {
        let _ = running;
    }

    /// The mode the last cycle ran in.
    fn mode(&self) -> Mode;

    /// `tc_T_tip` as far as vision vouches for it after the last cycle (a lost marker's
    /// region is predicted from it); `None` lets the cycle predict from the pose fed back.
    fn anchor(&self) -> Option<Pose> {
        None
    }

    /// The camera's timing as the cycle measured it from the frames' stamps and arrivals
    /// (called when it changes): a law whose gains follow the timing re-derives them.
    fn camera_timing(&mut self, timing: &crate::control::CameraTiming) {
        let _ = timing;
    }
}
