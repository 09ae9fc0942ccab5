//! Scenario files and one run of them: on the twin or on a robot over the transport, with
//! injected faults, MCAP recording and replay, and campaigns of many runs.
//!
//! The modules in layers, each looking only down:
//! - [`units`], [`seeded`], [`error`]: the edges' unit conversions, seeded random streams and
//!   error types;
//! - [`spec`] (what a run does) and [`record`] (what it gives), with [`stats`] over records;
//! - the file formats: [`scenario`] (scenario files → [`spec`]), [`scene_file`], [`plant_file`];
//! - [`recording`] (the MCAP writer and its record format) and [`replay`] (its reader and the
//!   recorded devices);
//! - [`runner`]: one run on the twin ([`runner::LoopRunner`]), on a robot
//!   ([`runner::robot`]), or the twin served as a robot ([`runner::serve`]);
//! - [`summary`]: `summary.json`, the typed figures of one run;
//! - [`campaign`]: many seeded runs of one scenario.
#![deny(missing_docs)]

pub mod campaign;
pub mod error;
pub mod plant_file;
pub mod record;
pub mod recording;
pub mod replay;
pub mod runner;
pub mod scenario;
pub mod scene_file;
pub mod seeded;
pub mod spec;
pub mod stats;
pub mod summary;
pub mod units;
