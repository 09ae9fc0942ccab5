//! The stereo wrist-marker tracker of the paper's §III (DESIGN.md §7). It runs on the robot:
//! grey images in, `ll_T_wm` per deployed marker out, with an honest status.
//!
//! Stages, one module each: [`grey`] images and regions, [`likelihood`] (eq. 1 and the 9×9
//! non-maximum suppression), [`edges`] (eq. 2, mean shift), [`pattern`] (templates and
//! correlation), [`search`] (first corner and ray search), [`subpixel`] (Geiger refinement),
//! [`ippe`](mod@ippe), [`identify`](mod@identify) (distinctive units: roll and identity), [`lm`] (eq. 3 over both
//! lenses), and this module: regions of interest from the last frame, both lenses, fusion.

pub mod edges;
pub mod grey;
pub mod identify;
pub mod ippe;
pub mod likelihood;
pub mod lm;
pub mod pattern;
pub mod search;
pub mod subpixel;

use crate::Pose;
use crate::camera::{CameraModel, StereoRig};
use ctwin_assets::catalog::MarkerDesign;
use ctwin_assets::element::elements;
use ctwin_assets::geometry::{corner_positions, distinctive_centres};
use grey::{GreyImage, Rect};
use identify::{CornerRow, Identified, identify};
use likelihood::CornerMaps;
use lm::{LensObservations, Observation, refine_pose};
use nalgebra::{Point2, Vector2};
use pattern::MarkerTemplates;
use search::{match_first_corner, ray_search};
use serde::{Deserialize, Serialize};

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
    /// Largest RMS reprojection error (px, per lens) of a pose reported as tracked.
    pub max_rms_px: f64,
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
    /// used in the pose fit (0.25: beyond ~75°).
    pub min_facing_cosine: f64,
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
            max_position_std: 0.25e-3,
            max_orientation_std: 1.5f64.to_radians(),
            outlier_px: 2.5,
            max_first_candidates: 600,
            min_facing_cosine: 0.25,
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
}

/// A region the caller predicts a marker in (e.g. from the kinematics), per lens.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RoiHint {
    /// Marker id.
    pub id: u32,
    /// Regions in the left and right images.
    pub rects: [Rect; 2],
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
}

/// A marker point's index and where it was measured (px).
type IndexedPixel = (usize, Vector2<f64>);

/// Where a marker was last seen in one lens.
#[derive(Clone, Copy, Debug, PartialEq)]
struct LensMemory {
    centre: Vector2<f64>,
    /// Mean distance between adjacent corners (px): the paper's ROI scale.
    spacing: f64,
    /// Largest distance between adjacent corners (px): about one element at the corner facing
    /// the lens, the first-corner match's scale hint.
    element_px: f64,
}

/// What the last frame says about a marker in one lens: its row's corners (px), where the
/// next frame's first corner is looked for first.
#[derive(Clone, Debug, Default, PartialEq)]
struct LensPrior {
    corners: Vec<Vector2<f64>>,
    element_px: Option<f64>,
}

#[derive(Clone, Debug, Default)]
struct MarkerState {
    last: [Option<LensMemory>; 2],
    prior: [LensPrior; 2],
    misses: u32,
}

/// Cosine between the outward normal at a marker point (in `{wm}`) and the direction from the
/// point to the lens.
fn facing_cosine(lens_t_wm: &Pose, wm_p: nalgebra::Point3<f64>) -> f64 {
    let p = lens_t_wm.transform_point(&wm_p);
    let n = lens_t_wm.transform_vector(&nalgebra::Vector3::new(wm_p.x, wm_p.y, 0.0).normalize());
    -n.dot(&p.coords.normalize())
}

/// The stereo marker tracker.
pub struct Tracker {
    rig: StereoRig,
    config: TrackerConfig,
    templates: Vec<MarkerTemplates>,
    states: Vec<MarkerState>,
    /// Frames since the whole images were last searched.
    frames_since_full_search: u32,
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
            states: vec![MarkerState::default(); markers.len()],
            frames_since_full_search: u32::MAX,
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

    /// The part of each image the next [`track`](Self::track) call will read: the union of the
    /// markers' regions, or the whole image when some marker needs a full search. A camera
    /// with a region-of-interest read-out only needs these pixels.
    pub fn regions_needed(&self, hints: &[RoiHint]) -> [Rect; 2] {
        let whole = self.searches_whole_image();
        std::array::from_fn(|lens| {
            let full = self.full_rect(lens);
            let mut union: Option<Rect> = None;
            for k in 0..self.templates.len() {
                let r = match self.region_for(k, lens, hints) {
                    Some(r) => r.intersect(&full),
                    None if whole => return full,
                    None => continue,
                };
                union = Some(match union {
                    None => r,
                    Some(u) => Rect {
                        x0: u.x0.min(r.x0),
                        y0: u.y0.min(r.y0),
                        x1: u.x1.max(r.x1),
                        y1: u.y1.max(r.y1),
                    },
                });
            }
            union.unwrap_or(full)
        })
    }

    /// The regions where marker `id` shows in both lenses when it sits at `ll_t_wm` (a
    /// prediction: the kinematics, a pose from a moment ago), widened on every side by what
    /// `margin` (m) spans at the marker's nearest depth. This is the paper's "ROI predicted
    /// using the kinematics": it keeps a lost marker's search small where the tracker's own
    /// memory would have grown to the whole image. `None` when `id` is not deployed or the
    /// marker is not in front of both lenses.
    pub fn hint_from_pose(&self, id: u32, ll_t_wm: &Pose, margin: f64) -> Option<RoiHint> {
        self.templates.iter().find(|t| t.id == id)?;
        if !ll_t_wm.is_finite() || !margin.is_finite() || margin < 0.0 {
            return None;
        }
        use ctwin_assets::geometry::{RADIUS, Z_MAX, Z_MIN};
        let rl_t_ll = self.rig.ll_t_rl.inverse();
        let mut rects = [Rect {
            x0: 0,
            y0: 0,
            x1: 0,
            y1: 0,
        }; 2];
        for (lens, rect) in rects.iter_mut().enumerate() {
            let camera = self.camera(lens);
            let (mut lo, mut hi) = (
                Vector2::repeat(f64::INFINITY),
                Vector2::repeat(f64::NEG_INFINITY),
            );
            let mut nearest = f64::INFINITY;
            for i in 0..24 {
                let a = i as f64 * std::f64::consts::TAU / 24.0;
                for z in [Z_MIN, Z_MAX] {
                    let wm_p = nalgebra::Point3::new(RADIUS * a.cos(), RADIUS * a.sin(), z);
                    let ll_p = ll_t_wm.transform_point(&wm_p);
                    let p = if lens == 0 {
                        ll_p
                    } else {
                        rl_t_ll.transform_point(&ll_p)
                    };
                    let uv = camera.project(&p).ok()?;
                    lo = lo.inf(&uv.coords);
                    hi = hi.sup(&uv.coords);
                    nearest = nearest.min(p.z);
                }
            }
            let pad = camera.intrinsics.fx.max(camera.intrinsics.fy) * margin / nearest;
            *rect = Rect {
                x0: (lo.x - pad).floor() as i32,
                y0: (lo.y - pad).floor() as i32,
                x1: (hi.x + pad).ceil() as i32 + 1,
                y1: (hi.y + pad).ceil() as i32 + 1,
            };
        }
        Some(RoiHint { id, rects })
    }

    /// Whether the next frame searches the whole images for markers without a region: always
    /// while no marker is tracked, else every `full_search_interval` frames, so that one lost
    /// marker does not stall the loop for the others.
    fn searches_whole_image(&self) -> bool {
        let any_tracked = self
            .states
            .iter()
            .any(|s| s.misses == 0 && s.last.iter().any(|m| m.is_some()));
        !any_tracked
            || self.frames_since_full_search.saturating_add(1) >= self.config.full_search_interval
    }

    fn camera(&self, lens: usize) -> &CameraModel {
        if lens == 0 {
            &self.rig.left
        } else {
            &self.rig.right
        }
    }

    fn full_rect(&self, lens: usize) -> Rect {
        let c = self.camera(lens);
        Rect {
            x0: 0,
            y0: 0,
            x1: c.width as i32,
            y1: c.height as i32,
        }
    }

    /// The region marker `k` is looked for in, or `None` for the whole image.
    fn region_for(&self, k: usize, lens: usize, hints: &[RoiHint]) -> Option<Rect> {
        if let Some(h) = hints.iter().find(|h| h.id == self.templates[k].id) {
            return Some(h.rects[lens]);
        }
        let s = &self.states[k];
        if s.misses >= self.config.misses_before_full_search {
            return None;
        }
        let memory = s.last[lens].or(s.last[1 - lens])?;
        let side = self.config.roi_spacings
            * memory.spacing
            * self.config.roi_growth.powi(s.misses as i32);
        // The other lens's memory, shifted by nothing: the disparity (≤ f·b/30 mm ≈ 190 px) is
        // inside the region's growth only for near markers, so grow it by that much.
        let extra = if s.last[lens].is_none() { 400.0 } else { 0.0 };
        Some(Rect::square(memory.centre.x, memory.centre.y, side + extra))
    }

    /// Track every deployed marker in a stereo pair (whole frames or region read-outs of the
    /// rig's image size). `hints` may give predicted regions per marker.
    pub fn track(
        &mut self,
        left: &GreyImage,
        right: &GreyImage,
        hints: &[RoiHint],
    ) -> Result<Vec<MarkerEstimate>, TrackerError> {
        for (lens, (img, name)) in [(left, "left"), (right, "right")].into_iter().enumerate() {
            let c = self.camera(lens);
            if img.frame_width != c.width || img.frame_height != c.height {
                return Err(TrackerError::ImageSize {
                    lens: name,
                    got_w: img.frame_width,
                    got_h: img.frame_height,
                    want_w: c.width,
                    want_h: c.height,
                });
            }
        }
        let n = self.templates.len();
        let mut readings: Vec<[Option<Identified>; 2]> = (0..n).map(|_| [None, None]).collect();
        let search_whole_image = self.searches_whole_image();
        let needs_search = (0..n).any(|k| (0..2).any(|l| self.region_for(k, l, hints).is_none()));
        if search_whole_image && needs_search {
            self.frames_since_full_search = 0;
        } else {
            self.frames_since_full_search = self.frames_since_full_search.saturating_add(1);
        }
        for (lens, image) in [left, right].into_iter().enumerate() {
            // Markers with a region first, each in its own; then one search of the whole image
            // for the rest (and for those their region missed, when they need it).
            let mut full_search: Vec<usize> = Vec::new();
            for k in 0..n {
                let Some(region) = self.region_for(k, lens, hints) else {
                    full_search.push(k);
                    continue;
                };
                let Some(maps) = CornerMaps::compute(image, &region) else {
                    continue;
                };
                let prior = &self.states[k].prior[lens];
                for (m, reading) in self.detect(image, lens, &maps, &[k], prior) {
                    readings[m][lens] = Some(reading);
                }
            }
            if !full_search.is_empty() && search_whole_image {
                let full = image.rect;
                if let Some(maps) = CornerMaps::compute(image, &full) {
                    let none = LensPrior::default();
                    for (m, reading) in self.detect(image, lens, &maps, &full_search, &none) {
                        readings[m][lens] = Some(reading);
                    }
                }
            }
        }
        let mut out = Vec::with_capacity(n);
        for (k, pair) in readings.into_iter().enumerate() {
            let estimate = self.fuse(k, &pair, [left, right]);
            let memory = estimate.ll_t_wm.map(|p| self.project_memory(&p));
            let state = &mut self.states[k];
            if let Some((memory, priors)) = memory {
                state.misses = 0;
                state.prior = priors;
                // Where the fused pose puts the corner row in each lens (a lens whose own
                // search missed still gets its region).
                state.last = memory;
            } else {
                state.misses = state.misses.saturating_add(1);
                if state.misses >= self.config.misses_before_full_search {
                    state.last = [None, None];
                    state.prior = Default::default();
                }
            }
            out.push(estimate);
        }
        Ok(out)
    }

    /// The corner row's centre and mean corner spacing in each lens under `ll_t_wm` (facing
    /// corners only), for the next frame's regions.
    fn project_memory(&self, ll_t_wm: &Pose) -> ([Option<LensMemory>; 2], [LensPrior; 2]) {
        let lens_t_ll = [Pose::identity(), self.rig.ll_t_rl.inverse()];
        let memory: [Option<LensMemory>; 2] = std::array::from_fn(|lens| {
            let lens_t_wm = lens_t_ll[lens] * *ll_t_wm;
            let camera = self.camera(lens);
            let corners = corner_positions();
            let px: Vec<Option<Vector2<f64>>> = corners
                .iter()
                .map(|c| {
                    (facing_cosine(&lens_t_wm, *c) > 0.0)
                        .then(|| camera.project(&lens_t_wm.transform_point(c)).ok())
                        .flatten()
                        .map(|p| Vector2::new(p.x, p.y))
                })
                .collect();
            let seen: Vec<Vector2<f64>> = px.iter().flatten().copied().collect();
            if seen.is_empty() {
                return None;
            }
            let centre = seen.iter().sum::<Vector2<f64>>() / seen.len() as f64;
            let gaps: Vec<f64> = (0..corners.len())
                .filter_map(|i| Some((px[i]? - px[(i + 1) % corners.len()]?).norm()))
                .collect();
            let element_px = gaps.iter().cloned().fold(0.0, f64::max);
            let spacing = gaps.iter().sum::<f64>() / gaps.len().max(1) as f64;
            (element_px > 0.0).then_some(LensMemory {
                centre,
                spacing,
                element_px,
            })
        });
        let priors = std::array::from_fn(|lens| {
            let lens_t_wm = lens_t_ll[lens] * *ll_t_wm;
            LensPrior {
                corners: corner_positions()
                    .iter()
                    .filter(|c| facing_cosine(&lens_t_wm, **c) > 0.0)
                    .filter_map(|c| {
                        self.camera(lens)
                            .project(&lens_t_wm.transform_point(c))
                            .ok()
                    })
                    .map(|p| Vector2::new(p.x, p.y))
                    .collect(),
                element_px: memory[lens].map(|m| m.element_px),
            }
        });
        (memory, priors)
    }

    /// Find the markers `wanted` (indices) in one lens within `maps`.
    fn detect(
        &self,
        image: &GreyImage,
        lens: usize,
        maps: &CornerMaps,
        wanted: &[usize],
        prior: &LensPrior,
    ) -> Vec<(usize, Identified)> {
        let camera = self.camera(lens);
        let scale_hint = prior.element_px;
        let mut wanted: Vec<usize> = wanted.to_vec();
        let mut found = Vec::new();
        let mut consumed: Vec<Rect> = Vec::new();
        // Candidates in descending likelihood (paper §III.A), those within a fifth of an
        // element of a corner of the last frame's row first: after the first frame the
        // first candidate tried is nearly always a marker corner.
        let mut candidates = maps.candidates(&maps.rect);
        if let Some(e) = scale_hint {
            let near = |c: &likelihood::Candidate| {
                let p = Vector2::new(c.x as f64, c.y as f64);
                prior.corners.iter().any(|q| (q - p).norm() < 0.2 * e)
            };
            candidates.sort_by_key(|c| !near(c));
        }
        let mut tried = 0;
        for cand in &candidates {
            if wanted.is_empty() || tried >= self.config.max_first_candidates {
                break;
            }
            // Candidates on rows already read do not count against the budget.
            if consumed
                .iter()
                .any(|r| r.contains(cand.x as f64, cand.y as f64))
            {
                continue;
            }
            tried += 1;
            // The distinct cycled units among the markers still wanted.
            let mut units: Vec<[u8; 4]> = Vec::new();
            for &m in &wanted {
                if !units.contains(&self.templates[m].cycled_unit) {
                    units.push(self.templates[m].cycled_unit);
                }
            }
            let pairs: Vec<_> = units
                .iter()
                .map(|u| {
                    let m = wanted
                        .iter()
                        .find(|&&m| self.templates[m].cycled_unit == *u)
                        .expect("unit of a wanted marker");
                    self.templates[*m].cycled
                })
                .collect();
            let Some(first) = match_first_corner(image, maps, cand, &pairs, scale_hint) else {
                continue;
            };
            let templates = pairs[first.unit];
            let forward = ray_search(image, maps, &first.corner, first.parity, &templates, 1);
            let backward = ray_search(image, maps, &first.corner, first.parity, &templates, -1);
            let count = 1 + forward.len() + backward.len();
            if count < self.config.min_corners {
                continue;
            }
            let mut indices = Vec::with_capacity(count);
            let mut pixels = Vec::with_capacity(count);
            for (j, c) in backward.iter().enumerate().rev() {
                indices.push(-(j as i32) - 1);
                pixels.push(c.pixel);
            }
            indices.push(0);
            pixels.push(first.corner.pixel);
            for (j, c) in forward.iter().enumerate() {
                indices.push(j as i32 + 1);
                pixels.push(c.pixel);
            }
            let row = CornerRow {
                indices,
                pixels,
                parity: first.parity,
            };
            let candidates: Vec<usize> = wanted
                .iter()
                .copied()
                .filter(|&m| self.templates[m].cycled_unit == units[first.unit])
                .collect();
            let spacing = row
                .pixels
                .windows(2)
                .map(|w| (w[1] - w[0]).norm())
                .sum::<f64>()
                / (row.pixels.len() - 1) as f64;
            let (mut lo, mut hi) = (row.pixels[0], row.pixels[0]);
            for p in &row.pixels {
                lo = lo.inf(p);
                hi = hi.sup(p);
            }
            let around_row = Rect {
                x0: (lo.x - 0.5 * spacing) as i32,
                y0: (lo.y - 0.5 * spacing) as i32,
                x1: (hi.x + 0.5 * spacing) as i32 + 1,
                y1: (hi.y + 0.5 * spacing) as i32 + 1,
            };
            // Deployed markers with this cycled unit that are not looked for: a row of theirs
            // is recognised as theirs rather than misread as a wanted one.
            let others: Vec<usize> = (0..self.templates.len())
                .filter(|m| {
                    !candidates.contains(m) && self.templates[*m].cycled_unit == units[first.unit]
                })
                .collect();
            let identified =
                match identify(image, camera, &row, &self.templates, &candidates, &others) {
                    Ok(i) => i,
                    Err(identify::IdentifyError::OtherMarker(_)) => {
                        // Another marker's row: none of its corners need trying again.
                        consumed.push(around_row);
                        continue;
                    }
                    Err(_) => continue,
                };
            consumed.push(Rect {
                x0: (lo.x - 2.0 * spacing) as i32,
                y0: (lo.y - 4.0 * spacing) as i32,
                x1: (hi.x + 2.0 * spacing) as i32,
                y1: (hi.y + 4.0 * spacing) as i32,
            });
            let m = identified.marker;
            wanted.retain(|&w| w != m);
            found.push((m, identified));
        }
        found
    }

    /// The observations of one lens under `lens_t_wm`: every corner and pattern centre that
    /// faces the lens and is resolved (cells of 1.5 px at least), at its own ray-search position
    /// when `own` has it, else at the saddle refined from its projection.
    fn gather(
        &self,
        image: &GreyImage,
        lens: usize,
        lens_t_wm: &Pose,
        own: Option<&[IndexedPixel]>,
    ) -> Vec<Observation> {
        use ctwin_assets::geometry::{BETA, ELEMENT};
        let camera = self.camera(lens);
        let corners = corner_positions();
        let centres = distinctive_centres();
        let points = corners
            .iter()
            .enumerate()
            .map(|(i, p)| (Some(i), *p, i as f64 * BETA))
            .chain(
                centres
                    .iter()
                    .enumerate()
                    .map(|(u, p)| (None, *p, 4.0 * u as f64 * BETA)),
            );
        let mut out = Vec::new();
        for (corner, wm_p, angle) in points {
            if facing_cosine(lens_t_wm, wm_p) < self.config.min_facing_cosine {
                continue;
            }
            let own_px = corner.and_then(|i| own?.iter().find(|(j, _)| *j == i).map(|p| p.1));
            let project = |p: nalgebra::Point3<f64>| camera.project(&lens_t_wm.transform_point(&p));
            let (a, z) = (angle + 0.25 * BETA, wm_p.z + 0.25 * ELEMENT);
            let r = ctwin_assets::geometry::RADIUS;
            let (Ok(px), Ok(pa), Ok(pz)) = (
                project(wm_p),
                project(nalgebra::Point3::new(r * a.cos(), r * a.sin(), wm_p.z)),
                project(nalgebra::Point3::new(wm_p.x, wm_p.y, z)),
            ) else {
                continue;
            };
            let cell = (pa - px).norm().min((pz - px).norm());
            // Corners need cells of 1.5 px; pattern centres 3 px: smaller, a distinctive unit's
            // centre is pulled by its own surroundings (0.2–0.4 px at 120 mm, measured) and,
            // 2.6 mm above the corner row, tilts the fitted axis (2.1° → 1.4° at 120 mm).
            let min_cell = if corner.is_some() { 1.5 } else { 3.0 };
            if cell < min_cell || !camera.contains(&px) {
                continue;
            }
            // A corner the ray search found keeps its refined position; the rest are refined
            // from their projections.
            let refined = own_px.or_else(|| {
                subpixel::refine_saddle_exact(
                    image,
                    Vector2::new(px.x, px.y),
                    (0.22 * cell).clamp(0.8, 1.6),
                    (0.35 * cell).max(1.0),
                )
            });
            if let Some(q) = refined {
                out.push(Observation {
                    wm_p,
                    pixel: Point2::new(q.x, q.y),
                });
            }
        }
        out
    }

    /// Both lenses' observations as the fit takes them.
    fn lens_views<'a>(
        &'a self,
        lens_t_ll: &[Pose; 2],
        observations: &'a [Vec<Observation>; 2],
    ) -> Vec<LensObservations<'a>> {
        (0..2)
            .map(|l| LensObservations {
                camera: self.camera(l),
                lens_t_ll: lens_t_ll[l],
                points: &observations[l],
            })
            .collect()
    }

    /// Both lenses' readings of marker `k` → one refined `ll_T_wm`.
    fn fuse(
        &self,
        k: usize,
        pair: &[Option<Identified>; 2],
        images: [&GreyImage; 2],
    ) -> MarkerEstimate {
        let id = self.templates[k].id;
        let lost = |status| MarkerEstimate {
            id,
            status,
            ll_t_wm: None,
            rms_px: [f64::NAN; 2],
            points: [0, 0],
            corners: [0, 0],
            std: [f64::NAN; 2],
        };
        let ll_t_rl = self.rig.ll_t_rl;
        let rl_t_ll = ll_t_rl.inverse();
        let lens_t_ll = [Pose::identity(), rl_t_ll];
        // Start from a confident lens, the left first.
        let confident: Vec<usize> = (0..2)
            .filter(|&l| pair[l].as_ref().is_some_and(|r| !r.ambiguous))
            .collect();
        let Some(&first) = confident.first() else {
            return lost(if pair.iter().any(|r| r.is_some()) {
                TrackStatus::Ambiguous
            } else {
                TrackStatus::Lost
            });
        };
        let reading = pair[first].as_ref().expect("confident");
        let start = lens_t_ll[first].inverse() * reading.lens_t_wm;
        // A lens whose own reading disagrees with the start (by more than half a corner
        // spacing in roll or 3 mm) is a misreading: its points come from projection instead.
        let own: [Option<&[IndexedPixel]>; 2] = std::array::from_fn(|lens| {
            let r = pair[lens].as_ref()?;
            let own = lens_t_ll[lens].inverse() * r.lens_t_wm;
            let agrees = (own.translation - start.translation).norm() < 3e-3
                && crate::pose::angle_error(&own.rotation, &start.rotation).norm()
                    < 0.5 * ctwin_assets::geometry::BETA;
            agrees.then_some(r.corners.as_slice())
        });
        let mut observations: [Vec<Observation>; 2] = std::array::from_fn(|lens| {
            self.gather(images[lens], lens, &(lens_t_ll[lens] * start), own[lens])
        });
        // One more association round from the stereo fit: its projections are better than the
        // monocular start's, most of all in the lens that saw nothing by itself.
        {
            let lenses = self.lens_views(&lens_t_ll, &observations);
            if let Ok(f) = refine_pose(&lenses, &start) {
                observations = std::array::from_fn(|lens| {
                    self.gather(
                        images[lens],
                        lens,
                        &(lens_t_ll[lens] * f.ll_t_wm),
                        own[lens],
                    )
                });
            }
        }
        // Robust fit (Cauchy, 0.3 px), then the points beyond three robust deviations (0.5 px
        // at least, `outlier_px` at most) are dropped and the pose refitted plainly.
        let robust = {
            let lenses = self.lens_views(&lens_t_ll, &observations);
            lm::refine_pose_robust(&lenses, &start, 0.3)
        };
        let Ok((robust_fit, errors)) = robust else {
            return lost(TrackStatus::Lost);
        };
        let mut sorted = errors.clone();
        sorted.sort_by(f64::total_cmp);
        let median = sorted.get(sorted.len() / 2).copied().unwrap_or(0.0);
        let limit = (3.0 * 1.4826 * median).clamp(0.5, self.config.outlier_px);
        let n_left = observations[0].len();
        for l in 0..2 {
            let offset = if l == 0 { 0 } else { n_left };
            let kept: Vec<Observation> = observations[l]
                .iter()
                .enumerate()
                .filter(|(i, _)| errors[offset + i] <= limit)
                .map(|(_, o)| *o)
                .collect();
            observations[l] = kept;
        }
        let lenses = self.lens_views(&lens_t_ll, &observations);
        let Ok(f) = refine_pose(&lenses, &robust_fit.ll_t_wm) else {
            return lost(TrackStatus::Lost);
        };
        let points = [observations[0].len(), observations[1].len()];
        let supported = points.iter().sum::<usize>() >= self.config.min_corners
            && f.rms_px
                .iter()
                .all(|r| r.is_nan() || *r <= self.config.max_rms_px)
            && f.std[0] <= self.config.max_position_std
            && f.std[1] <= self.config.max_orientation_std;
        if !supported {
            return lost(TrackStatus::Lost);
        }
        // Corners lie on z = 0 of {wm}; pattern centres above it.
        let corners =
            std::array::from_fn(|l| observations[l].iter().filter(|o| o.wm_p.z == 0.0).count());
        MarkerEstimate {
            id,
            status: TrackStatus::Tracked,
            ll_t_wm: Some(f.ll_t_wm),
            rms_px: std::array::from_fn(|l| if points[l] > 0 { f.rms_px[l] } else { f64::NAN }),
            points,
            corners,
            std: f.std,
        }
    }
}

#[cfg(test)]
pub(crate) mod synthetic;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::StereoRig;
    use ctwin_assets::catalog::Catalog;
    use ctwin_assets::geometry::BETA;
    use nalgebra::{Rotation3, Vector3};

    /// `ll_T_wm` of a marker `depth` m in front, its axis `tilt` from the optical axis
    /// (leaning along x_ll), rolled by `roll` so that corner 0 faces the lens at roll 0.
    pub(crate) fn placement(depth: f64, tilt: f64, roll: f64, lateral: [f64; 2]) -> Pose {
        let z = Vector3::new(tilt.sin(), 0.0, tilt.cos());
        let toward = -Vector3::z();
        let x = (toward - z * toward.dot(&z)).normalize();
        let y = z.cross(&x);
        let base = Rotation3::from_basis_unchecked(&[x, y, z]);
        let roll = Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(z), roll);
        Pose::new(roll * base, Vector3::new(lateral[0], lateral[1], depth))
    }

    #[test]
    fn a_hint_from_a_pose_covers_the_marker_in_both_lenses_and_its_margin() {
        let rig = StereoRig::default_endoscope();
        let catalog = Catalog::committed().unwrap();
        let tracker = Tracker::new(
            rig.clone(),
            &[catalog.marker(3).unwrap()],
            TrackerConfig::default(),
        )
        .unwrap();
        let pose = placement(0.06, 1.2, 0.3, [0.004, -0.003]);
        let tight = tracker.hint_from_pose(3, &pose, 0.0).unwrap();
        let wide = tracker.hint_from_pose(3, &pose, 0.005).unwrap();
        let rl_t_ll = rig.ll_t_rl.inverse();
        for (lens, camera) in [&rig.left, &rig.right].into_iter().enumerate() {
            // Every corner of the marker projects inside the tight region.
            for c in corner_positions() {
                let ll_p = pose.transform_point(&c);
                let p = if lens == 0 {
                    ll_p
                } else {
                    rl_t_ll.transform_point(&ll_p)
                };
                let uv = camera.project(&p).unwrap();
                let r = tight.rects[lens];
                assert!(
                    uv.x >= r.x0 as f64
                        && uv.x < r.x1 as f64
                        && uv.y >= r.y0 as f64
                        && uv.y < r.y1 as f64,
                    "lens {lens}: {uv:?} outside {r:?}"
                );
            }
            // 5 mm at ≤ 60 mm is at least 5·1150/60 ≈ 96 px on each side.
            let (t, w) = (tight.rects[lens], wide.rects[lens]);
            assert!(t.x0 - w.x0 >= 90 && w.y1 - t.y1 >= 90, "{t:?} {w:?}");
            // The marker spans about 2·4 mm·1150/60 ≈ 150 px across.
            assert!((100..400).contains(&(t.x1 - t.x0)), "{t:?}");
        }
        // The right lens sees it shifted left by the disparity (f·b/z ≈ 96 px).
        assert!(tight.rects[0].x0 - tight.rects[1].x0 > 60);
        assert!(
            tracker.hint_from_pose(4, &pose, 0.0).is_none(),
            "not deployed"
        );
        let behind = Pose::from_translation(Vector3::new(0.0, 0.0, -0.05));
        assert!(tracker.hint_from_pose(3, &behind, 0.0).is_none());
    }

    fn track_synthetic(poses: &[(u32, Pose)]) -> (Vec<MarkerEstimate>, StereoRig) {
        let rig = StereoRig::default_endoscope();
        let catalog = Catalog::committed().unwrap();
        let designs: Vec<_> = poses
            .iter()
            .map(|(id, _)| catalog.marker(*id).unwrap())
            .collect();
        let rl_t_ll = rig.ll_t_rl.inverse();
        let left: Vec<_> = poses
            .iter()
            .zip(&designs)
            .map(|((_, p), d)| (*p, d))
            .collect();
        let right: Vec<_> = poses
            .iter()
            .zip(&designs)
            .map(|((_, p), d)| (rl_t_ll * *p, d))
            .collect();
        let l = synthetic::draw_markers(&rig.left, &left);
        let r = synthetic::draw_markers(&rig.right, &right);
        let mut tracker = Tracker::new(rig.clone(), &designs, TrackerConfig::default()).unwrap();
        (tracker.track(&l, &r, &[]).unwrap(), rig)
    }

    #[test]
    fn tracks_a_synthetic_marker_to_a_few_hundredths_of_a_millimetre() {
        for (depth, tilt, roll) in [
            (0.06, 90f64.to_radians(), 0.0),
            (0.05, 60f64.to_radians(), 5.0 * BETA),
            (0.09, 75f64.to_radians(), -7.3 * BETA),
        ] {
            let truth = placement(depth, tilt, roll, [0.002, -0.001]);
            let (out, _) = track_synthetic(&[(3, truth)]);
            assert_eq!(out.len(), 1);
            let e = &out[0];
            assert_eq!(
                e.status,
                TrackStatus::Tracked,
                "{depth} {tilt} {roll}: {e:?}"
            );
            let p = e.ll_t_wm.unwrap();
            let dp = (p.translation - truth.translation).norm();
            let dr = crate::pose::angle_error(&p.rotation, &truth.rotation).norm();
            eprintln!(
                "synthetic {depth} m, tilt {:.0}°, roll {roll:.2}: {:.4} mm, {:.3}°, rms {:?}, points {:?}",
                tilt.to_degrees(),
                dp * 1e3,
                dr.to_degrees(),
                e.rms_px,
                e.points
            );
            assert!(dp < 0.05e-3, "{dp}");
            assert!(dr < 0.3f64.to_radians(), "{dr}");
        }
    }

    #[test]
    fn bad_deployments_and_images_are_errors() {
        let rig = StereoRig::default_endoscope();
        let catalog = Catalog::committed().unwrap();
        let m = catalog.marker(3).unwrap();
        assert_eq!(
            Tracker::new(rig.clone(), &[], TrackerConfig::default()).err(),
            Some(TrackerError::NoMarkers)
        );
        assert_eq!(
            Tracker::new(
                rig.clone(),
                &[m.clone(), m.clone()],
                TrackerConfig::default()
            )
            .err(),
            Some(TrackerError::DuplicateMarker(3))
        );
        let mut t = Tracker::new(rig, &[m], TrackerConfig::default()).unwrap();
        let small = GreyImage {
            frame_width: 640,
            frame_height: 480,
            rect: Rect {
                x0: 0,
                y0: 0,
                x1: 640,
                y1: 480,
            },
            data: vec![0.5; 640 * 480],
        };
        assert!(matches!(
            t.track(&small, &small, &[]),
            Err(TrackerError::ImageSize { .. })
        ));
    }

    #[test]
    fn regions_follow_the_marker_grow_on_misses_and_fall_back_to_the_whole_image() {
        let truth = placement(0.06, 80f64.to_radians(), 0.3, [0.003, 0.001]);
        let rig = StereoRig::default_endoscope();
        let catalog = Catalog::committed().unwrap();
        let design = catalog.marker(3).unwrap();
        let l = synthetic::draw_markers(&rig.left, &[(truth, &design)]);
        let r = synthetic::draw_markers(&rig.right, &[(rig.ll_t_rl.inverse() * truth, &design)]);
        let blank = GreyImage {
            data: vec![0.45; l.data.len()],
            ..l.clone()
        };
        let mut t = Tracker::new(rig.clone(), &[design], TrackerConfig::default()).unwrap();
        let full = t.full_rect(0);
        assert_eq!(
            t.regions_needed(&[])[0],
            full,
            "the first frame searches everything"
        );
        assert_eq!(
            t.track(&l, &r, &[]).unwrap()[0].status,
            TrackStatus::Tracked
        );
        let first = t.regions_needed(&[])[0];
        let centre = rig
            .left
            .project(&nalgebra::Point3::from(truth.translation))
            .unwrap();
        assert!(first.contains(centre.x, centre.y));
        // 10 × the mean corner spacing: at 60 mm, a corner spacing is 10–20 px.
        assert!((100..=260).contains(&first.width()), "{first:?}");
        // Misses grow the region by 1.05 each; after ten the whole image is searched again.
        let mut side = first.width() as f64;
        for miss in 1..=9 {
            assert_eq!(
                t.track(&blank, &blank, &[]).unwrap()[0].status,
                TrackStatus::Lost
            );
            let now = t.regions_needed(&[])[0].width() as f64;
            assert!(
                (now / side - 1.05).abs() < 0.03,
                "miss {miss}: {side} -> {now}"
            );
            side = now;
        }
        t.track(&blank, &blank, &[]).unwrap();
        assert_eq!(t.regions_needed(&[])[0], full);
        // A caller's hint wins over the memory.
        let hint = RoiHint {
            id: 3,
            rects: [Rect::square(500.0, 500.0, 50.0); 2],
        };
        assert_eq!(t.regions_needed(&[hint])[0], hint.rects[0]);
    }

    #[test]
    fn two_markers_side_by_side_keep_their_identities() {
        let a = placement(0.07, 90f64.to_radians(), 0.2, [-0.006, 0.0]);
        let b = placement(0.07, 85f64.to_radians(), 2.0, [0.006, 0.0]);
        // 3 and 59 share their distinctive units, 3 and 4 their cycled unit.
        let c = placement(0.07, 75f64.to_radians(), 4.0, [0.0, 0.012]);
        let (out, _) = track_synthetic(&[(3, a), (59, b), (4, c)]);
        for (e, truth) in out.iter().zip([a, b, c]) {
            assert_eq!(e.status, TrackStatus::Tracked, "{e:?}");
            let d = (e.ll_t_wm.unwrap().translation - truth.translation).norm();
            assert!(d < 0.1e-3, "marker {}: {d}", e.id);
        }
    }
}
