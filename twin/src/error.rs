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
    /// No arm with that index.
    #[error("no arm {0}")]
    NoArm(usize),
}
