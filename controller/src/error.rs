//! Error types of the controller crate, one enum per concern, each variant carrying the data a
//! user needs to act on it.

use ctwin_tracker::TrackerError;

/// Errors of the kinematics and inverse kinematics.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum KinematicsError {
    /// An input was NaN or infinite.
    #[error("non-finite {what}")]
    NonFinite {
        /// Which input it was.
        what: &'static str,
    },
    /// The geometry is not physical.
    #[error("invalid manipulator geometry: {0}")]
    InvalidGeometry(String),
    /// A linear solve inside the inverse kinematics failed.
    #[error("singular Jacobian could not be inverted (σ_min = {sigma_min:e})")]
    SingularJacobian {
        /// Smallest singular value met.
        sigma_min: f64,
    },
}

/// Errors reported by a manipulator driver or a stereo frame source.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DriverError {
    /// A command contained NaN or infinite values.
    #[error("non-finite value in {what}")]
    NonFinite {
        /// Which command it was.
        what: &'static str,
    },
    /// A position command outside the joint limits was refused.
    #[error("command outside joint limits: {0}")]
    OutOfLimits(String),
    /// The source has no more frames (end of a recording, camera closed).
    #[error("end of stream")]
    EndOfStream,
    /// The device or transport failed.
    #[error("device error: {0}")]
    Device(String),
    /// This one call failed but the device is still there (a read that timed out, a command
    /// the device refused this cycle): the control cycle rides it out (holds, brakes within
    /// the limits) instead of stopping.
    #[error("transient device error: {0}")]
    Transient(String),
    /// The device has no such part (an instrument without a jaw, say).
    #[error("{0} is not supported by this device")]
    Unsupported(&'static str),
}

/// Why the controller could not be built or stepped.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ControlError {
    /// A setting is out of range.
    #[error("controller setting {field}: {message}")]
    Config {
        /// Which setting.
        field: &'static str,
        /// What is wrong.
        message: String,
    },
    /// An input is not finite.
    #[error("non-finite {0}")]
    NonFinite(&'static str),
    /// A cycle's time is not after the last cycle's.
    #[error("cycle time {time} s is not after the last cycle's {last} s")]
    TimeNotAfter {
        /// This cycle's time (s).
        time: f64,
        /// The last cycle's time (s).
        last: f64,
    },
    /// The kinematics failed.
    #[error(transparent)]
    Kinematics(#[from] KinematicsError),
    /// The camera's timing is beyond what the loop can hold.
    #[error(transparent)]
    Timing(#[from] crate::control::TimingError),
    /// A registered controller could not be found.
    #[error(transparent)]
    Plugin(#[from] ctwin_tracker::registry::PluginError),
    /// A plug-in controller failed: its own words.
    #[error("controller: {0}")]
    Law(String),
}

/// Why a control cycle could not be built or run.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum CycleError {
    /// A cycle needs at least one arm.
    #[error("a control cycle needs at least one arm")]
    NoArms,
    /// Two arms share a name.
    #[error("two arms are named \"{0}\"")]
    DuplicateArm(String),
    /// The arms' controllers run at different nominal periods.
    #[error("arm \"{arm}\" runs at a period of {dt} s, the first arm at {first} s")]
    Periods {
        /// The arm.
        arm: String,
        /// Its period (s).
        dt: f64,
        /// The first arm's (s).
        first: f64,
    },
    /// `step` was given a different number of drivers or goals than there are arms.
    #[error("{arms} arms, but {drivers} drivers and {goals} goals")]
    ArmCount {
        /// Arms.
        arms: usize,
        /// Drivers given.
        drivers: usize,
        /// Goals given.
        goals: usize,
    },
    /// The tracker could not be built or could not read the frame.
    #[error(transparent)]
    Tracker(#[from] TrackerError),
    /// The frame source failed (or ended: [`DriverError::EndOfStream`]).
    #[error("frame source: {0}")]
    Source(DriverError),
    /// An arm's driver failed.
    #[error("arm \"{arm}\": {error}")]
    Driver {
        /// The arm.
        arm: String,
        /// What its driver said.
        error: DriverError,
    },
    /// An arm's controller could not be built or stepped.
    #[error("arm \"{arm}\": {error}")]
    Controller {
        /// The arm.
        arm: String,
        /// What the controller said.
        error: ControlError,
    },
}

impl From<ctwin_geometry::FrameSizeError> for DriverError {
    fn from(error: ctwin_geometry::FrameSizeError) -> Self {
        DriverError::Device(error.to_string())
    }
}
