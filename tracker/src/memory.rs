//! What the tracker remembers of each marker between frames: where its row was in each lens
//! (the next region's centre and scale) and its corners (where the next first corner is
//! looked for first).

use super::Tracker;
use super::facing::facing_cosine;
use ctwin_assets::geometry::corner_positions;
use ctwin_geometry::Pose;
use nalgebra::Vector2;

/// Where a marker was last seen in one lens.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct LensMemory {
    pub(super) centre: Vector2<f64>,
    /// Mean distance between adjacent corners (px): the paper's ROI scale.
    pub(super) spacing: f64,
    /// Largest distance between adjacent corners (px): about one element at the corner facing
    /// the lens, the first-corner match's scale hint.
    pub(super) element_px: f64,
}

/// What the last frame says about a marker in one lens: its row's corners (px), where the
/// next frame's first corner is looked for first.
#[derive(Clone, Debug, Default, PartialEq)]
pub(super) struct LensPrior {
    pub(super) corners: Vec<Vector2<f64>>,
    pub(super) element_px: Option<f64>,
}

#[derive(Clone, Debug, Default)]
pub(super) struct MarkerState {
    pub(super) last: [Option<LensMemory>; 2],
    pub(super) prior: [LensPrior; 2],
    pub(super) misses: u32,
    /// The last reported `ll_T_wm`, and the one reported the frame before it (when that frame
    /// was tracked too): the marker's motion per frame.
    pub(super) poses: [Option<Pose>; 2],
    /// Points per lens behind the last reported pose.
    pub(super) points: [usize; 2],
    /// Whether the last frame reported the marker hidden behind another.
    pub(super) occluded: bool,
}

/// Share of the last frame's points (per lens) below which a follow is doubted: the marker is
/// searched for as well, and the reading with more points wins.
pub(super) const FOLLOW_COVERAGE: f64 = 0.75;

/// Frames a marker may go unreported and still be followed from its predicted pose.
pub(super) const FOLLOW_FRAMES: u32 = 3;
/// The same, while it is reported hidden behind another marker (one passing in front at
/// 10 mm/s hides a marker for about a quarter of a second).
pub(super) const OCCLUDED_FOLLOW_FRAMES: u32 = 20;

impl MarkerState {
    /// Remember a reported pose, the points behind it and where it puts the row in each
    /// lens (a lens whose own search missed still gets its region).
    pub(super) fn tracked(
        &mut self,
        ll_t_wm: Pose,
        points: [usize; 2],
        (last, prior): ([Option<LensMemory>; 2], [LensPrior; 2]),
    ) {
        self.last = last;
        self.prior = prior;
        self.points = points;
        self.occluded = false;
        self.poses = [
            Some(ll_t_wm),
            if self.misses == 0 {
                self.poses[0]
            } else {
                None
            },
        ];
        self.misses = 0;
    }

    /// Not reported, but behind another marker where its prediction puts it: its region and
    /// its follow move on with the prediction (`memory` of the predicted pose), for a while.
    pub(super) fn hidden(&mut self, (last, prior): ([Option<LensMemory>; 2], [LensPrior; 2])) {
        self.misses = self.misses.saturating_add(1);
        self.occluded = true;
        self.last = last;
        self.prior = prior;
    }

    /// Not reported: after `misses_before_full_search` misses its region is forgotten (the
    /// whole images are searched).
    pub(super) fn missed(&mut self, misses_before_full_search: u32) {
        self.misses = self.misses.saturating_add(1);
        self.occluded = false;
        if self.misses >= misses_before_full_search {
            self.last = [None, None];
            self.prior = Default::default();
        }
    }

    /// Where the marker should be this frame (`ll_T_wm`), while it was reported at most
    /// [`FOLLOW_FRAMES`] frames ago: the last pose moved on at its last motion per frame
    /// (translation and rotation, each extrapolated on its own).
    pub(super) fn predicted(&self) -> Option<Pose> {
        let last = self.poses[0]?;
        let frames = if self.occluded {
            OCCLUDED_FOLLOW_FRAMES
        } else {
            FOLLOW_FRAMES
        };
        if self.misses > frames {
            return None;
        }
        let Some(before) = self.poses[1] else {
            return Some(last);
        };
        let frames = f64::from(self.misses + 1);
        let turn = ctwin_geometry::pose::log_so3(&(last.rotation * before.rotation.inverse()));
        let moved = last.translation - before.translation;
        Some(Pose::new(
            ctwin_geometry::pose::exp_so3(&(turn * frames)) * last.rotation,
            last.translation + moved * frames,
        ))
    }
}

impl Tracker {
    /// The corner row's centre and mean corner spacing in each lens under `ll_t_wm` (facing
    /// corners only), for the next frame's regions.
    pub(super) fn project_memory(
        &self,
        ll_t_wm: &Pose,
    ) -> ([Option<LensMemory>; 2], [LensPrior; 2]) {
        let memory: [Option<LensMemory>; 2] = std::array::from_fn(|lens| {
            let lens_t_wm = self.lens_t_ll(lens) * *ll_t_wm;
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
            let lens_t_wm = self.lens_t_ll(lens) * *ll_t_wm;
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
}
