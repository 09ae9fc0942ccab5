//! Where the tracker looks (paper §III.A.1): a square of ten mean corner spacings around the
//! last frame's row, ×1.05 per missed frame, the whole image at the start and after ten misses;
//! and, for a marker the tracker has lost, the region the kinematics predicts ("the ROI can also
//! be predicted using the kinematics of the surgical manipulator"), from the pose the
//! controller fed back.

use super::{MarkerPoseSource, RoiHint, Tracker};
use ctwin_geometry::Pose;
use ctwin_geometry::grey::Rect;
use nalgebra::Vector2;

impl Tracker {
    /// The part of each image the next [`track`](Self::track) call will read: the union of the
    /// markers' regions, or the whole image when some marker needs a full search. A camera
    /// with a region-of-interest read-out only needs these pixels.
    pub fn regions_needed(&self, hints: &[RoiHint]) -> [Rect; 2] {
        self.region_parts_needed(hints)
            .map(|parts| Rect::bounding(&parts))
    }

    /// The same pixels as [`regions_needed`](Self::regions_needed), as the separate
    /// rectangles they are made of (one per marker, overlapping ones merged; the whole image
    /// alone when a search needs it): a source that can read several rectangles out need not
    /// read the space between two markers far apart. Never empty.
    pub fn region_parts_needed(&self, hints: &[RoiHint]) -> [Vec<Rect>; 2] {
        let whole = self.searches_whole_image();
        std::array::from_fn(|lens| {
            let full = self.full_rect(lens);
            let mut parts: Vec<Rect> = Vec::new();
            for k in 0..self.templates.len() {
                let mut r = match self.region_for(k, lens, hints) {
                    Some(r) => r.grown(self.read_margin(k, lens)).intersect(&full),
                    None if whole => return vec![full],
                    None => continue,
                };
                if r.is_empty() {
                    continue;
                }
                // Merge with every part it overlaps (and those with what it has grown to).
                while let Some(i) = parts.iter().position(|p| !p.intersect(&r).is_empty()) {
                    r = r.union(&parts.swap_remove(i));
                }
                parts.push(r);
            }
            if parts.is_empty() {
                parts.push(full);
            }
            parts
        })
    }

    /// Pixels read around a search region (px): the corner likelihood's filter support (the
    /// σ = 1 px blur and two differences, 5 px) and a template patch around a corner on the
    /// region's edge (one element of the marker as last seen). A camera that sends exactly
    /// the region asked for loses no corner near its edge.
    fn read_margin(&self, k: usize, lens: usize) -> i32 {
        let s = &self.states[k];
        let element = s.last[lens]
            .or(s.last[1 - lens])
            .map_or(0.0, |m| m.element_px);
        6 + element.ceil() as i32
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
    pub(super) fn searches_whole_image(&self) -> bool {
        let any_tracked = self
            .states
            .iter()
            .any(|s| s.misses == 0 && s.last.iter().any(|m| m.is_some()));
        !any_tracked
            || self.frames_since_full_search.saturating_add(1) >= self.config.full_search_interval
    }

    pub(super) fn full_rect(&self, lens: usize) -> Rect {
        let c = self.camera(lens);
        Rect {
            x0: 0,
            y0: 0,
            x1: c.width as i32,
            y1: c.height as i32,
        }
    }

    /// The region marker `k` is looked for in, or `None` for the whole image.
    pub(super) fn region_for(&self, k: usize, lens: usize, hints: &[RoiHint]) -> Option<Rect> {
        if let Some(h) = hints.iter().find(|h| h.id == self.templates[k].id) {
            return Some(h.rects[lens]);
        }
        let s = &self.states[k];
        if s.misses >= self.config.misses_before_full_search && !s.occluded {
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
}

/// Margin of a lost marker's predicted region (m) around a vision-anchored pose: 3 mm,
/// growing by 5 mm per second blind, at most 15 mm.
pub const ANCHORED_MARGIN: [f64; 3] = [3e-3, 5e-3, 15e-3];

/// Margin (m) around the nominal kinematics when vision no longer vouches for any pose: the
/// model's error under a heavy load (about 20 mm at 120 g).
pub const UNANCHORED_MARGIN: f64 = 20e-3;

/// Blind frames between whole-image searches that ignore the prediction (in case it is wrong).
pub const BLIND_FULL_SEARCH_EVERY: usize = 30;

/// The region a lost marker is looked for in: the paper's "ROI predicted using the kinematics"
/// (§III.A.1). While the tracker sees the marker, its own memory is better and this gives
/// nothing; once it is lost, the pose the controller fed back (vision-anchored: the last
/// vision pose carried forward by eq. 10; else the nominal kinematics) is projected into both
/// lenses with a margin that grows with the time blind; every
/// [`BLIND_FULL_SEARCH_EVERY`] blind frames it gives nothing, so that the whole images are
/// searched in case the prediction is wrong.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LostMarkerRegion {
    blind_frames: usize,
    last_seen: Option<f64>,
}

impl LostMarkerRegion {
    /// Record whether the marker was seen in the frame at `time` (s); a frame that did not
    /// come counts as not seen.
    pub fn update(&mut self, seen: bool, time: f64) {
        if seen {
            self.blind_frames = 0;
            self.last_seen = Some(time);
        } else {
            self.blind_frames += 1;
        }
    }

    /// Frames in a row without the marker.
    pub fn blind_frames(&self) -> usize {
        self.blind_frames
    }

    /// The margin (m) at `time`: [`ANCHORED_MARGIN`] for a vision-anchored prediction, after
    /// the time since the marker was last seen; [`UNANCHORED_MARGIN`] otherwise.
    pub fn margin(&self, time: f64, anchored: bool) -> f64 {
        let [base, per_second, most] = ANCHORED_MARGIN;
        match self.last_seen {
            Some(seen) if anchored => (base + per_second * (time - seen).max(0.0)).min(most),
            _ => UNANCHORED_MARGIN,
        }
    }

    /// The region for the next frame of marker `id` predicted at `ll_t_wm`, with `margin`;
    /// `None` while the marker is seen, on every [`BLIND_FULL_SEARCH_EVERY`]-th blind frame, or
    /// when the prediction is not in front of both lenses.
    pub fn hint(
        &self,
        source: &dyn MarkerPoseSource,
        id: u32,
        ll_t_wm: &Pose,
        margin: f64,
    ) -> Option<RoiHint> {
        let n = self.blind_frames;
        if n == 0 || n.is_multiple_of(BLIND_FULL_SEARCH_EVERY) {
            return None;
        }
        source.region_for_pose(id, ll_t_wm, margin)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::TrackerConfig;
    use ctwin_assets::catalog::Catalog;
    use ctwin_geometry::camera::StereoRig;
    use nalgebra::{Rotation3, Vector3};

    #[test]
    fn a_predicted_region_is_given_only_while_blind_and_grows_with_the_time_blind() {
        let rig = StereoRig::default_endoscope();
        let catalog = Catalog::committed().unwrap();
        let tracker =
            Tracker::new(rig, &[catalog.marker(3).unwrap()], TrackerConfig::default()).unwrap();
        let ll_t_wm = Pose::new(
            Rotation3::from_axis_angle(&Vector3::x_axis(), 1.2),
            Vector3::new(0.0, 0.0, 0.06),
        );
        let dt = 1.0 / 60.0;
        let mut region = LostMarkerRegion::default();
        region.update(true, 0.0);
        assert!(region.hint(&tracker, 3, &ll_t_wm, 0.01).is_none(), "seen");
        // Width of the region after `n` blind frames.
        let width = |n: usize| {
            let mut r = LostMarkerRegion::default();
            r.update(true, 0.0);
            for k in 1..=n {
                r.update(false, k as f64 * dt);
            }
            let margin = r.margin(n as f64 * dt, true);
            r.hint(&tracker, 3, &ll_t_wm, margin)
                .map(|h| h.rects[0].x1 - h.rects[0].x0)
        };
        assert_eq!(
            width(30),
            None,
            "a whole-image search every 30 blind frames"
        );
        let (a, b, c) = (width(1).unwrap(), width(20).unwrap(), width(59).unwrap());
        assert!(a < b && b < c, "{a} {b} {c}");
        // The margin stops growing at 15 mm.
        assert_eq!(width(10 * 60 + 1), width(20 * 60 + 1));
        // Without an anchor, the nominal kinematics' margin.
        assert_eq!(region.margin(5.0, false), UNANCHORED_MARGIN);
        assert_eq!(
            LostMarkerRegion::default().margin(0.1, true),
            UNANCHORED_MARGIN
        );
    }
}
