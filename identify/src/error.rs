//! What can go wrong identifying.

/// What can go wrong identifying.
#[derive(Debug, thiserror::Error)]
pub enum IdentifyError {
    /// A recording could not be read, or lacks what identification needs.
    #[error("{path}: {why}")]
    Recording {
        /// The file.
        path: String,
        /// What is wrong.
        why: String,
    },
    /// A run that cannot identify anything (no vision, no motion).
    #[error("{source_name}: {why}")]
    Unusable {
        /// The run.
        source_name: String,
        /// What is wrong.
        why: String,
    },
    /// The runs were recorded under different camera setups.
    #[error("{0}")]
    Setup(String),
    /// The model could not be evaluated.
    #[error("the model: {0}")]
    Model(String),
    /// Too few data for the unknowns.
    #[error("not enough data: {0}")]
    Unobservable(String),
    /// The fit did not converge.
    #[error(
        "the fit did not converge in {iterations} iterations (residual RMS {rms_mm:.3} mm, {rms_deg:.3}°)"
    )]
    NotConverged {
        /// Iterations run.
        iterations: usize,
        /// Residual RMS, position (mm).
        rms_mm: f64,
        /// Residual RMS, angle (°).
        rms_deg: f64,
    },
}
