//! One renderer and tracker on one sensor setting, and the errors of the tracker's
//! `ll_T_wm` against the renderer's truth.

use ctwin_assets::catalog::Catalog;
use ctwin_geometry::Pose;
use ctwin_geometry::camera::StereoRig;
use ctwin_geometry::grey::GreyImage;
use ctwin_render::truth::FrameTruth;
use ctwin_render::{RenderSettings, Scene, StereoRenderer};
use ctwin_tracker::{MarkerEstimate, TrackStatus, Tracker, TrackerConfig};
use serde::Serialize;

/// The error of one estimate against the truth.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct PoseError {
    /// Position error (m).
    pub position: f64,
    /// Orientation error (rad).
    pub orientation: f64,
}

/// Position and orientation error of `estimate` against `truth` (both `ll_T_wm`).
pub fn pose_error(estimate: &Pose, truth: &Pose) -> PoseError {
    PoseError {
        position: (estimate.translation - truth.translation).norm(),
        orientation: ctwin_geometry::pose::angle_error(&estimate.rotation, &truth.rotation).norm(),
    }
}

/// Renders frames and tracks them: one renderer per setting, one tracker.
pub struct Bench {
    /// The rig.
    pub rig: StereoRig,
    /// The renderer.
    pub renderer: StereoRenderer,
    /// The catalog.
    pub catalog: Catalog,
}

/// One frame's result.
#[derive(Clone, Debug)]
pub struct FrameResult {
    /// The tracker's output.
    pub estimates: Vec<MarkerEstimate>,
    /// The renderer's truth.
    pub truth: FrameTruth,
}

impl Bench {
    /// A bench with the default rig.
    pub fn new(settings: RenderSettings) -> anyhow::Result<Self> {
        let rig = StereoRig::default_endoscope();
        Ok(Self {
            renderer: StereoRenderer::new(rig.clone(), settings)?,
            rig,
            catalog: Catalog::committed()?,
        })
    }

    /// Render `scene` (world = `{ll}`) with noise seed `seed`: both lenses' grey images and
    /// the truth; the left colour image is also written to `save_left` when given.
    pub fn render_grey(
        &mut self,
        scene: &Scene,
        seed: u64,
        save_left: Option<&std::path::Path>,
    ) -> anyhow::Result<(GreyImage, GreyImage, FrameTruth)> {
        let frame = self
            .renderer
            .render(scene, &Pose::identity(), None, seed, true)?;
        if let Some(path) = save_left {
            frame.left.save(path)?;
        }
        let truth = self.renderer.truth(scene, &Pose::identity());
        Ok((
            GreyImage::from_rgb(&frame.left),
            GreyImage::from_rgb(&frame.right),
            truth,
        ))
    }

    /// Render `scene` (world = `{ll}`) and track `ids` in it with a fresh tracker (a first
    /// detection over the whole images).
    pub fn track(&mut self, scene: &Scene, ids: &[u32], seed: u64) -> anyhow::Result<FrameResult> {
        let (left, right, truth) = self.render_grey(scene, seed, None)?;
        let designs = ids
            .iter()
            .map(|&id| self.catalog.marker(id))
            .collect::<Result<Vec<_>, _>>()?;
        let mut tracker = Tracker::new(self.rig.clone(), &designs, TrackerConfig::default())?;
        let estimates = tracker.track(&left, &right, &[])?;
        Ok(FrameResult { estimates, truth })
    }
}

/// The truth's `ll_T_wm` of marker `id`.
pub fn truth_pose(truth: &FrameTruth, id: u32) -> Option<Pose> {
    truth
        .left
        .markers
        .iter()
        .find(|m| m.id == id)
        .map(|m| m.lens_t_wm)
}

/// Visible corners of marker `id` in the left lens, by the truth.
pub fn visible_corners(truth: &FrameTruth, id: u32) -> usize {
    truth
        .left
        .markers
        .iter()
        .find(|m| m.id == id)
        .map_or(0, |m| m.corners.iter().filter(|c| c.visible()).count())
}

/// Whether an estimate is tracked.
pub fn is_tracked(e: &MarkerEstimate) -> bool {
    e.status == TrackStatus::Tracked
}

/// SplitMix64: the sweep's seeded random numbers in [0, 1).
pub(crate) fn uniform(state: &mut u64) -> f64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
}

pub(crate) fn stats(v: &[f64]) -> [f64; 3] {
    if v.is_empty() {
        return [f64::NAN; 3];
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
    [mean, var.sqrt(), v.iter().cloned().fold(f64::MIN, f64::max)]
}
