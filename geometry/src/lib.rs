//! The shared vocabulary of ctwin, at the bottom of its crates: rigid poses `a_T_b` and SO(3)
//! ([`pose`]), the endoscope's camera models, distortion and stereo rig with its file
//! ([`camera`]), grey images and their regions ([`grey`]), and what a camera delivers
//! ([`frame`]: a stereo frame and its time stamp). Everything is in SI units (m, rad, s);
//! files may use mm and degrees where a field's name says so (`_mm`, `_deg`).
//!
//! It depends on no other ctwin crate, so the tracker, the controller, the simulator and the
//! renderer all speak it, and it runs on the robot.
#![deny(missing_docs)]

pub mod camera;
pub mod error;
pub mod frame;
pub mod grey;
pub mod pose;
pub mod rect;
pub mod toml_location;

pub use error::{CameraError, FileError, FrameSizeError, GreyImageError, RigFileError};
pub use pose::Pose;
