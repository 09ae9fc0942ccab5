//! `ctwin sandbox`: an egui window onto the live twin. The loop is the runner's own (the
//! same control cycle as `ctwin run`), on its own thread; a person drags the target, hangs a
//! load, slides a hex key over the marker, drops frames, flips to open loop, and watches the
//! tracker's overlay and the error plots react, recording what they saw to MCAP.
//!
//! - [`session`]: the live twin and every change a person can make, without a window;
//! - [`engine`]: where the loop runs (a worker thread, or inline for tests);
//! - [`app`]: the window's contents, which read snapshots and send commands;
//! - [`window`]: the native window (eframe) around them.
#![deny(missing_docs)]

pub mod app;
pub mod engine;
pub mod session;
pub mod window;

pub use app::{SandboxApp, ScreenshotPlan};
pub use engine::Engine;
pub use session::{Command, Orbit, Session, Snapshot};
