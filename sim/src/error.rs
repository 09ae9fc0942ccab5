/// Errors of the simulator.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// The nominal geometry is not physical.
    #[error(transparent)]
    Geometry(#[from] ctwin_controller::KinematicsError),
    /// An input is out of its domain (non-positive length, non-finite load, …).
    #[error("invalid input: {0}")]
    InvalidInput(String),
    /// The shooting method found no equilibrium (beyond buckling, absurd loads).
    #[error(
        "rod equilibrium not found after {iterations} iterations (scaled residual {residual:e})"
    )]
    NotConverged {
        /// Iterations spent.
        iterations: usize,
        /// Last scaled end-wrench residual.
        residual: f64,
    },
    /// A task-physics setting (needle, phantom, grasp) is out of its domain.
    #[error("task physics: {0}")]
    Task(String),
}
