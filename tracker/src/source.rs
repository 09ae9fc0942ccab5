//! The plug-in point for a marker tracker: stamped grey frames in, stamped poses per marker
//! with their uncertainty out, and the regions it wants of the next frame. [`Tracker`] (the
//! paper's §III) implements it; a lab's own tracker implements it too and then runs in the
//! identical cycle, the sandbox, replay and campaigns (registered by name with
//! [`register_marker_source`](crate::registry::register_marker_source)).

use super::{MarkerEstimate, RoiHint, TrackTimings, Tracker, TrackerError};
use ctwin_geometry::Pose;
use ctwin_geometry::camera::StereoRig;
use ctwin_geometry::frame::{StereoFrame, Timestamp};
use ctwin_geometry::grey::Rect;

/// What a source made of one frame.
#[derive(Clone, Debug, PartialEq)]
pub struct MarkerPoses {
    /// The frame's stamp: the poses are of that instant.
    pub stamp: Timestamp,
    /// One estimate per deployed marker, in the order they were deployed; each with its
    /// status, `ll_T_wm` when tracked and its standard deviations (`std`, m and rad).
    pub estimates: Vec<MarkerEstimate>,
    /// Where the time went (zeros for a source that does not say).
    pub timings: TrackTimings,
}

/// A source of wrist-marker poses in the left lens's frame `{ll}`.
pub trait MarkerPoseSource: Send {
    /// A short name (`"ctwin"`, a plug-in's registered name).
    fn name(&self) -> &str;

    /// The calibration the source reads images with.
    fn rig(&self) -> &StereoRig;

    /// The separate rectangles of each image (left, right; full-frame pixels) the next
    /// [`track`](Self::track) needs, given the regions `hints` predicts for lost markers.
    /// Never empty: the whole image when the source must search it.
    fn regions_wanted(&self, hints: &[RoiHint]) -> [Vec<Rect>; 2];

    /// Where marker `id` would show at `ll_t_wm`, widened by `margin` (m) at its depth: the
    /// region the kinematics predicts for a lost marker. `None` (the default) when the source
    /// cannot say, and then it searches as it sees fit.
    fn region_for_pose(&self, id: u32, ll_t_wm: &Pose, margin: f64) -> Option<RoiHint> {
        let _ = (id, ll_t_wm, margin);
        None
    }

    /// Every deployed marker's pose in `frame` (whole images or region read-outs of the
    /// rig's size).
    fn track(
        &mut self,
        frame: &StereoFrame,
        hints: &[RoiHint],
    ) -> Result<MarkerPoses, TrackerError>;

    /// Forget what earlier frames taught (the next frame is searched afresh).
    fn reset(&mut self) {}
}

impl MarkerPoseSource for Tracker {
    fn name(&self) -> &str {
        "ctwin"
    }

    fn rig(&self) -> &StereoRig {
        Tracker::rig(self)
    }

    fn regions_wanted(&self, hints: &[RoiHint]) -> [Vec<Rect>; 2] {
        self.region_parts_needed(hints)
    }

    fn region_for_pose(&self, id: u32, ll_t_wm: &Pose, margin: f64) -> Option<RoiHint> {
        self.hint_from_pose(id, ll_t_wm, margin)
    }

    fn track(
        &mut self,
        frame: &StereoFrame,
        hints: &[RoiHint],
    ) -> Result<MarkerPoses, TrackerError> {
        let (estimates, timings) = self.track_timed(frame.left(), frame.right(), hints)?;
        Ok(MarkerPoses {
            stamp: frame.stamp(),
            estimates,
            timings,
        })
    }

    fn reset(&mut self) {
        Tracker::reset(self)
    }
}
