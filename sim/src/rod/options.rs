//! How finely the shooting solver integrates the rod and when it stops.

use serde::{Deserialize, Serialize};

/// How finely to integrate and when to stop.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SolverOptions {
    /// Longest RK4 step (m).
    pub max_step: f64,
    /// Largest intrinsic turning per step, `|u*| h` (rad).
    pub max_turn: f64,
    /// Newton iterations before giving up (per continuation stage).
    pub max_iterations: usize,
    /// Convergence: end-wrench mismatch relative to the problem's force and moment scales.
    pub tolerance: f64,
}

impl Default for SolverOptions {
    /// 1 mm steps, at most 0.02 rad of intrinsic turning per step, 30 iterations, 1e-11.
    fn default() -> Self {
        Self {
            max_step: 1e-3,
            max_turn: 0.02,
            max_iterations: 30,
            tolerance: 1e-11,
        }
    }
}
