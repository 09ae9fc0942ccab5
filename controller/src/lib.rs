//! The robot-side stack of ctwin: rigid poses and frames, the endoscope camera model,
//! constant-curvature kinematics with the singularity-robust inverse of Wu et al. (RA-L 2021),
//! and the driver traits through which it talks to a simulator or a real robot.
//!
//! This crate runs on hardware. It must never depend on the simulator, the renderer, wgpu or
//! rapier; `ctwin-tests` checks that in CI.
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
