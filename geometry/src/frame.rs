//! What a camera delivers: a time stamp on the driver's clock and one synchronised exposure of
//! both lenses as grey images. The tracker reads these; the drivers make them.

use crate::error::FrameSizeError;
use crate::grey::GreyImage;
use serde::{Deserialize, Serialize};

/// A time stamp on the driver's clock (ns since an arbitrary epoch), as MCAP stores it.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Default, Serialize, Deserialize,
)]
pub struct Timestamp(pub u64);

impl Timestamp {
    /// From seconds; `None` for negative, non-finite or out-of-range values.
    pub fn from_secs_f64(secs: f64) -> Option<Self> {
        let ns = (secs * 1e9).round();
        (secs.is_finite() && secs >= 0.0 && ns < u64::MAX as f64).then_some(Self(ns as u64))
    }

    /// In seconds.
    pub fn as_secs_f64(&self) -> f64 {
        self.0 as f64 * 1e-9
    }
}

/// One synchronised exposure of both lenses of the stereo endoscope, as grey images (what the
/// tracker reads; a colour camera's driver converts once, a mono camera sends them as they
/// are). Each image may be the whole frame or a region read-out of it.
#[derive(Clone, Debug, PartialEq)]
pub struct StereoFrame {
    stamp: Timestamp,
    sequence: u64,
    left: GreyImage,
    right: GreyImage,
}

impl StereoFrame {
    /// A frame taken at `stamp` (mid-exposure), the source's `sequence`-th; both images must be
    /// of frames of the same size.
    pub fn new(
        stamp: Timestamp,
        sequence: u64,
        left: GreyImage,
        right: GreyImage,
    ) -> Result<Self, FrameSizeError> {
        if (left.frame_width(), left.frame_height()) != (right.frame_width(), right.frame_height())
        {
            return Err(FrameSizeError {
                left_width: left.frame_width(),
                left_height: left.frame_height(),
                right_width: right.frame_width(),
                right_height: right.frame_height(),
            });
        }
        Ok(Self {
            stamp,
            sequence,
            left,
            right,
        })
    }

    /// Mid-exposure time.
    pub fn stamp(&self) -> Timestamp {
        self.stamp
    }

    /// Frame counter of the source; gaps mean frames the source dropped.
    pub fn sequence(&self) -> u64 {
        self.sequence
    }

    /// Left-lens image.
    pub fn left(&self) -> &GreyImage {
        &self.left
    }

    /// Right-lens image.
    pub fn right(&self) -> &GreyImage {
        &self.right
    }
}
