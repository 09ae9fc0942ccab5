//! The robot-side stack of ctwin: constant-curvature kinematics with the singularity-robust
//! inverse of Wu et al. (RA-L 2021), the control laws and their switching, the control cycle,
//! the suture task, and the driver traits through which it talks to a simulator or a real
//! robot. Poses, camera models and images come from `ctwin-geometry`, the marker tracker from
//! `ctwin-tracker`.
//!
//! This crate runs on hardware. It must never depend on the simulator, the renderer, wgpu or
//! rapier; `ctwin-tests` checks that in CI.
//!
//! A lab's own code plugs in at two traits: [`control::ArmController`] (one arm's control
//! law; [`control::PoseController`] implements it with the paper's law and ctwin's
//! `tracking`) and [`ctwin_tracker::MarkerPoseSource`] (the marker tracker; [`ctwin_tracker::Tracker`]
//! implements it). Registered by name in [`plugin`], they run in the identical
//! [`control::ControlCycle`] wherever ctwin builds one — `ctwin run`, the sandbox, replay and
//! campaigns. `examples/resolved_rate` and `examples/predictive_tracker` are worked examples on
//! [`driver::RayCastCamera`] and [`driver::InMemoryManipulator`].
#![deny(missing_docs)]

pub mod control;
pub mod driver;
pub mod error;
pub mod kinematics;
pub mod plugin;
pub mod task;

pub use error::{ControlError, CycleError, DriverError, KinematicsError};
/// The crates below this one, for a driver that depends on this crate alone.
pub use {ctwin_geometry, ctwin_tracker};
