//! Rigid poses, SO(3) exponential and logarithm, and the paper's angle-error vector.
//!
//! Naming follows docs/design.md §2: `a_T_b` is the pose of frame `b` expressed in frame `a`, so
//! `a_T_c = a_T_b * b_T_c` and `a_p = a_T_b * b_p`.

mod glam_interop;
mod rigid;
pub mod so3;

pub use glam_interop::{
    point_from_glam, point_to_glam, pose_from_glam_mat4, pose_to_glam_mat4, vector_to_glam,
};
pub use rigid::Pose;
pub use so3::{angle_error, exp_so3, log_so3, pose_gap};
