//! The Cosserat-rod simulator of the continuum manipulators: the twin's "real robot", with
//! gravity, tip loads and the unmodelled effects (transmission gain, backlash, stem compliance,
//! registration error) that make open-loop control inaccurate (docs/design.md §4).
//!
//! It implements the controller's driver traits and never depends on the renderer
//! (docs/design.md §1).
#![deny(missing_docs)]

mod error;
pub mod manipulator;
mod pose_math;
pub mod rod;
pub mod task;

pub use error::SimError;
