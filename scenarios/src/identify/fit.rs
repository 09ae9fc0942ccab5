//! Levenberg–Marquardt over the recorded runs, Jacobians by forward differences of the
//! Cosserat model (each perturbed solve warm-started from the unperturbed one, so it takes a
//! Newton step or two), the perturbations spread over the machine's cores. Then the
//! parameters' covariance `s² (JᵀJ)⁻¹`, their correlations, and which of them the data pins
//! down.

use super::IdentifyError;
use super::model::{PARAMETERS, Prediction, Problem, si_value};
use nalgebra::{DMatrix, DVector};

/// Settings of a fit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FitOptions {
    /// Most Levenberg–Marquardt iterations (25).
    pub max_iterations: usize,
    /// Converged when an accepted step lowers the cost by less than this fraction (1e-7).
    pub relative_tolerance: f64,
    /// Which parameters are estimated (the rest stay at their start); all by default.
    pub free: [bool; PARAMETERS.len()],
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            max_iterations: 25,
            relative_tolerance: 1e-7,
            free: [true; PARAMETERS.len()],
        }
    }
}

/// A parameter's standard deviation counts as "identified" below this many of its
/// [`Parameter::scale`](super::model::Parameter::scale)s.
pub const RESOLUTION_OVER_SCALE: f64 = 1.0;

/// |correlation| above which two parameters are reported as not separated.
pub const CORRELATION_LIMIT: f64 = 0.95;

/// A converged fit.
#[derive(Clone, Debug)]
pub struct Fit {
    /// The estimate (internal coordinates).
    pub x: DVector<f64>,
    /// Standard deviation of each internal coordinate (`NaN`-free: unestimated ones are 0,
    /// unobservable ones infinite).
    pub std: Vec<f64>,
    /// Correlations between the estimated parameters (row-major, full size; 0 off the free set).
    pub correlation: DMatrix<f64>,
    /// Weighted residual sum of squares at the start and at the end.
    pub cost: (f64, f64),
    /// Residual RMS at the end: position (m) and angle (rad).
    pub rms: (f64, f64),
    /// Residual RMS at the start.
    pub rms_start: (f64, f64),
    /// Iterations run.
    pub iterations: usize,
    /// Compared frames.
    pub frames: usize,
}

impl Fit {
    /// Whether parameter `k` was estimated and its uncertainty is under its resolution.
    pub fn identified(&self, k: usize) -> bool {
        self.std[k] > 0.0 && self.std[k] < RESOLUTION_OVER_SCALE * PARAMETERS[k].scale
    }

    /// The pairs of estimated parameters the data does not separate (|ρ| > the limit).
    pub fn confounded(&self) -> Vec<(usize, usize, f64)> {
        let n = PARAMETERS.len();
        let mut out = Vec::new();
        for i in 0..n {
            for j in i + 1..n {
                let r = self.correlation[(i, j)];
                if r.abs() > CORRELATION_LIMIT {
                    out.push((i, j, r));
                }
            }
        }
        out
    }

    /// Parameter `k` in SI units, and its standard deviation in SI units (first order).
    pub fn si(&self, k: usize) -> (f64, f64) {
        let v = si_value(k, self.x[k]);
        let s = match PARAMETERS[k].coordinate {
            super::model::Coordinate::Log => v * self.std[k],
            _ => self.std[k],
        };
        (v, s)
    }
}

fn rms_of(r: &DVector<f64>) -> (f64, f64) {
    let rows = r.len() / 6;
    if rows == 0 {
        return (0.0, 0.0);
    }
    let (mut p, mut a) = (0.0, 0.0);
    for f in 0..rows {
        p += r.fixed_rows::<3>(6 * f).norm_squared();
        a += r.fixed_rows::<3>(6 * f + 3).norm_squared();
    }
    let n = rows as f64;
    (
        (p / n).sqrt() * super::model::SIGMA.0,
        (a / n).sqrt() * super::model::SIGMA.1,
    )
}

/// Residuals at `x`, or `None` where the model cannot be solved there (a trial step too far).
fn evaluate(
    problem: &Problem,
    x: &DVector<f64>,
    warm: Option<&Prediction>,
) -> Option<(DVector<f64>, Prediction)> {
    let prediction = problem.predict(x, warm).ok()?;
    let r = problem.residuals(x, &prediction);
    r.iter().all(|v| v.is_finite()).then_some((r, prediction))
}

/// The Jacobian of the residuals in scaled coordinates (column `k` per `scale_k` of
/// parameter `k`), forward differences, the free columns shared among the cores.
fn jacobian(
    problem: &Problem,
    x: &DVector<f64>,
    r: &DVector<f64>,
    prediction: &Prediction,
    free: &[usize],
) -> Result<DMatrix<f64>, IdentifyError> {
    const STEP: f64 = 0.1; // of a parameter's scale
    let n = PARAMETERS.len();
    let mut j = DMatrix::zeros(r.len(), n);
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(free.len().max(1));
    let columns: Vec<Result<(usize, DVector<f64>), IdentifyError>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads)
            .map(|t| {
                s.spawn(move || {
                    free.iter()
                        .skip(t)
                        .step_by(threads)
                        .map(|&k| {
                            let h = STEP * PARAMETERS[k].scale;
                            let mut xk = x.clone();
                            xk[k] += h;
                            let pk = problem.predict(&xk, Some(prediction))?;
                            let rk = problem.residuals(&xk, &pk);
                            Ok((k, (rk - r) / STEP))
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().expect("a Jacobian thread panicked"))
            .collect()
    });
    for c in columns {
        let (k, col) = c?;
        if col.iter().any(|v| !v.is_finite()) {
            return Err(IdentifyError::Model(format!(
                "the model's derivative in {} is not finite",
                PARAMETERS[k].name
            )));
        }
        j.set_column(k, &col);
    }
    let _ = n;
    Ok(j)
}

/// Fit `problem` from `x0`.
pub fn fit(
    problem: &Problem,
    x0: &DVector<f64>,
    options: &FitOptions,
) -> Result<Fit, IdentifyError> {
    let free: Vec<usize> = (0..PARAMETERS.len()).filter(|&k| options.free[k]).collect();
    let m = 6 * problem.frames();
    if m <= free.len() {
        return Err(IdentifyError::Unobservable(format!(
            "{} compared frames give {m} residuals for {} unknowns",
            problem.frames(),
            free.len()
        )));
    }
    let scale = DVector::from_iterator(PARAMETERS.len(), PARAMETERS.iter().map(|p| p.scale));
    let mut x = x0.clone();
    let (mut r, mut prediction) = evaluate(problem, &x, None).ok_or_else(|| {
        IdentifyError::Model("the starting plant cannot be solved at the recorded configurations".into())
    })?;
    let cost0 = r.norm_squared();
    let rms_start = rms_of(&r);
    let mut cost = cost0;
    let mut lambda = 1e-3;
    let mut converged = false;
    let mut iterations = 0;
    let mut jac = jacobian(problem, &x, &r, &prediction, &free)?;
    while iterations < options.max_iterations {
        iterations += 1;
        let jf = jac.select_columns(&free);
        let a = jf.transpose() * &jf;
        let g = jf.transpose() * &r;
        let mut accepted = false;
        while lambda < 1e10 {
            let mut damped = a.clone();
            for i in 0..free.len() {
                damped[(i, i)] += lambda * a[(i, i)].max(1e-9);
            }
            let Some(step) = damped.cholesky().map(|c| c.solve(&(-&g))) else {
                lambda *= 10.0;
                continue;
            };
            let mut trial = x.clone();
            for (i, &k) in free.iter().enumerate() {
                trial[k] += step[i] * scale[k];
            }
            match evaluate(problem, &trial, Some(&prediction)) {
                Some((rt, pt)) if rt.norm_squared() < cost => {
                    let new_cost = rt.norm_squared();
                    let decrease = (cost - new_cost) / cost.max(f64::MIN_POSITIVE);
                    x = trial;
                    r = rt;
                    prediction = pt;
                    cost = new_cost;
                    lambda = (lambda / 3.0).max(1e-9);
                    accepted = true;
                    if decrease < options.relative_tolerance {
                        converged = true;
                    }
                    break;
                }
                _ => lambda *= 4.0,
            }
        }
        if !accepted {
            // No step lowers the cost: a minimum to the model's resolution.
            converged = true;
        }
        jac = jacobian(problem, &x, &r, &prediction, &free)?;
        if converged {
            break;
        }
    }
    if !converged {
        return Err(IdentifyError::NotConverged {
            iterations,
            rms_mm: rms_of(&r).0 * 1e3,
            rms_deg: rms_of(&r).1.to_degrees(),
        });
    }
    // Covariance in scaled coordinates: s² (JᵀJ)⁻¹ over the free set, by SVD so that an
    // unobservable direction shows as an infinite deviation instead of a NaN.
    let jf = jac.select_columns(&free);
    let dof = (m - free.len()) as f64;
    let s2 = cost / dof;
    let svd = jf.clone().svd(false, true);
    let v_t = svd.v_t.as_ref().expect("asked for V");
    let sigma_max = svd.singular_values.max();
    let nf = free.len();
    let mut cov = DMatrix::zeros(nf, nf);
    let mut unobservable = vec![false; nf];
    for (i, &sv) in svd.singular_values.iter().enumerate() {
        let row = v_t.row(i);
        if sv > 1e-9 * sigma_max {
            cov += row.transpose() * row / (sv * sv);
        } else {
            for c in 0..nf {
                if row[c].abs() > 1e-3 {
                    unobservable[c] = true;
                }
            }
        }
    }
    cov *= s2;
    let n = PARAMETERS.len();
    let mut std = vec![0.0; n];
    let mut correlation = DMatrix::zeros(n, n);
    for (i, &k) in free.iter().enumerate() {
        std[k] = if unobservable[i] {
            f64::INFINITY
        } else {
            cov[(i, i)].max(0.0).sqrt() * scale[k]
        };
        for (jj, &l) in free.iter().enumerate() {
            let d = (cov[(i, i)] * cov[(jj, jj)]).sqrt();
            correlation[(k, l)] = if d > 0.0 && !unobservable[i] && !unobservable[jj] {
                cov[(i, jj)] / d
            } else {
                0.0
            };
        }
    }
    Ok(Fit {
        x,
        std,
        correlation,
        cost: (cost0, cost),
        rms: rms_of(&r),
        rms_start,
        iterations,
        frames: problem.frames(),
    })
}
