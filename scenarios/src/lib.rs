//! Scenario files, the closed-loop runner and the `ctwin` command-line tool.
//!
//! The twin (the simulator and renderer behind the controller's driver traits), scenario files,
//! the closed-loop runner with its MCAP recording, replay and plots, campaigns, identification,
//! the tracker's evaluations, the egui sandbox and the `ctwin` CLI over all of them.
#![deny(missing_docs)]

pub mod campaign;
pub mod cli;
pub mod error;
pub mod identify;
pub mod replay;
pub mod runner;
pub mod sandbox;
pub mod scene_file;
pub mod seeded;
pub mod tracker_eval;
pub mod twin;
pub mod units;
