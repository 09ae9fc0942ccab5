//! The stereo wrist-marker tracker of the paper's §III (DESIGN.md §7). It runs on the robot:
//! grey images in, `ll_T_wm` per deployed marker out, with an honest status.
//!
//! One module per stage of the paper, in the order a frame meets them:
//! - [`grey`]: image preprocessing (grey images and region read-outs, §III.A.1);
//! - [`roi`]: the region of interest from the last frame, its growth on a miss, and the
//!   kinematics-predicted region of a lost marker (§III.A.1);
//! - [`corner_likelihood`]: eq. (1) and the 9×9 non-maximum suppression (§III.A.2);
//! - [`edge_directions`]: eq. (2) and the mean shift to the two edge lines (§III.A.2);
//! - [`template_match`]: the cycled-unit templates and the first-corner match (§III.A.2);
//! - [`ray_search`]: the other corners along the elliptic row, doubling windows (§III.A.3);
//! - [`subpixel`]: sub-pixel corner positions (§III.B, last paragraph);
//! - [`ippe`](mod@ippe): `{wm0}` from the corner circle (§III.B);
//! - [`distinctive`]: re-projected distinctive units → roll and identity, `{wm}` (§III.B);
//! - [`stereo_refine`]: eq. (3), both lenses, with distortion (§III.C);
//!
//! and the glue: [`follow`](mod@follow) refits a marker reported a moment ago from its
//! predicted pose (the search below runs only where that does not hold), `monocular` runs
//! §III.A–B in one lens, `stereo_fusion` gathers both
//! lenses' points for eq. (3), `memory` keeps what the next frame's regions need.

pub mod corner_likelihood;
pub mod distinctive;
pub mod edge_align;
pub mod edge_directions;
pub mod follow;
pub mod grey;
pub mod ippe;
mod memory;
mod monocular;
pub mod ray_search;
pub mod roi;
mod stereo_fusion;
pub mod stereo_refine;
pub mod subpixel;
pub mod template_match;

pub use crate::error::TrackerError;

use crate::Pose;
use crate::camera::{CameraModel, StereoRig};
use corner_likelihood::CornerMaps;
use ctwin_assets::catalog::MarkerDesign;
use ctwin_assets::element::elements;
use distinctive::Identified;
use follow::Follows;
use grey::{GreyImage, Rect};
use memory::{LensPrior, MarkerState};
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};
use template_match::MarkerTemplates;

/// Tunable behaviour; the defaults follow the paper where it gives a number.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrackerConfig {
    /// ROI side in mean corner spacings (paper: 10).
    pub roi_spacings: f64,
    /// ROI growth per missed frame (paper: 1.05).
    pub roi_growth: f64,
    /// Consecutive misses after which a marker is searched in the whole image.
    pub misses_before_full_search: u32,
    /// While at least one marker is tracked, search the whole images for lost markers only
    /// every this many frames (1: every frame).
    pub full_search_interval: u32,
    /// Fewest corners of a row in one lens to estimate a pose from it.
    pub min_corners: usize,
    /// Largest RMS reprojection error (px, per lens) of a pose reported as tracked. A lens with
    /// three points or more is judged on its RMS about its residuals' mean, that mean being
    /// bounded by `max_lens_shift_px` instead.
    pub max_rms_px: f64,
    /// Largest shift common to a lens's residuals (px) of a pose reported as tracked: a stereo
    /// calibration whose lenses' rows disagree by `d` px leaves each lens about `d / 2` that
    /// no pose explains, on every reading; the corners still scatter tightly about it. A
    /// misreading scatters. 0 judges the plain RMS (recordings made before it existed).
    #[serde(default)]
    pub max_lens_shift_px: f64,
    /// Largest standard deviation of the fitted position (m) for a pose to be reported: the
    /// points must pin the pose down, not merely fit it.
    pub max_position_std: f64,
    /// Largest standard deviation of the fitted orientation (rad).
    pub max_orientation_std: f64,
    /// Residual (px) beyond which an observation is dropped and the pose refitted.
    pub outlier_px: f64,
    /// How many corner candidates a search tries as first corners, at most.
    pub max_first_candidates: usize,
    /// Points whose surface normal makes a cosine below this with the line of sight are not
    /// used in the pose fit (0.35: beyond ~70°; corners further round are foreshortened
    /// enough that their saddles lean towards the silhouette).
    pub min_facing_cosine: f64,
    /// Follow markers reported a moment ago from their predicted poses ([`follow`](mod@follow))
    /// before searching for them; off, every frame is read as the paper does (§III.A–C).
    /// Recordings made before it existed read as on.
    #[serde(default = "follow_by_default")]
    pub follow: bool,
    /// Polish each reported pose on the marker's cell edges ([`edge_align`](mod@edge_align))
    /// when its corners leave the orientation loose; off, the corner fit of eq. (3) is
    /// reported as it is. Recordings made before it existed read as on.
    #[serde(default = "follow_by_default")]
    pub polish: bool,
}

fn follow_by_default() -> bool {
    true
}

impl Default for TrackerConfig {
    fn default() -> Self {
        Self {
            roi_spacings: 10.0,
            roi_growth: 1.05,
            misses_before_full_search: 10,
            full_search_interval: 10,
            min_corners: 5,
            max_rms_px: 0.6,
            max_lens_shift_px: 2.0,
            max_position_std: 0.25e-3,
            max_orientation_std: 1.5f64.to_radians(),
            outlier_px: 2.5,
            max_first_candidates: 600,
            min_facing_cosine: 0.35,
            follow: true,
            polish: true,
        }
    }
}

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
    /// A first corner matched, but the ray search found fewer than `min_corners` (§III.A.3).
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

/// Where one [`Tracker::track_timed`] call spent its time (s), as wgpu's and kornia's timed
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

/// What one lens read of a frame.
struct LensReading {
    /// Markers found (indices) and their readings.
    found: Vec<(usize, Identified)>,
    /// Per marker, how far the search got (for those not found).
    furthest: Vec<LossReason>,
    timings: LensTimings,
}

/// A marker point's index and where it was measured (px).
pub(crate) type IndexedPixel = (usize, Vector2<f64>);

/// The stereo marker tracker.
pub struct Tracker {
    rig: StereoRig,
    config: TrackerConfig,
    templates: Vec<MarkerTemplates>,
    /// Each marker's cell edges, for the polish.
    edge_models: Vec<edge_align::EdgeModel>,
    states: Vec<MarkerState>,
    /// Frames since the whole images were last searched.
    frames_since_full_search: u32,
    /// Corner maps of earlier frames, per lens, whose memory the next frame's maps reuse.
    spare_maps: [std::sync::Mutex<Vec<CornerMaps>>; 2],
}

impl Tracker {
    /// A tracker for `markers` (ids unique) seen through `rig`.
    pub fn new(
        rig: StereoRig,
        markers: &[MarkerDesign],
        config: TrackerConfig,
    ) -> Result<Self, TrackerError> {
        if markers.is_empty() {
            return Err(TrackerError::NoMarkers);
        }
        for (k, m) in markers.iter().enumerate() {
            if markers[..k].iter().any(|o| o.id == m.id) {
                return Err(TrackerError::DuplicateMarker(m.id));
            }
        }
        let e = elements();
        Ok(Self {
            rig,
            config,
            templates: markers
                .iter()
                .map(|m| MarkerTemplates::new(m, &e))
                .collect(),
            edge_models: markers
                .iter()
                .map(|m| edge_align::EdgeModel::new(m, &e))
                .collect(),
            states: vec![MarkerState::default(); markers.len()],
            frames_since_full_search: u32::MAX,
            spare_maps: Default::default(),
        })
    }

    /// The rig.
    pub fn rig(&self) -> &StereoRig {
        &self.rig
    }

    /// Forget every marker's last position (the next frame searches the whole images).
    pub fn reset(&mut self) {
        self.states
            .iter_mut()
            .for_each(|s| *s = MarkerState::default());
    }

    fn camera(&self, lens: usize) -> &CameraModel {
        if lens == 0 {
            &self.rig.left
        } else {
            &self.rig.right
        }
    }

    /// The markers found in one lens's image: those with a region each in its own, then one
    /// search of the whole image for the rest (and for those their region missed, when they
    /// need it).
    fn read_lens(
        &self,
        lens: usize,
        image: &GreyImage,
        hints: &[RoiHint],
        search_whole_image: bool,
        settled: &[bool],
    ) -> LensReading {
        let mut timings = LensTimings::default();
        let mut furthest = vec![LossReason::NotSearched; self.templates.len()];
        // Taken from this lens's spares and given back after: the other lens runs at the same
        // time on its own.
        let mut spares = std::mem::take(
            &mut *self.spare_maps[lens]
                .lock()
                .unwrap_or_else(|poisoned| poisoned.into_inner()),
        );
        let mut maps_of = |region: &Rect, timings: &mut LensTimings| {
            let started = std::time::Instant::now();
            let maps = corner_likelihood::CornerMaps::compute_reusing(
                image,
                region,
                corner_likelihood::SMOOTHING_SIGMA,
                spares.pop(),
            );
            timings.corner_maps += started.elapsed().as_secs_f64();
            timings.pixels += region.width() * region.height();
            maps
        };
        let mut found = Vec::new();
        let mut used = Vec::new();
        let mut full_search: Vec<usize> = Vec::new();
        for k in (0..self.templates.len()).filter(|&k| !settled[k]) {
            let Some(region) = self.region_for(k, lens, hints) else {
                full_search.push(k);
                continue;
            };
            let Some(maps) = maps_of(&region, &mut timings) else {
                continue;
            };
            let prior = &self.states[k].prior[lens];
            let started = std::time::Instant::now();
            let (read, reached) = self.detect(image, lens, &maps, &[k], prior);
            found.extend(read);
            furthest[k] = reached;
            timings.detect += started.elapsed().as_secs_f64();
            used.push(maps);
        }
        if !full_search.is_empty() && search_whole_image {
            let full = *image.rect();
            timings.whole_image = true;
            if let Some(maps) = maps_of(&full, &mut timings) {
                let none = LensPrior::default();
                let started = std::time::Instant::now();
                let (read, reached) = self.detect(image, lens, &maps, &full_search, &none);
                found.extend(read);
                for &k in &full_search {
                    furthest[k] = furthest[k].max(reached);
                }
                timings.detect += started.elapsed().as_secs_f64();
                used.push(maps);
            }
        }
        spares.extend(used);
        *self.spare_maps[lens]
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner()) = spares;
        LensReading {
            found,
            furthest,
            timings,
        }
    }

    /// Track every deployed marker in a stereo pair (whole frames or region read-outs of the
    /// rig's image size). `hints` may give predicted regions per marker.
    pub fn track(
        &mut self,
        left: &GreyImage,
        right: &GreyImage,
        hints: &[RoiHint],
    ) -> Result<Vec<MarkerEstimate>, TrackerError> {
        self.track_timed(left, right, hints)
            .map(|(estimates, _)| estimates)
    }

    /// [`track`](Self::track), with where its time went.
    pub fn track_timed(
        &mut self,
        left: &GreyImage,
        right: &GreyImage,
        hints: &[RoiHint],
    ) -> Result<(Vec<MarkerEstimate>, TrackTimings), TrackerError> {
        let started = std::time::Instant::now();
        for (lens, (img, name)) in [(left, "left"), (right, "right")].into_iter().enumerate() {
            let c = self.camera(lens);
            if img.frame_width() != c.width || img.frame_height() != c.height {
                return Err(TrackerError::ImageSize {
                    lens: name,
                    got_w: img.frame_width(),
                    got_h: img.frame_height(),
                    want_w: c.width,
                    want_h: c.height,
                });
            }
        }
        let n = self.templates.len();
        let images = [left, right];
        let mut timings = TrackTimings::default();
        let following = std::time::Instant::now();
        let mut this_frame: Vec<Option<Pose>> = self.states.iter().map(|s| s.predicted()).collect();
        let Follows {
            mut settled,
            mut doubted,
        } = self.follow_reported(images, &mut this_frame);
        timings.followed = settled.iter().filter(|s| s.is_some()).count();
        timings.follow = following.elapsed().as_secs_f64();
        let is_settled: Vec<bool> = settled.iter().map(|s| s.is_some()).collect();
        let mut readings: Vec<[Option<Identified>; 2]> = (0..n).map(|_| [None, None]).collect();
        let search_whole_image = self.searches_whole_image();
        let needs_search = (0..n)
            .filter(|&k| !is_settled[k])
            .any(|k| (0..2).any(|l| self.region_for(k, l, hints).is_none()));
        if search_whole_image && needs_search {
            self.frames_since_full_search = 0;
        } else {
            self.frames_since_full_search = self.frames_since_full_search.saturating_add(1);
        }
        // The two lenses are read at the same time (they share nothing until the fusion).
        let tracker = &*self;
        let lenses = if is_settled.iter().all(|s| *s) {
            None
        } else {
            Some(std::thread::scope(|scope| {
                let right_lens = scope
                    .spawn(|| tracker.read_lens(1, right, hints, search_whole_image, &is_settled));
                let left_lens = tracker.read_lens(0, left, hints, search_whole_image, &is_settled);
                let right_lens = right_lens
                    .join()
                    .unwrap_or_else(|panic| std::panic::resume_unwind(panic));
                [left_lens, right_lens]
            }))
        };
        let mut furthest = vec![LossReason::NotSearched; n];
        for (lens, reading) in lenses.into_iter().flatten().enumerate() {
            timings.lens[lens] = reading.timings;
            for (m, r) in reading.found {
                readings[m][lens] = Some(r);
            }
            for (f, r) in furthest.iter_mut().zip(reading.furthest) {
                *f = (*f).max(r);
            }
        }
        let fusing = std::time::Instant::now();
        let mut out = Vec::with_capacity(n);
        for (k, pair) in readings.into_iter().enumerate() {
            let estimate = match settled[k].take() {
                Some(e) => e,
                None => {
                    let occluders = follow::others(&this_frame, k);
                    let searched = self.fuse(k, &pair, images, furthest[k], &occluders);
                    let e = match doubted[k].take() {
                        Some(f)
                            if searched.status != TrackStatus::Tracked
                                || f.points.iter().sum::<usize>()
                                    >= searched.points.iter().sum::<usize>() =>
                        {
                            f
                        }
                        _ => searched,
                    };
                    this_frame[k] = e.ll_t_wm.or(this_frame[k]);
                    match this_frame[k] {
                        Some(at) if e.ll_t_wm.is_none() && self.mostly_hidden(&at, &occluders) => {
                            MarkerEstimate {
                                loss: Some(LossReason::Occluded),
                                ..e
                            }
                        }
                        _ => e,
                    }
                }
            };
            // Behind another marker, its region and its follow move on with the prediction.
            let hidden_at = this_frame[k].filter(|_| estimate.loss == Some(LossReason::Occluded));
            let memory = estimate
                .ll_t_wm
                .or(hidden_at)
                .map(|p| self.project_memory(&p));
            let state = &mut self.states[k];
            match (estimate.ll_t_wm, memory) {
                (Some(pose), Some(memory)) => state.tracked(pose, estimate.points, memory),
                (None, Some(memory)) => state.hidden(memory),
                _ => state.missed(self.config.misses_before_full_search),
            }
            out.push(estimate);
        }
        timings.fuse = fusing.elapsed().as_secs_f64();
        timings.total = started.elapsed().as_secs_f64();
        Ok((out, timings))
    }
}

#[cfg(test)]
pub(crate) mod synthetic;

#[cfg(test)]
mod tests;
