//! The offscreen wgpu stereo renderer of ctwin: instruments, textured wrist markers, tissue and
//! occluders drawn through the endoscope camera model of `ctwin-controller`, headless, on Mesa's
//! lavapipe in CI and on any GPU elsewhere.
//!
//! So far: the GPU context (adapter selection with a clear message when there is none) and a
//! read-back check that the adapter really renders. The scene and the stereo renderer arrive
//! with their issue.
#![deny(missing_docs)]

mod error;
pub mod gpu;

pub use error::RenderError;
pub use gpu::GpuContext;
