//! Both lenses' readings of one marker → the points of eq. (3) and the fitted `ll_T_wm`
//! (paper §III.C): a confident lens starts the pose, each lens's points are gathered at their
//! projections (a lens that found nothing itself still contributes), a Cauchy-weighted fit is
//! followed by outlier removal and a plain refit, and a pose is reported only when the fit
//! pins it down.

use super::distinctive::Identified;
use super::facing::facing_cosine;
use super::stereo_refine::{self, LensObservations, Observation, refine_pose};
use super::subpixel;
use super::{IndexedPixel, LossReason, MarkerEstimate, TrackStatus, Tracker};
use ctwin_assets::geometry::{corner_positions, distinctive_centres};
use ctwin_geometry::Pose;
use ctwin_geometry::grey::GreyImage;
use nalgebra::{Point2, Vector2};

/// Fewest points of a lens whose residuals' common shift is set apart from their scatter:
/// with three, four of their six numbers are left to show a misfit.
const SHIFT_MIN_POINTS: usize = 3;

/// RMS reprojection error (px, per lens) above which a fit's worst point is dropped and the
/// pose refitted: clean frames fit to 0.05–0.3 px, and one corner off by a pixel or two lifts
/// a lens of eight to 0.4–0.5 px while moving the pose by 0.2–0.3 mm.
pub const CONSISTENT_RMS_PX: f64 = 0.35;

/// What the edge polish may move a pose beyond three of its corner fit's deviations (m, rad).
/// The corner fit's deviations count its noise, not its bias: at 120 mm the polish rightly
/// moves a pose by up to ~0.5 mm (depth) where the fit's position deviation says 0.05 mm,
/// while a polish that turned a near marker 2.6° from its corners (once in 6364 frames of the
/// full cube, every edge reading right) is caught by the turn.
pub const POLISH_MARGIN: [f64; 2] = [0.5e-3, 0.003];

/// Corner spacing (px) below which a marker counts as small in the image: its elements' own
/// cell junctions lie 2–3 px from a corner, and the saddles lean towards them (at 120 mm a
/// corner is ~10 px from the next; 20 px is ~60 mm with the default endoscope).
pub const FAR_CORNER_SPACING_PX: f64 = 20.0;

/// Radius (m) of the body around another marker that hides what lies behind it: the marker
/// sleeve and a little more (its edge, blur).
const OCCLUDER_RADIUS: f64 = 1.1 * ctwin_assets::geometry::RADIUS;
/// How far along its axis (m) another marker's body hides things beyond the sleeve's ends
/// (the wrist and the stem carry on at about its radius).
const OCCLUDER_OVERHANG: f64 = 3e-3;

/// Whether the line of sight from the lens to `lens_p` passes through the body around the
/// marker at `lens_t_other` before it gets there: a cylinder of [`OCCLUDER_RADIUS`] about
/// that marker's axis, [`OCCLUDER_OVERHANG`] longer than the sleeve at both ends.
pub(super) fn hidden_by(lens_p: &nalgebra::Point3<f64>, lens_t_other: &Pose) -> bool {
    use ctwin_assets::geometry::{Z_MAX, Z_MIN};
    let other_t_lens = lens_t_other.inverse();
    let o = other_t_lens.translation;
    let d = other_t_lens.transform_point(lens_p).coords - o;
    // Parameters s ∈ (0, 1) along the ray o + s d; 1 is the point itself.
    let (mut lo, mut hi) = (0.0f64, 1.0f64 - 1e-6);
    // Inside the infinite cylinder: a s² + b s + c ≤ 0.
    let a = d.x * d.x + d.y * d.y;
    let b = 2.0 * (o.x * d.x + o.y * d.y);
    let c = o.x * o.x + o.y * o.y - OCCLUDER_RADIUS * OCCLUDER_RADIUS;
    if a < 1e-18 {
        if c > 0.0 {
            return false;
        }
    } else {
        let disc = b * b - 4.0 * a * c;
        if disc <= 0.0 {
            return false;
        }
        let root = disc.sqrt();
        lo = lo.max((-b - root) / (2.0 * a));
        hi = hi.min((-b + root) / (2.0 * a));
    }
    // Between the body's end planes.
    let (z0, z1) = (Z_MIN - OCCLUDER_OVERHANG, Z_MAX + OCCLUDER_OVERHANG);
    if d.z.abs() < 1e-15 {
        if o.z < z0 || o.z > z1 {
            return false;
        }
    } else {
        let (s0, s1) = ((z0 - o.z) / d.z, (z1 - o.z) / d.z);
        lo = lo.max(s0.min(s1));
        hi = hi.min(s0.max(s1));
    }
    lo < hi
}

/// A marker point a lens should see: its `{wm}` corner index (none for a pattern centre),
/// the point, its projection and the size of its cells there (px).
pub(super) struct VisiblePoint {
    pub(super) corner: Option<usize>,
    wm_p: nalgebra::Point3<f64>,
    pixel: Point2<f64>,
    cell: f64,
}

/// One fit and the points it kept, per lens.
pub(super) struct Fitted {
    pub(super) fit: stereo_refine::Refined,
    pub(super) observations: [Vec<Observation>; 2],
}

impl Fitted {
    /// Points kept (more is better), then the lower worst-lens RMS.
    fn support(&self) -> (usize, std::cmp::Reverse<u64>) {
        let worst = self
            .fit
            .rms_px
            .iter()
            .filter(|r| !r.is_nan())
            .fold(0.0f64, |m, r| m.max(*r));
        (
            self.observations[0].len() + self.observations[1].len(),
            std::cmp::Reverse((worst * 1e6) as u64),
        )
    }
}

impl Tracker {
    /// Every corner and pattern centre that lens `lens` should see under `lens_t_wm`: facing
    /// it, inside its image and resolved (cells of 1.5 px for corners, 3 px for pattern
    /// centres), not behind another marker of `ll_occluders` (their `ll_T_wm`), with its `{wm}`
    /// corner index, its point, its projection and its cell (px).
    pub(super) fn visible_points(
        &self,
        lens: usize,
        lens_t_wm: &Pose,
        ll_occluders: &[Pose],
    ) -> Vec<VisiblePoint> {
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
        let lens_t_occluders: Vec<Pose> = ll_occluders
            .iter()
            .map(|o| self.lens_t_ll(lens) * *o)
            .collect();
        let mut out = Vec::new();
        for (corner, wm_p, angle) in points {
            if facing_cosine(lens_t_wm, wm_p) < self.config.min_facing_cosine {
                continue;
            }
            let lens_p = lens_t_wm.transform_point(&wm_p);
            if lens_t_occluders.iter().any(|o| hidden_by(&lens_p, o)) {
                continue;
            }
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
            out.push(VisiblePoint {
                corner,
                wm_p,
                pixel: px,
                cell,
            });
        }
        out
    }

    /// The observations of one lens under `lens_t_wm`: every point it should see
    /// ([`visible_points`](Self::visible_points)) at its own ray-search position when `own`
    /// has it, else at the saddle refined from its projection.
    pub(super) fn gather(
        &self,
        image: &GreyImage,
        lens: usize,
        lens_t_wm: &Pose,
        own: Option<&[IndexedPixel]>,
        ll_occluders: &[Pose],
    ) -> Vec<Observation> {
        let mut out = Vec::new();
        for VisiblePoint {
            corner,
            wm_p,
            pixel: px,
            cell,
        } in self.visible_points(lens, lens_t_wm, ll_occluders)
        {
            let own_px = corner.and_then(|i| own?.iter().find(|(j, _)| *j == i).map(|p| p.1));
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
    pub(super) fn lens_views<'a>(
        &'a self,
        observations: &'a [Vec<Observation>; 2],
    ) -> Vec<LensObservations<'a>> {
        (0..2)
            .map(|l| LensObservations {
                camera: self.camera(l),
                lens_t_ll: self.lens_t_ll(l),
                points: &observations[l],
            })
            .collect()
    }

    /// Whether the observations fit `ll_t_wm` within the RMS gate in both lenses: a lens with
    /// [`SHIFT_MIN_POINTS`] points or more on its scatter about its residuals' mean (the mean
    /// within `max_lens_shift_px`), a lens with fewer on its plain RMS (too few points to tell
    /// a shift from a misfit). `max_lens_shift_px = 0` judges the plain RMS everywhere.
    pub(super) fn within_rms_gate(
        &self,
        observations: &[Vec<Observation>; 2],
        ll_t_wm: &Pose,
    ) -> bool {
        self.rms_within_gate(observations, ll_t_wm).is_some()
    }

    /// Each lens's RMS reprojection error (px, `NaN` for a lens without points) at `ll_t_wm`
    /// when the observations pass [`within_rms_gate`](Self::within_rms_gate), else `None`:
    /// one pass over the residuals serves both the gate and the figure reported.
    pub(super) fn rms_within_gate(
        &self,
        observations: &[Vec<Observation>; 2],
        ll_t_wm: &Pose,
    ) -> Option<[f64; 2]> {
        let lenses = self.residuals(observations, ll_t_wm)?;
        let c = &self.config;
        let passes = lenses.iter().flatten().all(|l| {
            if c.max_lens_shift_px > 0.0 && l.points >= SHIFT_MIN_POINTS {
                l.scatter <= c.max_rms_px && l.shift <= c.max_lens_shift_px
            } else {
                l.rms <= c.max_rms_px
            }
        });
        passes.then(|| stereo_refine::rms_of(&lenses))
    }

    /// Each lens's RMS reprojection error (px, `NaN` for a lens without points) at `ll_t_wm`,
    /// gate or no gate.
    pub(super) fn rms_of(
        &self,
        observations: &[Vec<Observation>; 2],
        ll_t_wm: &Pose,
    ) -> Option<[f64; 2]> {
        Some(stereo_refine::rms_of(
            &self.residuals(observations, ll_t_wm)?,
        ))
    }

    /// Each lens's residuals at `ll_t_wm` (`None` for a lens without points); `None` when a
    /// point does not project.
    fn residuals(
        &self,
        observations: &[Vec<Observation>; 2],
        ll_t_wm: &Pose,
    ) -> Option<[Option<stereo_refine::LensResiduals>; 2]> {
        stereo_refine::residuals_per_lens(&self.lens_views(observations), ll_t_wm)
    }

    /// Whether a marker at `ll_t_wm` is small in the left image: its corners less than
    /// [`FAR_CORNER_SPACING_PX`] apart.
    pub(super) fn far(&self, ll_t_wm: &Pose) -> bool {
        let spacing = ctwin_assets::geometry::ELEMENT * self.rig.left.intrinsics.fx
            / ll_t_wm.translation.z.max(1e-6);
        spacing < FAR_CORNER_SPACING_PX
    }

    /// `lens_T_ll`: identity for the left lens, `rl_T_ll` for the right.
    pub(super) fn lens_t_ll(&self, lens: usize) -> Pose {
        if lens == 0 {
            Pose::identity()
        } else {
            self.rig.ll_t_rl.inverse()
        }
    }

    /// Both lenses' readings of marker `k` → one refined `ll_T_wm`. `ll_occluders` are the
    /// other markers' poses this frame (fitted or predicted): points behind them are not
    /// looked for.
    pub(super) fn fuse(
        &self,
        k: usize,
        pair: &[Option<Identified>; 2],
        images: [&GreyImage; 2],
        furthest: LossReason,
        ll_occluders: &[Pose],
    ) -> MarkerEstimate {
        let confident = confident_lenses(pair);
        if confident.is_empty() {
            return if pair.iter().any(|r| r.is_some()) {
                self.not_tracked(k, TrackStatus::Ambiguous, LossReason::Ambiguous)
            } else {
                self.not_tracked(k, TrackStatus::Lost, furthest)
            };
        }
        // Each confident lens's reading starts a fit; the one the most points support wins (a
        // lens that misread the roll by a corner spacing starts a fit its own row alone
        // supports, while the other lens's start gathers both lenses' points).
        let mut best: Option<Result<Fitted, LossReason>> = None;
        for &first in &confident {
            let fitted = self.fit_from(first, pair, images, ll_occluders);
            let better = match (&best, &fitted) {
                (None, _) => true,
                (Some(Err(_)), Ok(_)) => true,
                (Some(Ok(b)), Ok(f)) => f.support() > b.support(),
                _ => false,
            };
            if better {
                best = Some(fitted);
            }
        }
        match best.expect("one confident lens at least") {
            Ok(f) => self.judge(k, f, images, ll_occluders, true),
            Err(reason) => self.not_tracked(k, TrackStatus::Lost, reason),
        }
    }

    /// Marker `k` not reported as tracked, and why.
    pub(super) fn not_tracked(
        &self,
        k: usize,
        status: TrackStatus,
        reason: LossReason,
    ) -> MarkerEstimate {
        MarkerEstimate {
            id: self.templates[k].id,
            status,
            ll_t_wm: None,
            rms_px: [f64::NAN; 2],
            points: [0, 0],
            corners: [0, 0],
            std: [f64::NAN; 2],
            loss: Some(reason),
            measured_px: [Vec::new(), Vec::new()],
        }
    }

    /// The fit of eq. (3) started from lens `first`'s reading ([`fit_at`](Self::fit_at)).
    fn fit_from(
        &self,
        first: usize,
        pair: &[Option<Identified>; 2],
        images: [&GreyImage; 2],
        ll_occluders: &[Pose],
    ) -> Result<Fitted, LossReason> {
        let reading = pair[first].as_ref().expect("confident");
        let start = self.lens_t_ll(first).inverse() * reading.lens_t_wm;
        // A lens whose own reading disagrees with the start (by more than half a corner
        // spacing in roll or 3 mm) is a misreading: its points come from projection instead.
        let own: [Option<&[IndexedPixel]>; 2] = std::array::from_fn(|lens| {
            let r = pair[lens].as_ref()?;
            let own = self.lens_t_ll(lens).inverse() * r.lens_t_wm;
            let agrees = (own.translation - start.translation).norm() < 3e-3
                && ctwin_geometry::pose::angle_error(&own.rotation, &start.rotation).norm()
                    < 0.5 * ctwin_assets::geometry::BETA;
            agrees.then_some(r.corners.as_slice())
        });
        self.fit_at(&start, own, images, ll_occluders)
    }

    /// The fit of eq. (3) from `start` (`ll_T_wm`): both lenses' points gathered at its
    /// projections (at `own`'s ray-search positions where a lens has them), a robust fit,
    /// outliers dropped, a plain refit, then the points that disagree most dropped while a
    /// lens's RMS is over the gate.
    pub(super) fn fit_at(
        &self,
        start: &Pose,
        own: [Option<&[IndexedPixel]>; 2],
        images: [&GreyImage; 2],
        ll_occluders: &[Pose],
    ) -> Result<Fitted, LossReason> {
        let start = *start;
        // Both lenses' points where `ll_t_wm` projects them.
        let gather_at = |ll_t_wm: &Pose| -> [Vec<Observation>; 2] {
            std::array::from_fn(|lens| {
                self.gather(
                    images[lens],
                    lens,
                    &(self.lens_t_ll(lens) * *ll_t_wm),
                    own[lens],
                    ll_occluders,
                )
            })
        };
        let mut observations = gather_at(&start);
        // One more association round from the stereo fit: its projections are better than the
        // start's, most of all in the lens that saw nothing by itself.
        if let Ok(f) = refine_pose(&self.lens_views(&observations), &start) {
            observations = gather_at(&f.ll_t_wm);
        }
        let mut best = self.clean_fit(observations, &start)?;
        // Once more from the cleaned fit, kept when it is supported by more points: a start
        // off by a pixel gathers a part of the row, and the fit of that part, one end of the
        // row short, is off by a little in the direction that makes that end miss again.
        let again = gather_at(&best.fit.ll_t_wm);
        if again[0].len() + again[1].len() > best.observations[0].len() + best.observations[1].len()
        {
            let from = best.fit.ll_t_wm;
            if let Ok(refit) = self.clean_fit(again, &from)
                && refit.support() > best.support()
            {
                best = refit;
            }
        }
        Ok(best)
    }

    /// The fit of eq. (3) to `observations` from `start`: a robust fit, outliers dropped, a
    /// plain refit, then the points that disagree most dropped while a lens's RMS is over the
    /// gate.
    fn clean_fit(
        &self,
        mut observations: [Vec<Observation>; 2],
        start: &Pose,
    ) -> Result<Fitted, LossReason> {
        let start = *start;
        // Robust fit (Cauchy, 0.3 px), then the points beyond three robust deviations (0.5 px
        // at least, `outlier_px` at most) are dropped and the pose refitted plainly.
        let robust = {
            let lenses = self.lens_views(&observations);
            stereo_refine::refine_pose_robust(&lenses, &start, 0.3)
        };
        let Ok((robust_fit, errors)) = robust else {
            return Err(LossReason::FitFailed);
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
        let lenses = self.lens_views(&observations);
        let Ok(mut f) = refine_pose(&lenses, &robust_fit.ll_t_wm) else {
            return Err(LossReason::FitFailed);
        };
        // Consistency: while a lens's RMS is over [`CONSISTENT_RMS_PX`], the one point that
        // disagrees most with the rest goes and the pose is refitted (a corner the saddle
        // refinement pulled onto a neighbouring edge, say), up to a quarter of the points;
        // the gates then judge what remains.
        let total = observations[0].len() + observations[1].len();
        for _ in 0..total / 4 {
            if f.rms_px
                .iter()
                .all(|r| r.is_nan() || *r <= CONSISTENT_RMS_PX)
            {
                break;
            }
            let lenses = self.lens_views(&observations);
            let Some(errors) = stereo_refine::reprojection_errors(&lenses, &f.ll_t_wm) else {
                break;
            };
            let Some((worst, _)) = errors.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1))
            else {
                break;
            };
            let n_left = observations[0].len();
            if worst < n_left {
                observations[0].remove(worst);
            } else {
                observations[1].remove(worst - n_left);
            }
            let lenses = self.lens_views(&observations);
            match refine_pose(&lenses, &f.ll_t_wm) {
                Ok(refit) => f = refit,
                Err(_) => return Err(LossReason::FitFailed),
            }
        }
        Ok(Fitted {
            fit: f,
            observations,
        })
    }
}

/// The lenses whose identity stands: each one that read the marker with the margin of
/// [`IDENTITY_MARGIN`](super::distinctive::IDENTITY_MARGIN) on at least
/// [`UNITS_TO_STAND_ALONE`](super::distinctive::UNITS_TO_STAND_ALONE) units, or on fewer where
/// the other lens read the same marker too; or, where neither did alone, both when both read it as their best and their margins add up
/// to it. The sum is the margin of the two lenses' correlations summed: any rival reading
/// scored at most each lens's runner-up, so the marker leads every rival by at least the sum.
fn confident_lenses(pair: &[Option<Identified>; 2]) -> Vec<usize> {
    let alone: Vec<usize> = (0..2)
        .filter(|&l| {
            pair[l].as_ref().is_some_and(|r| {
                !r.ambiguous
                    && (r.units_seen >= super::distinctive::UNITS_TO_STAND_ALONE
                        || pair[1 - l].is_some())
            })
        })
        .collect();
    if !alone.is_empty() {
        return alone;
    }
    match pair {
        [Some(l), Some(r)] if l.margin + r.margin >= super::distinctive::IDENTITY_MARGIN => {
            vec![0, 1]
        }
        _ => Vec::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reading(ambiguous: bool, margin: f64) -> Identified {
        Identified {
            marker: 0,
            lens_t_wm: Pose::identity(),
            corners: Vec::new(),
            score: 1.0,
            units_seen: super::super::distinctive::UNITS_TO_STAND_ALONE,
            ambiguous,
            margin,
        }
    }

    #[test]
    fn a_reading_on_one_unit_stands_only_beside_the_other_lenss_reading() {
        let m = super::super::distinctive::IDENTITY_MARGIN;
        let one_unit = Identified {
            units_seen: 1,
            ..reading(false, 2.0 * m)
        };
        assert!(confident_lenses(&[Some(one_unit.clone()), None]).is_empty());
        assert!(confident_lenses(&[None, Some(one_unit.clone())]).is_empty());
        assert_eq!(
            confident_lenses(&[None, Some(reading(false, 2.0 * m))]),
            [1]
        );
        // Beside the other lens's reading of the same marker, even a doubtful one, it stands.
        assert_eq!(
            confident_lenses(&[Some(one_unit.clone()), Some(reading(true, 0.1 * m))]),
            [0]
        );
        assert_eq!(
            confident_lenses(&[Some(one_unit.clone()), Some(one_unit)]),
            [0, 1]
        );
    }

    #[test]
    fn two_lenses_short_of_the_margin_alone_stand_together_when_their_margins_add_up_to_it() {
        let m = super::super::distinctive::IDENTITY_MARGIN;
        let both = |a: Identified, b: Identified| confident_lenses(&[Some(a), Some(b)]);
        assert_eq!(both(reading(true, 0.6 * m), reading(true, 0.5 * m)), [0, 1]);
        assert!(both(reading(true, 0.4 * m), reading(true, 0.5 * m)).is_empty());
        // A lens sure alone stands alone: the doubtful one's start is not tried.
        assert_eq!(both(reading(true, 0.9 * m), reading(false, 2.0 * m)), [1]);
        // One lens short of the margin, the other without a reading: nothing stands.
        assert!(confident_lenses(&[Some(reading(true, 0.9 * m)), None]).is_empty());
    }
}
