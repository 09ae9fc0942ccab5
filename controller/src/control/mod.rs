//! The closed-loop pose controller of the paper's §IV.B (Fig. 9, docs/design.md §8): tip pose from
//! vision by eq. (7), errors of eq. (8) with dead-zones, the PD law of eq. (9), the
//! singularity-robust inverse of eq. (6), the kinematic prediction of eq. (10) when vision is
//! missing, and the switching between closed-loop, predicted and open-loop modes. It talks to
//! nothing: the caller feeds it the measured configuration and the tracker's `ll_T_wm`, and
//! sends the configuration rate it returns through a [`crate::driver::ManipulatorDriver`].

mod config;
pub mod cycle;
mod feedback;
mod law;
mod limits;
mod mode;
mod pose_controller;
pub mod timing;
mod tracking;

pub use crate::error::ControlError;
pub use config::{ControlLaw, ControllerConfig, EffectiveGains, GainMode, TrackingConfig};
pub use cycle::{ArmCycle, ControlCycle, CycleCounters, CycleOutcome, CycleReport, CycleTimings};
pub use law::{ArmController, ArmGoal, ArmSetup, ControlInput, ControlOutput, VisionPose};
pub use limits::MotionLimits;
pub use mode::{Mode, ModeCause, ModeEvent};
pub use pose_controller::PoseController;
pub use timing::{CameraTiming, GainLimit, TimingError, TimingMonitor};

#[cfg(test)]
mod cycle_tests;
