//! Following a marker the tracker reported a moment ago: its corners and pattern centres are
//! gathered where its predicted pose projects them in both lenses and the pose is refitted
//! from them (eq. 3), with no first corner, ray search or identification. Whatever part of
//! the row is in view serves, gaps and all, so a marker half hidden by tissue, the needle or
//! the other instrument is still followed; the identity is the one it had, kept only while
//! the distinctive units in view do not read better as another deployed marker.
//!
//! A follow that the gates reject, that lands far from the prediction or whose units
//! contradict its identity is dropped, and the marker is searched for as the paper does
//! (§III.A–C).

use super::IndexedPixel;
use super::corner_likelihood::CornerMaps;
use super::distinctive::{DISTINCTIVE_MATCH, IDENTITY_MARGIN};
use super::facing::facing_cosine;
use super::memory::FOLLOW_COVERAGE;
use super::ray_search::{NEXT_MATCH, SEARCH_LENGTH, corner_near};
use super::stereo_fusion::Fitted;
use super::stereo_fusion::hidden_by;
use super::stereo_refine::refine_pose;
use super::template_match::{ncc, sample_surface};
use super::{MarkerEstimate, TrackStatus, Tracker};
use ctwin_assets::geometry::{BETA, CORNERS, DISTINCTIVE, DISTINCTIVE_Z, distinctive_centres};
use ctwin_geometry::Pose;
use ctwin_geometry::grey::GreyImage;
use ctwin_geometry::grey::Rect;
use nalgebra::Vector2;

/// Farthest a followed pose may land from its prediction (m): beyond, the points it gathered
/// are another object's.
pub const FOLLOW_MAX_JUMP: f64 = 2e-3;
/// Largest turn from the prediction (rad): under half a corner spacing (7.5°), so a follow
/// never slips the row by a corner.
pub const FOLLOW_MAX_TURN: f64 = 0.4 * BETA;
/// Cosine with the line of sight a distinctive unit needs to be read for the identity check
/// (within 60° of facing the lens: the templates hold up to about there).
const UNIT_FACING_COSINE: f64 = 0.5;

/// What following the reported markers gave, per marker.
pub(super) struct Follows {
    /// Follows that hold with enough points: no search needed.
    pub(super) settled: Vec<Option<MarkerEstimate>>,
    /// Follows with clearly fewer points than the last frame had: kept in case the search
    /// does no better.
    pub(super) doubted: Vec<Option<MarkerEstimate>>,
}

/// The poses known this frame of every marker but `k`: what may hide `k`'s points.
pub(super) fn others(this_frame: &[Option<Pose>], k: usize) -> Vec<Pose> {
    this_frame
        .iter()
        .enumerate()
        .filter(|&(j, _)| j != k)
        .filter_map(|(_, p)| *p)
        .collect()
}

impl Tracker {
    /// Follow every marker that has a prediction in `this_frame` (`ll_T_wm` per marker),
    /// nearest the lens first (a near marker hides a far one, not the other way round);
    /// `this_frame` is updated with each follow's pose as it comes, since it is what hides
    /// the other markers' points.
    pub(super) fn follow_reported(
        &self,
        images: [&GreyImage; 2],
        this_frame: &mut [Option<Pose>],
    ) -> Follows {
        let n = self.templates.len();
        let mut out = Follows {
            settled: vec![None; n],
            doubted: vec![None; n],
        };
        if !self.config.follow {
            return out;
        }
        let mut order: Vec<usize> = (0..n).filter(|&k| this_frame[k].is_some()).collect();
        order.sort_by(|&a, &b| {
            let depth = |k: usize| this_frame[k].map_or(f64::MAX, |p| p.translation.z);
            depth(a).total_cmp(&depth(b))
        });
        for k in order {
            let Some(predicted) = this_frame[k] else {
                continue;
            };
            let occluders = others(this_frame, k);
            let before = self.states[k].points;
            if let Some((estimate, covered)) =
                self.follow(k, &predicted, images, &occluders, before)
            {
                this_frame[k] = estimate.ll_t_wm;
                if covered {
                    out.settled[k] = Some(estimate);
                } else {
                    out.doubted[k] = Some(estimate);
                }
            }
        }
        out
    }

    /// Marker `k` followed from `predicted` (`ll_T_wm`) in both images, `ll_occluders` being
    /// the other markers' poses this frame, and whether it kept [`FOLLOW_COVERAGE`] of
    /// `before` (the points per lens of the last report). `None` when the follow does not
    /// hold (the caller searches for the marker instead).
    ///
    /// The points are first refined straight from their projections (a saddle within a
    /// third of a cell: enough at the usual motion per frame and nearly free); when that
    /// gathers too few, each predicted corner is looked for as the ray search looks for the
    /// next one, within 0.45 corner spacings, and the reading with more points is kept.
    pub(super) fn follow(
        &self,
        k: usize,
        predicted: &Pose,
        images: [&GreyImage; 2],
        ll_occluders: &[Pose],
        before: [usize; 2],
    ) -> Option<(MarkerEstimate, bool)> {
        let covered = |e: &MarkerEstimate| {
            (0..2).all(|l| e.points[l] as f64 >= FOLLOW_COVERAGE * before[l] as f64)
        };
        let near = self.attempt(k, predicted, [None, None], images, ll_occluders);
        if near.as_ref().is_some_and(covered) {
            return near.map(|e| (e, true));
        }
        let found = self.corners_near_prediction(k, predicted, images, ll_occluders);
        let own = [Some(found[0].as_slice()), Some(found[1].as_slice())];
        let searched = self.attempt(k, predicted, own, images, ll_occluders);
        let best = match (near, searched) {
            (Some(a), Some(b)) => {
                if b.points.iter().sum::<usize>() > a.points.iter().sum::<usize>() {
                    b
                } else {
                    a
                }
            }
            (a, b) => a.or(b)?,
        };
        let ok = covered(&best);
        Some((best, ok))
    }

    /// Each corner that a lens should see of marker `k` at `predicted`, looked for around
    /// its projection within 0.45 corner spacings (the ray search's window), by its
    /// parity's template: `{wm}` index and refined pixel, per lens.
    fn corners_near_prediction(
        &self,
        k: usize,
        predicted: &Pose,
        images: [&GreyImage; 2],
        ll_occluders: &[Pose],
    ) -> [Vec<IndexedPixel>; 2] {
        use ctwin_assets::geometry::{ELEMENT, corner_positions};
        std::array::from_fn(|lens| {
            let lens_t_wm = self.lens_t_ll(lens) * *predicted;
            let camera = self.camera(lens);
            let project = |p: &nalgebra::Point3<f64>| {
                camera
                    .project(&lens_t_wm.transform_point(p))
                    .ok()
                    .map(|q| Vector2::new(q.x, q.y))
            };
            let visible: Vec<usize> = self
                .visible_points(lens, &lens_t_wm, ll_occluders)
                .iter()
                .filter_map(|p| p.corner)
                .collect();
            let corners = corner_positions();
            let mut wanted = Vec::new();
            for &i in &visible {
                let next = corners[(i + 1) % CORNERS];
                let above = corners[i] + nalgebra::Vector3::z() * ELEMENT;
                let (Some(p), Some(n), Some(a)) =
                    (project(&corners[i]), project(&next), project(&above))
                else {
                    continue;
                };
                wanted.push((i, p, n - p, a - p));
            }
            let Some(reach) = wanted.iter().map(|w| w.2.norm()).max_by(f64::total_cmp) else {
                return Vec::new();
            };
            let (mut lo, mut hi) = (wanted[0].1, wanted[0].1);
            for w in &wanted {
                lo = lo.inf(&w.1);
                hi = hi.sup(&w.1);
            }
            let region = Rect {
                x0: (lo.x - reach) as i32,
                y0: (lo.y - reach) as i32,
                x1: (hi.x + reach) as i32 + 1,
                y1: (hi.y + reach) as i32 + 1,
            };
            let Some(maps) =
                CornerMaps::compute(images[lens], &region.intersect(images[lens].rect()))
            else {
                return Vec::new();
            };
            let cycled = self.templates[k].cycled;
            wanted
                .iter()
                .filter_map(|&(i, p, right, up)| {
                    let limit = (0.45 * right.norm()).min(0.5 * SEARCH_LENGTH);
                    corner_near(
                        images[lens],
                        &maps,
                        p,
                        limit,
                        &right,
                        &up,
                        cycled[i % 2],
                        |_| right,
                    )
                    .map(|c| (i, c.pixel))
                })
                .collect()
        })
    }

    /// One follow from `predicted` with `own` corners where a lens has them (the rest
    /// refined from their projections): fitted, verified and judged.
    fn attempt(
        &self,
        k: usize,
        predicted: &Pose,
        own: [Option<&[IndexedPixel]>; 2],
        images: [&GreyImage; 2],
        ll_occluders: &[Pose],
    ) -> Option<MarkerEstimate> {
        let fitted = self.fit_at(predicted, own, images, ll_occluders).ok()?;
        let fitted = self.verified(k, images, fitted)?;
        let estimate = self.judge(k, fitted, images, ll_occluders, false);
        if estimate.status != TrackStatus::Tracked {
            return None;
        }
        let pose = estimate.ll_t_wm?;
        let jump = (pose.translation - predicted.translation).norm();
        let turn = ctwin_geometry::pose::angle_error(&pose.rotation, &predicted.rotation).norm();
        if jump > FOLLOW_MAX_JUMP || turn > FOLLOW_MAX_TURN {
            return None;
        }
        if self.identity_contradicted(k, images, &pose, ll_occluders) {
            return None;
        }
        Some(estimate)
    }

    /// The fit with only the points whose surroundings, sampled on the cylinder under the
    /// fitted pose, match marker `k`'s templates there (the cycled unit of the corner's
    /// parity; the distinctive unit over a pattern centre), refitted when any went. Points
    /// gathered at projections need no template to be found; this is where a follow that
    /// slipped onto other corners, or onto something else's, shows.
    fn verified(&self, k: usize, images: [&GreyImage; 2], fitted: Fitted) -> Option<Fitted> {
        let pose = fitted.fit.ll_t_wm;
        let mut observations = fitted.observations;
        let before = observations[0].len() + observations[1].len();
        for (lens, kept) in observations.iter_mut().enumerate() {
            let lens_t_wm = self.lens_t_ll(lens) * pose;
            kept.retain(|o| self.point_matches(k, images[lens], lens, &lens_t_wm, &o.wm_p));
        }
        if observations[0].len() + observations[1].len() == before {
            return Some(Fitted {
                fit: fitted.fit,
                observations,
            });
        }
        let lenses = self.lens_views(&observations);
        let fit = refine_pose(&lenses, &pose).ok()?;
        Some(Fitted { fit, observations })
    }

    /// Whether the surface around marker point `wm_p` under `lens_t_wm` matches marker
    /// `k`'s template there.
    fn point_matches(
        &self,
        k: usize,
        image: &GreyImage,
        lens: usize,
        lens_t_wm: &Pose,
        wm_p: &nalgebra::Point3<f64>,
    ) -> bool {
        let t = &self.templates[k];
        let angle = wm_p.y.atan2(wm_p.x);
        let (template, threshold) = if wm_p.z == 0.0 {
            let i = (angle / BETA).round().rem_euclid(CORNERS as f64) as usize;
            (t.cycled[i % 2], NEXT_MATCH)
        } else {
            let u = (angle / (4.0 * BETA))
                .round()
                .rem_euclid(DISTINCTIVE as f64) as usize;
            (t.distinctive[u], DISTINCTIVE_MATCH)
        };
        sample_surface(image, self.camera(lens), lens_t_wm, angle, wm_p.z)
            .is_some_and(|s| ncc(&s, template) >= threshold)
    }

    /// Whether, with a marker at `ll_t_wm`, other markers at `ll_occluders` hide more than
    /// half of the corners either lens would see of it.
    pub(super) fn mostly_hidden(&self, ll_t_wm: &Pose, ll_occluders: &[Pose]) -> bool {
        (0..2).any(|lens| {
            let lens_t_wm = self.lens_t_ll(lens) * *ll_t_wm;
            let corners = |occluders: &[Pose]| {
                self.visible_points(lens, &lens_t_wm, occluders)
                    .iter()
                    .filter(|p| p.corner.is_some())
                    .count()
            };
            let all = corners(&[]);
            all > 0 && 2 * corners(ll_occluders) < all
        })
    }

    /// Whether the distinctive units that face a lens under `ll_t_wm` (and are not behind
    /// another marker) read better, by [`IDENTITY_MARGIN`], as another deployed marker's
    /// than as marker `k`'s. Units not in view say nothing: the identity carries over.
    fn identity_contradicted(
        &self,
        k: usize,
        images: [&GreyImage; 2],
        ll_t_wm: &Pose,
        ll_occluders: &[Pose],
    ) -> bool {
        if self.templates.len() < 2 {
            return false;
        }
        let mut sums = vec![0.0f64; self.templates.len()];
        for (lens, image) in images.iter().enumerate() {
            let lens_t_ll = self.lens_t_ll(lens);
            let lens_t_wm = lens_t_ll * *ll_t_wm;
            let occluders: Vec<Pose> = ll_occluders.iter().map(|o| lens_t_ll * *o).collect();
            for (u, centre) in distinctive_centres().iter().enumerate() {
                if facing_cosine(&lens_t_wm, *centre) < UNIT_FACING_COSINE {
                    continue;
                }
                let lens_p = lens_t_wm.transform_point(centre);
                if occluders.iter().any(|o| hidden_by(&lens_p, o)) {
                    continue;
                }
                let angle = 4.0 * u as f64 * BETA;
                let Some(samples) =
                    sample_surface(image, self.camera(lens), &lens_t_wm, angle, DISTINCTIVE_Z)
                else {
                    continue;
                };
                for (m, t) in self.templates.iter().enumerate() {
                    sums[m] += ncc(&samples, t.distinctive[u % DISTINCTIVE]);
                }
            }
        }
        sums.iter()
            .enumerate()
            .any(|(m, s)| m != k && *s > sums[k] + IDENTITY_MARGIN)
    }
}

#[cfg(test)]
mod tests {
    use crate::synthetic::draw_markers;
    use crate::tests::placement;
    use crate::{LossReason, TrackStatus, Tracker, TrackerConfig};
    use ctwin_assets::catalog::Catalog;
    use ctwin_assets::geometry::{corner_positions, distinctive_centres};
    use ctwin_geometry::Pose;
    use ctwin_geometry::camera::StereoRig;
    use ctwin_geometry::grey::GreyImage;
    use nalgebra::{Point3, Vector2};

    /// Both lenses' images of `markers` (`ll_T_wm`, id), drawn far to near.
    fn stereo(rig: &StereoRig, markers: &[(Pose, u32)]) -> [GreyImage; 2] {
        let catalog = Catalog::committed().unwrap();
        let mut sorted: Vec<_> = markers
            .iter()
            .map(|(p, id)| (*p, catalog.marker(*id).unwrap()))
            .collect();
        sorted.sort_by(|a, b| b.0.translation.z.total_cmp(&a.0.translation.z));
        let rl_t_ll = rig.ll_t_rl.inverse();
        let left: Vec<_> = sorted.iter().map(|(p, d)| (*p, d)).collect();
        let right: Vec<_> = sorted.iter().map(|(p, d)| (rl_t_ll * *p, d)).collect();
        [
            draw_markers(&rig.left, &left),
            draw_markers(&rig.right, &right),
        ]
    }

    /// `image` with the half-plane `n · (p − at) > 0` (px) painted over with a flat tissue
    /// grey and a faint stripe, as an occluding organ would be.
    fn hide_half_plane(image: &GreyImage, at: Vector2<f64>, n: Vector2<f64>) -> GreyImage {
        let r = *image.rect();
        let mut data = Vec::with_capacity(r.width() * r.height());
        for y in r.y0..r.y1 {
            for x in r.x0..r.x1 {
                let p = Vector2::new(x as f64, y as f64);
                let v = if n.dot(&(p - at)) > 0.0 {
                    0.62 + 0.03 * ((x as f64 * 0.21).sin() as f32 as f64)
                } else {
                    image.sample(x as f64, y as f64).unwrap_or(0.45) as f64
                };
                data.push(v as f32);
            }
        }
        GreyImage::new(image.frame_width(), image.frame_height(), r, data).unwrap()
    }

    fn error(estimate: &Pose, truth: &Pose) -> (f64, f64) {
        (
            (estimate.translation - truth.translation).norm(),
            ctwin_geometry::pose::angle_error(&estimate.rotation, &truth.rotation).norm(),
        )
    }

    #[test]
    fn a_tracked_marker_half_hidden_by_tissue_is_still_followed() {
        let rig = StereoRig::default_endoscope();
        let catalog = Catalog::committed().unwrap();
        let design = catalog.marker(3).unwrap();
        let config = TrackerConfig::default();
        let mut tracker = Tracker::new(rig.clone(), std::slice::from_ref(&design), config).unwrap();
        let rl_t_ll = rig.ll_t_rl.inverse();
        let truth_at = |f: usize| {
            placement(
                0.065,
                80f64.to_radians(),
                0.4 + 0.004 * f as f64,
                [0.001 + 0.00005 * f as f64, -0.0005],
            )
        };
        let (mut occluded_frames, mut tracked, mut fresh_tracked) = (0, 0, 0);
        for f in 0..40 {
            let truth = truth_at(f);
            let [mut l, mut r] = stereo(&rig, &[(truth, 3)]);
            if f >= 4 {
                // The tissue's edge runs through the marker's image centre across the row:
                // half the row is hidden in each lens.
                let mut kept_corners = [0usize; 2];
                let mut kept_units = [0usize; 2];
                for (lens, img) in [&mut l, &mut r].into_iter().enumerate() {
                    let camera = if lens == 0 { &rig.left } else { &rig.right };
                    let lens_t_wm = if lens == 0 { truth } else { rl_t_ll * truth };
                    let px = |p: &Point3<f64>| {
                        let q = camera.project(&lens_t_wm.transform_point(p)).unwrap();
                        Vector2::new(q.x, q.y)
                    };
                    let facing = |p: &Point3<f64>| {
                        super::facing_cosine(&lens_t_wm, *p) > config.min_facing_cosine
                    };
                    let centre = px(&Point3::origin());
                    let corners: Vec<Vector2<f64>> = corner_positions()
                        .iter()
                        .filter(|c| facing(c))
                        .map(&px)
                        .collect();
                    let row = (corners[corners.len() - 1] - corners[0]).normalize();
                    *img = hide_half_plane(img, centre, row);
                    kept_corners[lens] = corners
                        .iter()
                        .filter(|c| row.dot(&(*c - centre)) < -2.0)
                        .count();
                    kept_units[lens] = distinctive_centres()
                        .iter()
                        .filter(|c| facing(c) && row.dot(&(px(c) - centre)) < -2.0)
                        .count();
                }
                // What the issue calls half hidden: four or five corners and a unit left.
                for lens in 0..2 {
                    assert!(
                        (4..=6).contains(&kept_corners[lens]) && kept_units[lens] >= 1,
                        "frame {f}: {kept_corners:?} corners, {kept_units:?} units in view"
                    );
                }
                occluded_frames += 1;
                // A tracker meeting this frame first (no memory) for comparison.
                let mut fresh =
                    Tracker::new(rig.clone(), std::slice::from_ref(&design), config).unwrap();
                if fresh.track(&l, &r, &[]).unwrap()[0].status == TrackStatus::Tracked {
                    fresh_tracked += 1;
                }
            }
            let e = &tracker.track(&l, &r, &[]).unwrap()[0];
            if f < 4 {
                assert_eq!(e.status, TrackStatus::Tracked, "clear frame {f}: {e:?}");
                continue;
            }
            if let Some(p) = e.ll_t_wm {
                let (dp, dr) = error(&p, &truth);
                assert!(
                    dp < 0.15e-3 && dr < 1f64.to_radians(),
                    "frame {f}: {:.3} mm, {:.2}°",
                    dp * 1e3,
                    dr.to_degrees()
                );
                tracked += 1;
            }
        }
        eprintln!(
            "half hidden: followed {tracked}/{occluded_frames}, a fresh search {fresh_tracked}/{occluded_frames}"
        );
        assert!(
            tracked as f64 >= 0.95 * occluded_frames as f64,
            "followed {tracked} of {occluded_frames} half-hidden frames"
        );
    }

    #[test]
    fn two_markers_crossing_in_the_image_are_never_swapped() {
        // 3 and 4 share their cycled unit: only the distinctive units tell them apart. One
        // passes 10 mm in front of the other, across the image.
        let rig = StereoRig::default_endoscope();
        let catalog = Catalog::committed().unwrap();
        let designs = [catalog.marker(3).unwrap(), catalog.marker(4).unwrap()];
        let mut tracker = Tracker::new(rig.clone(), &designs, TrackerConfig::default()).unwrap();
        let frames = 48;
        let (mut tracked, mut occluded) = ([0usize; 2], [0usize; 2]);
        for f in 0..frames {
            let s = f as f64 / (frames - 1) as f64;
            let near = placement(0.058, 85f64.to_radians(), 0.3, [-0.012 + 0.024 * s, 0.0005]);
            let far = placement(0.068, 80f64.to_radians(), 1.9, [0.012 - 0.024 * s, -0.0005]);
            let truths = [near, far];
            let [l, r] = stereo(&rig, &[(near, 3), (far, 4)]);
            let out = tracker.track(&l, &r, &[]).unwrap();
            for (k, e) in out.iter().enumerate() {
                match e.ll_t_wm {
                    Some(p) => {
                        let own = error(&p, &truths[k]);
                        let other = error(&p, &truths[1 - k]);
                        assert!(
                            own.0 < 0.3e-3 && own.0 < other.0,
                            "frame {f}: marker {} reported {:.2} mm from itself, {:.2} mm from the other",
                            e.id,
                            own.0 * 1e3,
                            other.0 * 1e3
                        );
                        tracked[k] += 1;
                    }
                    None if e.loss == Some(LossReason::Occluded) => occluded[k] += 1,
                    None => {}
                }
            }
        }
        eprintln!("crossing: tracked {tracked:?}, occluded {occluded:?} of {frames} frames");
        // The near one is never hidden; the far one is tracked or said to be occluded in
        // most frames.
        assert_eq!(tracked[0], frames, "the near marker");
        assert!(
            tracked[1] + occluded[1] >= frames * 9 / 10,
            "the far marker: {tracked:?} {occluded:?}"
        );
    }
}
