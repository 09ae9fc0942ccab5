//! What can go wrong in the twin, each variant carrying what a user needs to act on it.

/// What can go wrong in the twin.
#[derive(Debug, thiserror::Error)]
pub enum TwinError {
    /// The simulator failed (or was given something it refuses).
    #[error(transparent)]
    Sim(#[from] ctwin_sim::SimError),
    /// The renderer could not be made.
    #[error(transparent)]
    Render(#[from] ctwin_render::RenderError),
    /// The inverse kinematics of an arm's first target failed.
    #[error(transparent)]
    Kinematics(#[from] ctwin_controller::KinematicsError),
    /// An arm has no solved shape.
    #[error("arm \"{0}\" has no solved shape")]
    Unsolved(String),
    /// The rods and the task world did not agree within the coupling's iterations.
    #[error(
        "at {time:.3} s the rods and the task world did not agree after {iterations} iterations: \
         load mismatch {force:.2e} N, {moment:.2e} N m"
    )]
    Coupling {
        /// Time of the step (s).
        time: f64,
        /// Iterations taken.
        iterations: usize,
        /// Largest force mismatch left (N).
        force: f64,
        /// Largest moment mismatch left (N m).
        moment: f64,
    },
    /// No arm with that index.
    #[error("no arm {0}")]
    NoArm(usize),
    /// A camera clock whose numbers are not a clock.
    #[error(
        "camera clock {0}: the period must be positive, latency, jitter and exposure finite and non-negative"
    )]
    Clock(String),
}
