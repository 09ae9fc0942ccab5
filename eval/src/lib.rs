//! Evaluation of the tracker on rendered frames: marker placements (depth, tilt of the marker
//! axis to the optical axis, roll), a renderer with chosen sensor effects, and the errors of
//! the tracker's `ll_T_wm` against the renderer's truth.

#![deny(missing_docs)]

mod bench;
pub mod false_positives;
mod frames;
pub mod identity;
mod scene;
pub mod sequences;
mod sweep;

pub use bench::{
    Bench, FrameResult, PoseError, is_tracked, pose_error, truth_pose, visible_corners,
};
pub use frames::over_frames;
pub use scene::{
    Noise, Placement, instrument_for, ll_t_wm, marker_scene, markers_only_scene, occluder_over,
    settings,
};
pub use sweep::{Benches, CellResult, CellSpec, SWEEP_MARKER, markdown, run_cell, sweep_cells};
