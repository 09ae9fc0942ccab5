//! Scenario files, the closed-loop runner and the `ctwin` command-line tool.
//!
//! So far: the `fk`, `ik` and `rig` subcommands over the controller's kinematics and camera
//! model. The runner, MCAP recorder and plots arrive with the closed loop.
#![deny(missing_docs)]

pub mod campaign;
pub mod cli;
pub mod error;
pub mod identify;
pub mod replay;
pub mod runner;
pub mod sandbox;
pub mod scene_file;
pub mod tracker_eval;
pub mod twin;
pub mod units;
