//! What the tracker remembers of each marker between frames: where its row was in each lens
//! (the next region's centre and scale) and its corners (where the next first corner is
//! looked for first).

use super::Tracker;
use super::stereo_fusion::facing_cosine;
use crate::Pose;
use ctwin_assets::geometry::corner_positions;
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
}

impl Tracker {
    /// The corner row's centre and mean corner spacing in each lens under `ll_t_wm` (facing
    /// corners only), for the next frame's regions.
    pub(super) fn project_memory(
        &self,
        ll_t_wm: &Pose,
    ) -> ([Option<LensMemory>; 2], [LensPrior; 2]) {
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
}
