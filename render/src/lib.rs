//! The offscreen wgpu stereo renderer of ctwin: instruments, textured wrist markers, tissue and
//! occluders drawn through the endoscope camera model of `ctwin-controller`, headless, on Mesa's
//! lavapipe in CI and on any GPU elsewhere.
//!
//! Two passes per lens. The scene pass draws into an undistorted pinhole image with a margin
//! and optional supersampling, lit by a light at the lens. The remap pass then walks the output
//! (distorted) image, looks every pixel up in a table computed on the CPU by the controller's
//! `CameraModel::unproject` — so a point at `p` lands at `project(p)` with no second copy of
//! the lens maths — filters, and applies the sensor (blur, vignetting, seeded noise, gamma). A
//! region of interest renders only its pixels and equals the same pixels of a full frame.
#![deny(missing_docs)]

mod error;
pub mod gpu;
pub mod mesh;
mod renderer;
mod roi;
pub mod scene;
pub mod settings;
mod tissue;
pub mod truth;
pub mod view;

pub use error::RenderError;
pub use gpu::GpuContext;
pub use renderer::{GreyRegion, RemadeRenderer, Roi, StereoImages, StereoRegions, StereoRenderer};
pub use scene::{Instrument, MarkerInstance, Needle, Occluder, Scene, Sphere, Tissue};
pub use settings::{LightSettings, RenderSettings, SensorSettings};
pub use truth::{FrameTruth, LensTruth, MarkerTruth, PointTruth};
