//! The robot-side stack of ctwin: rigid poses and frames, the endoscope camera model,
//! constant-curvature kinematics with the singularity-robust inverse of Wu et al. (RA-L 2021),
//! and the driver traits through which it talks to a simulator or a real robot.
//!
//! This crate runs on hardware. It must never depend on the simulator, the renderer, wgpu or
//! rapier; `ctwin-tests` checks that in CI.
//!
//! A lab's own code plugs in at two traits: [`control::ArmController`] (one arm's control
//! law; [`control::PoseController`] implements it with the paper's law and ctwin's
//! `tracking`) and [`tracker::MarkerPoseSource`] (the marker tracker; [`tracker::Tracker`]
//! implements it). Registered by name in [`plugin`], they run in the identical
//! [`control::ControlCycle`] wherever ctwin builds one — `ctwin run`, the sandbox, replay and
//! campaigns. `examples/resolved_rate` and `examples/predictive_tracker` are worked examples on
//! [`driver::RayCastCamera`] and [`driver::InMemoryManipulator`].
#![deny(missing_docs)]

pub mod camera;
pub mod control;
pub mod driver;
pub mod error;
pub mod kinematics;
pub mod plugin;
pub mod pose;
pub mod task;
pub mod toml_location;
pub mod tracker;

pub use error::{
    CameraError, ControlError, CycleError, DriverError, KinematicsError, RigFileError, TrackerError,
};
pub use pose::Pose;
