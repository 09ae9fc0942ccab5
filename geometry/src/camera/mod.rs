//! The endoscope camera model shared by the renderer and the tracker (docs/design.md §5).
//!
//! One lens is a pinhole with plumb-bob distortion ([`CameraModel`]); two lenses and their
//! relative pose make a [`StereoRig`]. Field names follow OpenCV and Foxglove's
//! `CameraCalibration` (`K`, `D`, `R`, `P`) so a rig exports to both. Lens frames are x right,
//! y down, z forward; pixel (0, 0) is the centre of the top-left pixel (OpenCV convention).

mod distortion;
mod pinhole;
mod rig_file;
mod stereo;

pub use distortion::Distortion;
pub use pinhole::{CameraModel, Intrinsics};
pub use rig_file::{load_rig, parse_rig, rig_to_toml};
pub use stereo::{LensCalibration, RectifiedCalibration, StereoRig};
