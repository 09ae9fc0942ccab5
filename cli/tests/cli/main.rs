//! The `ctwin` command line as a user calls it, one test binary (one link) for every
//! subcommand but the two-process transport tests (`cli_hil.rs`, which must not share the
//! machine with other tests' renders while it times link losses).

#[path = "../common/mod.rs"]
mod common;

mod campaign;
mod identify;
mod kinematics;
mod markers;
mod render_track;
mod replay;
mod run;
mod sandbox;
mod sim;
