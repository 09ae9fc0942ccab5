//! Error types of the shared geometry, one enum per concern, each variant carrying the data a
//! user needs to act on it.

use crate::rect::Rect;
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
pub type RigFileError = FileError;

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

/// Why samples do not make a [`GreyImage`](crate::grey::GreyImage).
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

/// Why two images do not make a [`StereoFrame`](crate::frame::StereoFrame).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "left frame {left_width}×{left_height} and right frame {right_width}×{right_height} differ in size"
)]
pub struct FrameSizeError {
    /// Left frame width (px).
    pub left_width: u32,
    /// Left frame height (px).
    pub left_height: u32,
    /// Right frame width (px).
    pub right_width: u32,
    /// Right frame height (px).
    pub right_height: u32,
}
