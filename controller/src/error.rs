//! Error types of the controller crate, one enum per concern, each variant carrying the data a
//! user needs to act on it.

use crate::tracker::grey::Rect;
use std::path::PathBuf;

/// Errors of the camera model.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CameraError {
    /// The point lies on or behind the image plane (z ≤ 0 in the lens frame).
    #[error("point at depth z = {z} m is behind the camera")]
    BehindCamera {
        /// Depth of the point in the lens frame (m).
        z: f64,
    },
    /// An input coordinate was NaN or infinite.
    #[error("non-finite {what}")]
    NonFinite {
        /// Which input it was.
        what: &'static str,
    },
    /// The point is so far off-axis that the distortion polynomial has folded back: its pixel
    /// would be wrong, so none is given.
    #[error(
        "point at normalised radius {radius:.3} is outside the lens model's valid field (max {max_radius:.3})"
    )]
    OutsideValidField {
        /// Normalised radius `sqrt(x² + y²)` of the point.
        radius: f64,
        /// Largest radius the model accepts.
        max_radius: f64,
    },
    /// Iterative undistortion did not converge (the pixel lies outside the region where the
    /// distortion model is invertible).
    #[error("undistortion of pixel ({u}, {v}) did not converge (residual {residual:e})")]
    UndistortionDiverged {
        /// Pixel column (px).
        u: f64,
        /// Pixel row (px).
        v: f64,
        /// Last residual in normalised image coordinates.
        residual: f64,
    },
    /// The calibration itself is invalid.
    #[error("invalid camera calibration: {0}")]
    InvalidCalibration(String),
}

/// A rig file that could not be read, with the place in the file that is wrong.
pub type RigFileError = crate::toml_location::FileError;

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

/// Why a tracker could not be built.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum TrackerError {
    /// No markers to track.
    #[error("no markers deployed")]
    NoMarkers,
    /// The same id twice.
    #[error("marker {0} is deployed twice")]
    DuplicateMarker(u32),
    /// The images do not match the rig.
    #[error("the {lens} image is {got_w}×{got_h}, the rig expects {want_w}×{want_h}")]
    ImageSize {
        /// Which lens.
        lens: &'static str,
        /// Got.
        got_w: u32,
        /// Got.
        got_h: u32,
        /// Expected.
        want_w: u32,
        /// Expected.
        want_h: u32,
    },
    /// A registered marker source could not be found.
    #[error(transparent)]
    Plugin(#[from] crate::plugin::PluginError),
    /// A plug-in marker source failed: its own words.
    #[error("marker source: {0}")]
    Source(String),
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
    Plugin(#[from] crate::plugin::PluginError),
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

/// A file that could not be read or is wrong at a place a user can find.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}:{line}: {field}: {message}", path.display())]
pub struct FileError {
    /// The file.
    pub path: PathBuf,
    /// 1-based line of the offending entry (0 when the file could not be read at all).
    pub line: usize,
    /// Dotted path of the offending field (`left.K`), or `file` for I/O errors.
    pub field: String,
    /// What was expected.
    pub message: String,
}

/// Why samples do not make a [`GreyImage`](crate::tracker::grey::GreyImage).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum GreyImageError {
    /// The region is not inside the frame, or empty.
    #[error("region {rect:?} is not inside the {frame_width}×{frame_height} frame")]
    Region {
        /// The region.
        rect: Rect,
        /// Frame width (px).
        frame_width: u32,
        /// Frame height (px).
        frame_height: u32,
    },
    /// The samples do not fill the region.
    #[error("{got} samples for a {width}×{height} region")]
    Samples {
        /// Samples given.
        got: usize,
        /// Region width (px).
        width: usize,
        /// Region height (px).
        height: usize,
    },
    /// A sample is NaN or infinite.
    #[error("sample {index} is not finite")]
    NonFinite {
        /// Row-major index in the region.
        index: usize,
    },
}

/// Why the refinement failed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum RefineError {
    /// Fewer residuals than parameters.
    #[error("{0} observations cannot fix six pose parameters")]
    TooFewObservations(usize),
    /// A point fell behind a lens or outside its valid field, or the system became singular.
    #[error("the pose refinement diverged")]
    Diverged,
}

/// Why IPPE gave no pose.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum IppeError {
    /// Fewer than four points, or mismatched lengths.
    #[error("IPPE needs at least four point pairs, got {0}")]
    TooFewPoints(usize),
    /// The points do not determine a homography (collinear, coincident, or non-finite).
    #[error("the points do not determine a plane's pose")]
    Degenerate,
}

/// Why a row gave no reading.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum IdentifyError {
    /// IPPE failed.
    #[error("no pose from the corner row: {0}")]
    Pose(#[from] IppeError),
    /// A corner could not be undistorted.
    #[error("a corner could not be undistorted")]
    Undistort,
    /// No distinctive unit of the candidate markers was recognised.
    #[error("no distinctive unit recognised")]
    NoDistinctiveUnit,
    /// The row reads best as marker `0` (an index into the templates), deployed but not looked
    /// for: the caller need not try its corners again.
    #[error("the row is deployed marker #{0}'s, which is not looked for")]
    OtherMarker(usize),
}
