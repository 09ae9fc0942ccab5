//! What the tracker reports of each marker: its status, pose, points and why it was lost, and
//! where a call's time went.

use ctwin_geometry::Pose;
use ctwin_geometry::grey::Rect;
use serde::{Deserialize, Serialize};

/// What the tracker can say about a marker.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrackStatus {
    /// Pose estimated and supported by the data.
    Tracked,
    /// Not found (out of view, occluded, or the fit did not support a pose).
    Lost,
    /// Found, but its roll or identity could not be told apart from another reading.
    Ambiguous,
}

/// Why a marker was not reported as tracked, by the stage that gave up (the furthest any
/// lens reached, for a marker neither lens read).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LossReason {
    /// Not looked for this frame: no region in either lens, and the whole images were not
    /// searched (they are only every `full_search_interval` frames while others are tracked).
    NotSearched,
    /// No candidate matched a first-corner template (§III.A.2).
    FirstCornerNotFound,
    /// A first corner matched, but the ray search found fewer than `min_row_corners` (§III.A.3).
    RaySearchShort,
    /// A row was read, but IPPE or the distinctive units gave no identity (§III.B).
    IdentityFailed,
    /// Read, but its roll or identity could not be told apart from another reading.
    Ambiguous,
    /// The stereo fit of eq. (3) did not converge or had too few points.
    FitFailed,
    /// One lens should see the fitted marker but supports the pose with (almost) no points.
    StereoDisagreement,
    /// The fit's RMS reprojection error exceeded `max_rms_px` in a lens.
    RmsGate,
    /// The fit's position standard deviation exceeded `max_position_std`.
    PositionStdGate,
    /// The fit's orientation standard deviation exceeded `max_orientation_std`.
    OrientationStdGate,
    /// Where the marker should be, most of its corners are behind another deployed marker.
    Occluded,
}

impl LossReason {
    /// Every reason, in stage order.
    pub const ALL: [LossReason; 11] = [
        LossReason::NotSearched,
        LossReason::FirstCornerNotFound,
        LossReason::RaySearchShort,
        LossReason::IdentityFailed,
        LossReason::Ambiguous,
        LossReason::FitFailed,
        LossReason::StereoDisagreement,
        LossReason::RmsGate,
        LossReason::PositionStdGate,
        LossReason::OrientationStdGate,
        LossReason::Occluded,
    ];

    /// The snake-case name used in files.
    pub fn name(&self) -> &'static str {
        match self {
            LossReason::NotSearched => "not_searched",
            LossReason::FirstCornerNotFound => "first_corner_not_found",
            LossReason::RaySearchShort => "ray_search_short",
            LossReason::IdentityFailed => "identity_failed",
            LossReason::Ambiguous => "ambiguous",
            LossReason::FitFailed => "fit_failed",
            LossReason::StereoDisagreement => "stereo_disagreement",
            LossReason::RmsGate => "rms_gate",
            LossReason::PositionStdGate => "position_std_gate",
            LossReason::OrientationStdGate => "orientation_std_gate",
            LossReason::Occluded => "occluded",
        }
    }
}

/// One deployed marker's result for a frame.
#[derive(Clone, Debug, PartialEq)]
pub struct MarkerEstimate {
    /// Marker id.
    pub id: u32,
    /// Status; `ll_t_wm` is `Some` only when tracked.
    pub status: TrackStatus,
    /// `ll_T_wm`.
    pub ll_t_wm: Option<Pose>,
    /// RMS reprojection error per lens (px); `NaN` for a lens that did not contribute.
    pub rms_px: [f64; 2],
    /// Points (corners and pattern centres) used per lens.
    pub points: [usize; 2],
    /// Corners of those, per lens.
    pub corners: [usize; 2],
    /// Standard deviation of the position (m) and of the orientation (rad) implied by the fit
    /// (`NaN` unless tracked).
    pub std: [f64; 2],
    /// Why it is not tracked (`None` when it is).
    pub loss: Option<LossReason>,
    /// Where the points of the fit were measured, per lens (px, the frame's pixel
    /// coordinates; empty unless tracked): what a display overlays on the image.
    pub measured_px: [Vec<[f64; 2]>; 2],
}

/// Where one lens's reading of a frame spent its time (s).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LensTimings {
    /// Eq. (1)–(2) maps of every region read (and of the whole image on a search).
    pub corner_maps: f64,
    /// Candidates, templates, ray search, sub-pixel corners, IPPE and the distinctive units
    /// (§III.A.2–B) of every marker read.
    pub detect: f64,
    /// Pixels the maps were computed over.
    pub pixels: usize,
    /// Whether this lens searched its whole image.
    pub whole_image: bool,
}

/// Where one [`Tracker::track_timed`](super::Tracker::track_timed) call spent its time (s), as wgpu's and kornia's timed
/// variants report: the lenses run at the same time, so `total` is less than their sum.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TrackTimings {
    /// Following the markers reported a moment ago from their predicted poses, all markers.
    pub follow: f64,
    /// Markers the follow settled (no search needed for them).
    pub followed: usize,
    /// Left and right lens (searching for the markers not followed).
    pub lens: [LensTimings; 2],
    /// Eq. (3) over both lenses and the memory for the next frame's regions, all markers.
    pub fuse: f64,
    /// The whole call.
    pub total: f64,
}

/// A region the caller predicts a marker in (e.g. from the kinematics), per lens.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RoiHint {
    /// Marker id.
    pub id: u32,
    /// Regions in the left and right images.
    pub rects: [Rect; 2],
}
