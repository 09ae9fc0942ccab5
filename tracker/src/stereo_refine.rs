//! Levenberg–Marquardt refinement of `ll_T_wm` over the reprojection errors of every observed
//! corner and pattern centre in both lenses, through the full camera model (eq. 3, squared).
//!
//! Written here rather than taken from the `levenberg-marquardt` crate: that crate builds on a
//! second nalgebra (0.34) and needs its default features forced on for f64; six parameters
//! and a few dozen residuals need forty lines.

use super::image_bias::BiasScores;
use ctwin_geometry::Pose;
use ctwin_geometry::camera::CameraModel;
use ctwin_geometry::pose::exp_so3;
use nalgebra::{Matrix6, Point2, Point3, SMatrix, Vector2, Vector3, Vector6};

/// One observation: a point of the marker in `{wm}` (m) seen at `pixel` by a lens.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Observation {
    /// The point in `{wm}`.
    pub wm_p: Point3<f64>,
    /// Where it was measured (px).
    pub pixel: Point2<f64>,
}

/// A lens and what it saw: `lens_t_ll` maps `{ll}` into the lens (identity for the left).
pub struct LensObservations<'a> {
    /// The lens's camera model.
    pub camera: &'a CameraModel,
    /// `lens_T_ll`.
    pub lens_t_ll: Pose,
    /// Observations.
    pub points: &'a [Observation],
}

/// The refined pose and its fit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Refined {
    /// `ll_T_wm`.
    pub ll_t_wm: Pose,
    /// RMS reprojection error per lens (px), `NaN` for a lens without observations.
    pub rms_px: [f64; 2],
    /// Iterations used.
    pub iterations: usize,
    /// Standard deviation of the position (m, the root of the covariance's translation trace)
    /// and of the orientation (rad), from `σ² (JᵀJ)⁻¹` with σ the residual RMS per coordinate
    /// (at least 0.05 px), and each lens's shared error field
    /// ([`image_bias`](super::image_bias)): how well the points pin the pose down.
    pub std: [f64; 2],
}

pub use crate::error::RefineError;

/// Weighted residuals (√w · reprojection error, x and y per point, lenses in order); `false`
/// when a point does not project.
fn residuals(
    lenses: &[LensObservations],
    ll_t_wm: &Pose,
    weights: &[f64],
    out: &mut Vec<f64>,
) -> bool {
    out.clear();
    let mut k = 0;
    for lens in lenses {
        let lens_t_wm = lens.lens_t_ll * *ll_t_wm;
        for o in lens.points {
            let w = weights.get(k).map_or(1.0, |w| w.sqrt());
            k += 1;
            match lens.camera.project(&lens_t_wm.transform_point(&o.wm_p)) {
                Ok(px) => {
                    out.push(w * (px.x - o.pixel.x));
                    out.push(w * (px.y - o.pixel.y));
                }
                Err(_) => return false,
            }
        }
    }
    true
}

/// Reprojection error (px) of every observation, lenses in order.
pub fn reprojection_errors(lenses: &[LensObservations], ll_t_wm: &Pose) -> Option<Vec<f64>> {
    let mut r = Vec::new();
    residuals(lenses, ll_t_wm, &[], &mut r).then(|| r.chunks(2).map(|c| c[0].hypot(c[1])).collect())
}

/// Iteratively reweighted refinement with the Cauchy weight `1 / (1 + (e / scale)²)` of each
/// point's reprojection error `e` (px): a few wrong corners cannot drag the pose. Returns the
/// fit (its RMS is the plain, unweighted one) and the final errors.
pub fn refine_pose_robust(
    lenses: &[LensObservations],
    start: &Pose,
    scale: f64,
) -> Result<(Refined, Vec<f64>), RefineError> {
    let mut weights: Vec<f64> = Vec::new();
    let mut pose = *start;
    let mut fit = None;
    for _ in 0..4 {
        let f = refine_weighted(lenses, &pose, &weights)?;
        pose = f.ll_t_wm;
        let errors = reprojection_errors(lenses, &pose).ok_or(RefineError::Diverged)?;
        weights = errors
            .iter()
            .map(|e| 1.0 / (1.0 + (e / scale).powi(2)))
            .collect();
        fit = Some((f, errors));
    }
    fit.ok_or(RefineError::Diverged)
}

/// Perturb a pose on the left by `δ = (ω, v)` (rotation vector, translation; m and rad).
pub(super) fn perturbed(pose: &Pose, delta: &Vector6<f64>) -> Pose {
    let r = exp_so3(&Vector3::new(delta[0], delta[1], delta[2]));
    Pose::new(
        r * pose.rotation,
        r * pose.translation + Vector3::new(delta[3], delta[4], delta[5]),
    )
}

/// Minimise the summed squared reprojection error from `start`.
pub fn refine_pose(lenses: &[LensObservations], start: &Pose) -> Result<Refined, RefineError> {
    refine_weighted(lenses, start, &[])
}

/// As [`refine_pose`] with a weight per observation (lenses in order; empty: all 1).
fn refine_weighted(
    lenses: &[LensObservations],
    start: &Pose,
    weights: &[f64],
) -> Result<Refined, RefineError> {
    let n: usize = lenses.iter().map(|l| l.points.len()).sum();
    if 2 * n < 8 {
        return Err(RefineError::TooFewObservations(n));
    }
    let mut pose = *start;
    let mut r = Vec::with_capacity(2 * n);
    if !residuals(lenses, &pose, weights, &mut r) {
        return Err(RefineError::Diverged);
    }
    let mut cost: f64 = r.iter().map(|v| v * v).sum();
    let mut lambda = 1e-3;
    let mut iterations = 0;
    let mut rp = Vec::with_capacity(2 * n);
    let mut jac: Vec<SMatrix<f64, 1, 6>> = vec![SMatrix::zeros(); 2 * n];
    // Steps: 1e-7 rad and 1e-7 m (central differences).
    let h = 1e-7;
    for it in 0..50 {
        iterations = it + 1;
        for k in 0..6 {
            let mut d = Vector6::zeros();
            d[k] = h;
            let mut rm = Vec::with_capacity(2 * n);
            if !residuals(lenses, &perturbed(&pose, &d), weights, &mut rp)
                || !residuals(lenses, &perturbed(&pose, &(-d)), weights, &mut rm)
            {
                return Err(RefineError::Diverged);
            }
            for i in 0..2 * n {
                jac[i][k] = (rp[i] - rm[i]) / (2.0 * h);
            }
        }
        let mut jtj = Matrix6::zeros();
        let mut jtr = Vector6::zeros();
        for (row, &ri) in jac.iter().zip(&r) {
            jtj += row.transpose() * row;
            jtr += row.transpose() * ri;
        }
        let mut improved = false;
        for _ in 0..10 {
            let mut a = jtj;
            for k in 0..6 {
                a[(k, k)] += lambda * jtj[(k, k)].max(1e-9);
            }
            let Some(step) = a.cholesky().map(|c| c.solve(&(-jtr))) else {
                lambda *= 10.0;
                continue;
            };
            let candidate = perturbed(&pose, &step);
            if residuals(lenses, &candidate, weights, &mut rp) {
                let c: f64 = rp.iter().map(|v| v * v).sum();
                if c <= cost {
                    let gain = cost - c;
                    pose = candidate;
                    std::mem::swap(&mut r, &mut rp);
                    cost = c;
                    lambda = (lambda * 0.3).max(1e-9);
                    improved = true;
                    if step.norm() < 1e-10 || gain <= 1e-12 * cost.max(1e-12) {
                        return finish(lenses, pose, iterations);
                    }
                    break;
                }
            }
            lambda *= 10.0;
        }
        if !improved {
            // No step lowers the cost: a minimum to working precision.
            return finish(lenses, pose, iterations);
        }
    }
    finish(lenses, pose, iterations)
}

fn finish(
    lenses: &[LensObservations],
    pose: Pose,
    iterations: usize,
) -> Result<Refined, RefineError> {
    if !pose.is_finite() {
        return Err(RefineError::Diverged);
    }
    let rms = rms_per_lens(lenses, &pose).ok_or(RefineError::Diverged)?;
    Ok(Refined {
        ll_t_wm: pose,
        rms_px: rms,
        iterations,
        std: pose_std(lenses, &pose)?,
    })
}

/// RMS reprojection error (px) of each of the first two lenses' points at `ll_t_wm`, `NaN`
/// for a lens without points; `None` when a point does not project.
pub(super) fn rms_per_lens(lenses: &[LensObservations], ll_t_wm: &Pose) -> Option<[f64; 2]> {
    residuals_per_lens(lenses, ll_t_wm).map(|lenses| rms_of(&lenses))
}

/// The RMS of each lens in `lenses`, `NaN` for a lens without points.
pub(super) fn rms_of(lenses: &[Option<LensResiduals>; 2]) -> [f64; 2] {
    lenses.map(|l| l.map_or(f64::NAN, |l| l.rms))
}

/// How one lens's observations sit around a pose (px): their RMS reprojection error, the
/// mean of their residuals (one shift common to them all) and their RMS about that mean.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct LensResiduals {
    /// Observations of the lens.
    pub points: usize,
    /// RMS reprojection error.
    pub rms: f64,
    /// Length of the residuals' mean: a calibration whose lenses' rows disagree leaves each
    /// lens one such shift that no pose explains.
    pub shift: f64,
    /// RMS of the residuals about their mean, over the points less one (the mean used one
    /// point's worth of them); 0 for a single point.
    pub scatter: f64,
}

/// [`LensResiduals`] of each lens at `ll_t_wm` (`None` for a lens without observations);
/// `None` when a point does not project.
pub(super) fn residuals_per_lens(
    lenses: &[LensObservations],
    ll_t_wm: &Pose,
) -> Option<[Option<LensResiduals>; 2]> {
    let mut out = [None; 2];
    let mut r = Vec::new();
    for (k, lens) in lenses.iter().enumerate().take(2) {
        if lens.points.is_empty() {
            continue;
        }
        if !residuals(std::slice::from_ref(lens), ll_t_wm, &[], &mut r) {
            return None;
        }
        let n = lens.points.len() as f64;
        let mean = r
            .chunks(2)
            .fold([0.0; 2], |m, c| [m[0] + c[0], m[1] + c[1]]);
        let mean = [mean[0] / n, mean[1] / n];
        let squares = r.iter().map(|v| v * v).sum::<f64>() / n;
        let shift_sq = mean[0] * mean[0] + mean[1] * mean[1];
        out[k] = Some(LensResiduals {
            points: lens.points.len(),
            rms: squares.sqrt(),
            shift: shift_sq.sqrt(),
            scatter: if n > 1.0 {
                ((squares - shift_sq).max(0.0) * n / (n - 1.0)).sqrt()
            } else {
                0.0
            },
        });
    }
    Some(out)
}

/// Standard deviations of position and orientation at `pose` (see [`Refined::std`]).
fn pose_std(lenses: &[LensObservations], pose: &Pose) -> Result<[f64; 2], RefineError> {
    let mut r0 = Vec::new();
    if !residuals(lenses, pose, &[], &mut r0) {
        return Err(RefineError::Diverged);
    }
    let m = r0.len();
    let h = 1e-7;
    let mut jtj = Matrix6::zeros();
    let (mut rp, mut rm) = (Vec::new(), Vec::new());
    let mut columns = vec![[0.0; 6]; m];
    for k in 0..6 {
        let mut d = Vector6::zeros();
        d[k] = h;
        if !residuals(lenses, &perturbed(pose, &d), &[], &mut rp)
            || !residuals(lenses, &perturbed(pose, &(-d)), &[], &mut rm)
        {
            return Err(RefineError::Diverged);
        }
        for i in 0..m {
            columns[i][k] = (rp[i] - rm[i]) / (2.0 * h);
        }
    }
    // Rows run lens by lens, x then y per point (at most two lenses: a stereo fit).
    let pixels: Vec<Vec<Vector2<f64>>> = lenses
        .iter()
        .map(|l| l.points.iter().map(|o| o.pixel.coords).collect())
        .collect();
    let none: &[Vector2<f64>] = &[];
    let lens_pixels = |l: usize| pixels.get(l).map_or(none, |p| p.as_slice());
    let mut bias = BiasScores::new([lens_pixels(0), lens_pixels(1)]);
    let mut i = 0;
    for (l, lens) in lenses.iter().enumerate().take(2) {
        for o in lens.points {
            for axis in 0..2 {
                let row = SMatrix::<f64, 1, 6>::from_row_slice(&columns[i]);
                let response = if axis == 0 {
                    Vector2::x()
                } else {
                    Vector2::y()
                };
                bias.add(l, o.pixel.coords, response, &row);
                i += 1;
            }
        }
    }
    for c in &columns {
        let row = SMatrix::<f64, 1, 6>::from_row_slice(c);
        jtj += row.transpose() * row;
    }
    let dof = (m as f64 - 6.0).max(1.0);
    let sigma2 = (r0.iter().map(|v| v * v).sum::<f64>() / dof).max(0.05 * 0.05);
    let Some(inv) = jtj.try_inverse() else {
        return Ok([f64::INFINITY; 2]);
    };
    Ok(std_of(pose, &bias.covariance(&inv, sigma2)))
}

/// Standard deviations of position and orientation (root traces, m and rad) of a pose whose
/// left perturbation `δ = (ω, v)` has covariance `cov`.
pub(super) fn std_of(pose: &Pose, cov: &Matrix6<f64>) -> [f64; 2] {
    // δ = (ω, v) on the left: ll_T_wm ← exp(δ) ll_T_wm, so the translation's variance is that
    // of v plus the lever of ω about the lens origin; the plain v block is what moves the
    // marker origin once ω is fixed, and ω is small. Both are reported as root traces.
    let t = pose.translation;
    let skew = nalgebra::Matrix3::new(0.0, -t.z, t.y, t.z, 0.0, -t.x, -t.y, t.x, 0.0);
    // Origin displacement = v + ω × t = v − [t]× ω.
    let mut a = nalgebra::SMatrix::<f64, 3, 6>::zeros();
    a.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-skew));
    a.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&nalgebra::Matrix3::identity());
    let pos = a * cov * a.transpose();
    let rot = cov.fixed_view::<3, 3>(0, 0);
    [pos.trace().max(0.0).sqrt(), rot.trace().max(0.0).sqrt()]
}

#[cfg(test)]
mod tests {
    use super::*;
    use ctwin_geometry::camera::StereoRig;

    #[test]
    fn converges_from_a_perturbed_start_on_exact_stereo_data() {
        let rig = StereoRig::default_endoscope();
        let truth = Pose::from_rpy(1.2, 0.3, -0.5, Vector3::new(0.003, 0.002, 0.07));
        let rl_t_ll = rig.ll_t_rl.inverse();
        let pts: Vec<Point3<f64>> = (0..10)
            .map(|i| {
                let a = 0.3 * i as f64;
                Point3::new(
                    0.004 * a.cos(),
                    0.004 * a.sin(),
                    if i % 3 == 0 { 0.0026 } else { 0.0 },
                )
            })
            .collect();
        let obs = |cam: &CameraModel, lens_t_ll: Pose| -> Vec<Observation> {
            pts.iter()
                .map(|p| Observation {
                    wm_p: *p,
                    pixel: cam
                        .project(&(lens_t_ll * truth).transform_point(p))
                        .unwrap(),
                })
                .collect()
        };
        let left = obs(&rig.left, Pose::identity());
        let right = obs(&rig.right, rl_t_ll);
        let lenses = [
            LensObservations {
                camera: &rig.left,
                lens_t_ll: Pose::identity(),
                points: &left,
            },
            LensObservations {
                camera: &rig.right,
                lens_t_ll: rl_t_ll,
                points: &right,
            },
        ];
        let start = perturbed(
            &truth,
            &Vector6::new(0.05, -0.03, 0.04, 0.001, -0.002, 0.004),
        );
        let fit = refine_pose(&lenses, &start).unwrap();
        assert!((fit.ll_t_wm.translation - truth.translation).norm() < 1e-9);
        assert!(
            ctwin_geometry::pose::angle_error(&fit.ll_t_wm.rotation, &truth.rotation).norm() < 1e-8
        );
        assert!(fit.rms_px[0] < 1e-6 && fit.rms_px[1] < 1e-6);
        assert!(matches!(
            refine_pose(
                &lenses[..1]
                    .iter()
                    .map(|l| LensObservations {
                        camera: l.camera,
                        lens_t_ll: l.lens_t_ll,
                        points: &l.points[..3]
                    })
                    .collect::<Vec<_>>(),
                &start
            ),
            Err(RefineError::TooFewObservations(3))
        ));
    }
}
