//! Constant-curvature kinematics of the 2-segment continuum manipulator (paper §IV.A, eq. 4–6).
//!
//! Frames (docs/design.md §2–3): `tc` trocar (z along the stem) → stem rotation φ about `z_tc` and
//! feed d along it → `1b` → segment 1 → `1e` → rigid link → `2b` → segment 2 → `2e` → tool
//! offset along `z_2e` → `tip`. Configuration `ψ = [φ, d, θ1, δ1, θ2, δ2]` (rad, m).

mod configuration;
mod forward;
mod geometry;
mod inverse;
mod jacobian;
pub mod segment;

pub use configuration::{Configuration, ConfigurationRate, wrap_angle};
pub use forward::{Centerline, Frames, forward_kinematics, sample_centerline};
pub use geometry::{JointLimits, ManipulatorGeometry};
pub use inverse::{
    IkOptions, IkSolution, IkStatus, pose_error, singularity_robust_inverse, solve_ik,
};
pub use jacobian::jacobian;
