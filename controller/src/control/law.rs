//! The plug-in point for a control law: what one arm's controller is given each cycle and what
//! it must answer. [`PoseController`](super::PoseController) (the paper's law and ctwin's
//! `tracking`) implements it; a lab's own controller implements it too and then runs in the
//! identical cycle — on the twin, a recording, a robot over the transport — in the sandbox,
//! replay and campaigns (registered by name with
//! [`register_controller`](crate::plugin::register_controller)).

use super::{ArmGoal, ControlError, ControlOutput, Mode};
use crate::Pose;
use crate::driver::{JointState, Timestamp};
use nalgebra::Vector6;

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
}

/// One arm's inputs to a control cycle.
#[derive(Clone, Copy, Debug)]
pub struct ControlInput<'a> {
    /// The cycle's time: the frame's stamp in seconds since the first frame (for a frame that
    /// did not come, a nominal period on). Later every cycle.
    pub time: f64,
    /// From the frame's stamp to the joint state's (s, ≥ 0): how old the vision pose is when
    /// the command goes out (0 in lock-step).
    pub latency: f64,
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
}
