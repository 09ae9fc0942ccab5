//! The stereo wrist-marker tracker of the paper's §III (docs/design.md §7). It runs on the robot:
//! grey images in, `ll_T_wm` per deployed marker out, with an honest status.
//!
//! One module per stage of the paper, in the order a frame meets them:
//! - `ctwin_geometry::grey`: image preprocessing (grey images and region read-outs, §III.A.1);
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
//! lenses' points for eq. (3), `memory` keeps what the next frame's regions need, and
//! [`registry`] builds a marker source by name (the built-in one or a lab's).
#![deny(missing_docs)]

pub mod band_reading;
mod config;
pub mod corner_frame;
pub mod corner_likelihood;
pub mod distinctive;
pub mod edge_align;
pub mod edge_directions;
pub mod edge_model;
pub mod error;
mod estimate;
pub mod facing;
pub mod follow;
pub mod image_bias;
pub mod ippe;
mod judge;
mod memory;
mod monocular;
pub mod one_place;
pub mod ray_search;
pub mod registry;
pub mod roi;
mod source;
mod stereo_fusion;
pub mod stereo_refine;
pub mod subpixel;
pub mod template_match;
pub mod unit_reading;

pub use config::TrackerConfig;
pub use error::TrackerError;
pub use estimate::{LensTimings, LossReason, MarkerEstimate, RoiHint, TrackStatus, TrackTimings};
pub use source::{MarkerPoseSource, MarkerPoses};

use corner_likelihood::CornerMaps;
use ctwin_assets::catalog::MarkerDesign;
use ctwin_assets::element::elements;
use ctwin_geometry::Pose;
use ctwin_geometry::camera::{CameraModel, StereoRig};
use ctwin_geometry::grey::{GreyImage, Rect};
use distinctive::Identified;
use follow::Follows;
use memory::{LensPrior, MarkerState};
use nalgebra::Vector2;
use template_match::MarkerTemplates;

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

/// A marker the follow did not settle: its searched readings per lens, how far the search
/// got, and the follow's doubted reading, if any.
struct SearchedMarker<'a> {
    pair: &'a [Option<Identified>; 2],
    furthest: LossReason,
    followed: Option<MarkerEstimate>,
}

/// The stereo marker tracker.
pub struct Tracker {
    rig: StereoRig,
    config: TrackerConfig,
    templates: Vec<MarkerTemplates>,
    /// Each marker's cell edges, for the polish.
    edge_models: Vec<edge_align::EdgeModel>,
    /// The cycled band's edges of each cycled unit deployed (the same for all its markers).
    cycled_bands: Vec<([u8; 4], edge_align::EdgeModel)>,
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
        let templates: Vec<MarkerTemplates> = markers
            .iter()
            .map(|m| MarkerTemplates::new(m, &e))
            .collect();
        let edge_models: Vec<edge_align::EdgeModel> = markers
            .iter()
            .map(|m| edge_align::EdgeModel::new(m, &e))
            .collect();
        let mut cycled_bands: Vec<([u8; 4], edge_align::EdgeModel)> = Vec::new();
        for (t, model) in templates.iter().zip(&edge_models) {
            if !cycled_bands.iter().any(|(u, _)| *u == t.cycled_unit) {
                cycled_bands.push((t.cycled_unit, model.cycled_band()));
            }
        }
        Ok(Self {
            rig,
            config,
            templates,
            edge_models,
            cycled_bands,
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
        self.check_image_sizes(left, right)?;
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
        let (mut readings, furthest) = self.search_lenses(images, hints, &is_settled, &mut timings);
        one_place::refuse_conflicting_readings(
            &mut readings,
            [0, 1].map(|l| self.lens_t_ll(l).inverse()),
        );
        let fusing = std::time::Instant::now();
        let mut out = Vec::with_capacity(n);
        for (k, pair) in readings.into_iter().enumerate() {
            let estimate = match settled[k].take() {
                Some(e) => e,
                None => {
                    let searched = SearchedMarker {
                        pair: &pair,
                        furthest: furthest[k],
                        followed: doubted[k].take(),
                    };
                    self.settle_searched(k, searched, images, &mut this_frame)
                }
            };
            out.push(estimate);
        }
        one_place::refuse_readings_in_one_place(&mut out);
        for (k, estimate) in out.iter().enumerate() {
            self.remember(k, estimate, this_frame[k]);
        }
        timings.fuse = fusing.elapsed().as_secs_f64();
        timings.total = started.elapsed().as_secs_f64();
        Ok((out, timings))
    }

    /// Both images must have the rig's sizes.
    fn check_image_sizes(&self, left: &GreyImage, right: &GreyImage) -> Result<(), TrackerError> {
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
        Ok(())
    }

    /// The paper's search (§III.A–B) in both lenses at once for every marker the follow did
    /// not settle: each marker's reading per lens, and how far each lens's search got for it.
    fn search_lenses(
        &mut self,
        images: [&GreyImage; 2],
        hints: &[RoiHint],
        is_settled: &[bool],
        timings: &mut TrackTimings,
    ) -> (Vec<[Option<Identified>; 2]>, Vec<LossReason>) {
        let n = self.templates.len();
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
        let [left, right] = images;
        let lenses = if is_settled.iter().all(|s| *s) {
            None
        } else {
            Some(std::thread::scope(|scope| {
                let right_lens = scope
                    .spawn(|| tracker.read_lens(1, right, hints, search_whole_image, is_settled));
                let left_lens = tracker.read_lens(0, left, hints, search_whole_image, is_settled);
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
        (readings, furthest)
    }

    /// Marker `k`'s estimate when the follow did not settle it: the searched readings fused
    /// (eq. 3), or the doubted follow when it has as many points or the search failed; a
    /// marker lost where it is mostly behind another is reported occluded.
    fn settle_searched(
        &self,
        k: usize,
        searched: SearchedMarker<'_>,
        images: [&GreyImage; 2],
        this_frame: &mut [Option<Pose>],
    ) -> MarkerEstimate {
        // Nothing read, followed or predicted: lost, without gathering the other markers'
        // poses (with a whole catalog deployed that gathering, once per marker, cost ~20 ms).
        if searched.pair.iter().all(Option::is_none)
            && searched.followed.is_none()
            && this_frame[k].is_none()
        {
            return self.not_tracked(k, TrackStatus::Lost, searched.furthest);
        }
        let occluders = follow::others(this_frame, k);
        let fused = self.fuse(k, searched.pair, images, searched.furthest, &occluders);
        let e = match searched.followed {
            Some(f)
                if fused.status != TrackStatus::Tracked
                    || f.points.iter().sum::<usize>() >= fused.points.iter().sum::<usize>() =>
            {
                f
            }
            _ => fused,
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

    /// Marker `k`'s memory for the next frame: where it was reported, or, behind another
    /// marker, where it is predicted (its region and its follow move on with the prediction).
    fn remember(&mut self, k: usize, estimate: &MarkerEstimate, this_frame: Option<Pose>) {
        let hidden_at = this_frame.filter(|_| estimate.loss == Some(LossReason::Occluded));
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
    }
}

pub mod synthetic;

#[cfg(test)]
mod tests;
