//! Levenberg–Marquardt over the recorded runs, Jacobians by forward differences of the
//! Cosserat model (each perturbed solve warm-started from the unperturbed one, so it takes a
//! Newton step or two), the perturbations spread over the machine's cores. Then the
//! parameters' covariance `s² (JᵀJ)⁻¹`, their correlations, and which of them the data pins
//! down.

use crate::error::IdentifyError;
use crate::model::{PARAMETERS, Prediction, Problem, si_value};
use nalgebra::{DMatrix, DVector};

/// Settings of a fit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FitOptions {
    /// Most Levenberg–Marquardt iterations (50).
    pub max_iterations: usize,
    /// Converged when an accepted step lowers the cost by less than this fraction (1e-7)...
    pub relative_tolerance: f64,
    /// ...or moves no parameter by more than this many of its scales (1e-3).
    pub step_tolerance: f64,
    /// Which parameters are estimated (the rest stay at their start); all by default.
    pub free: [bool; PARAMETERS.len()],
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            max_iterations: 50,
            relative_tolerance: 1e-7,
            step_tolerance: 1e-3,
            free: [true; PARAMETERS.len()],
        }
    }
}

/// A parameter's standard deviation counts as "identified" below this many of its
/// [`Parameter::scale`](crate::model::Parameter::scale)s.
pub const RESOLUTION_OVER_SCALE: f64 = 1.0;

/// |correlation| above which two parameters are reported as not separated.
pub const CORRELATION_LIMIT: f64 = 0.95;

/// A converged fit.
#[derive(Clone, Debug)]
pub struct Fit {
    /// The estimate (internal coordinates).
    pub x: DVector<f64>,
    /// Standard deviation of each internal coordinate (unestimated ones 0; ones the data say
    /// nothing about about [`PRIOR_SCALES`] of their scales).
    pub std: Vec<f64>,
    /// The factor the covariance was inflated by for residuals correlated from frame to
    /// frame (1 for independent ones).
    pub inflation: f64,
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
            crate::model::Coordinate::Log => v * self.std[k],
            _ => self.std[k],
        };
        (v, s)
    }
}

/// `(1 + ρ)/(1 − ρ)` for the mean lag-1 autocorrelation ρ (clamped to [0, 0.98]) of the six
/// residual components along each run's compared frames.
fn autocorrelation_inflation(problem: &Problem, r: &DVector<f64>) -> f64 {
    let (mut num, mut den) = (0.0, 0.0);
    let mut row = 0;
    for run in &problem.runs {
        let n = run.frames.len();
        for c in 0..6 {
            let values: Vec<f64> = (0..n).map(|f| r[row + 6 * f + c]).collect();
            let mean = values.iter().sum::<f64>() / n.max(1) as f64;
            for f in 0..n {
                let d = values[f] - mean;
                den += d * d;
                if f + 1 < n {
                    num += d * (values[f + 1] - mean);
                }
            }
        }
        row += 6 * n;
    }
    let rho = if den > 0.0 {
        (num / den).clamp(0.0, 0.98)
    } else {
        0.0
    };
    (1.0 + rho) / (1.0 - rho)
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
        (p / n).sqrt() * crate::model::SIGMA.0,
        (a / n).sqrt() * crate::model::SIGMA.1,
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

/// Width of the weak prior that holds every parameter near its start, in its scales: 20
/// scales (a factor e for a stiffness, 0.1 on a gain, 5.7° on an offset, 1 mm of feed
/// backlash, 2.3° / 4 mm of registration). Where the data say something it is negligible
/// (an identified parameter's deviation is under one scale); where they say nothing it keeps
/// the fit from sliding along a flat valley to absurd values, and the deviation then reads
/// about 20 scales: "not identified".
pub const PRIOR_SCALES: f64 = 20.0;

/// Fit `problem` from `x0`.
pub fn fit(
    problem: &Problem,
    x0: &DVector<f64>,
    options: &FitOptions,
) -> Result<Fit, IdentifyError> {
    let free: Vec<usize> = (0..PARAMETERS.len()).filter(|&k| options.free[k]).collect();
    let nf = free.len();
    let m = 6 * problem.frames();
    if m <= nf {
        return Err(IdentifyError::Unobservable(format!(
            "{} compared frames give {m} residuals for {nf} unknowns",
            problem.frames(),
        )));
    }
    let scale = DVector::from_iterator(PARAMETERS.len(), PARAMETERS.iter().map(|p| p.scale));
    // The prior's residuals: the free parameters' distance from the start, in prior widths.
    let prior = |x: &DVector<f64>| -> DVector<f64> {
        DVector::from_iterator(
            nf,
            free.iter()
                .map(|&k| (x[k] - x0[k]) / (scale[k] * PRIOR_SCALES)),
        )
    };
    let trace = std::env::var_os("CTWIN_FIT_TRACE").is_some();
    let mut x = x0.clone();
    let (mut r, mut prediction) = evaluate(problem, &x, None).ok_or_else(|| {
        IdentifyError::Model(
            "the starting plant cannot be solved at the recorded configurations".into(),
        )
    })?;
    let cost0 = r.norm_squared();
    let rms_start = rms_of(&r);
    let mut cost = cost0;
    let mut lambda = 1e-3;
    let mut converged = false;
    let mut iterations = 0;
    let prior_information = 1.0 / (PRIOR_SCALES * PRIOR_SCALES);
    let mut jac = jacobian(problem, &x, &r, &prediction, &free)?;
    while iterations < options.max_iterations {
        iterations += 1;
        let jf = jac.select_columns(&free);
        let mut a = jf.transpose() * &jf;
        let p = prior(&x);
        let mut g = jf.transpose() * &r;
        for i in 0..nf {
            a[(i, i)] += prior_information;
            g[i] += p[i] / PRIOR_SCALES;
        }
        let mut accepted = false;
        while lambda < 1e10 {
            let mut damped = a.clone();
            for i in 0..nf {
                damped[(i, i)] += lambda * a[(i, i)];
            }
            let Some(step) = damped.cholesky().map(|c| c.solve(&(-&g))) else {
                lambda *= 10.0;
                continue;
            };
            let mut trial = x.clone();
            for (i, &k) in free.iter().enumerate() {
                trial[k] += step[i] * scale[k];
            }
            let total =
                |r: &DVector<f64>, x: &DVector<f64>| r.norm_squared() + prior(x).norm_squared();
            let before = total(&r, &x);
            match evaluate(problem, &trial, Some(&prediction)) {
                Some((rt, pt)) if total(&rt, &trial) < before => {
                    let after = total(&rt, &trial);
                    let decrease = (before - after) / before.max(f64::MIN_POSITIVE);
                    if trace {
                        eprintln!(
                            "identify: iteration {iterations}: cost {after:.6e} (−{decrease:.2e}), λ {lambda:.1e}, largest step {:.2e} scales ({})",
                            step.amax(),
                            PARAMETERS[free[step.iamax()]].name
                        );
                    }
                    x = trial;
                    r = rt;
                    prediction = pt;
                    cost = r.norm_squared();
                    lambda = (lambda / 3.0).max(1e-9);
                    accepted = true;
                    if decrease < options.relative_tolerance || step.amax() < options.step_tolerance
                    {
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
    // Covariance in scaled coordinates: the inverse of the data's information — JᵀJ over
    // s² (the residual variance) times the inflation for correlated residuals — plus the
    // prior's. Tracker errors change slowly with the pose, so neighbouring compared frames
    // are not independent: the inflation is the AR(1) factor (1 + ρ)/(1 − ρ) of the
    // residuals' mean lag-1 autocorrelation ρ (the variance of a mean of correlated samples).
    let jf = jac.select_columns(&free);
    let s2 = cost / (m - nf) as f64;
    let inflation = autocorrelation_inflation(problem, &r);
    let mut information = jf.transpose() * &jf / (s2 * inflation);
    for i in 0..nf {
        information[(i, i)] += prior_information;
    }
    let cov = information.cholesky().map(|c| c.inverse()).ok_or_else(|| {
        IdentifyError::Model("the information matrix is not positive definite".into())
    })?;
    let n = PARAMETERS.len();
    let mut std = vec![0.0; n];
    let mut correlation = DMatrix::zeros(n, n);
    for (i, &k) in free.iter().enumerate() {
        std[k] = cov[(i, i)].max(0.0).sqrt() * scale[k];
        for (jj, &l) in free.iter().enumerate() {
            let d = (cov[(i, i)] * cov[(jj, jj)]).sqrt();
            correlation[(k, l)] = if d > 0.0 { cov[(i, jj)] / d } else { 0.0 };
        }
    }
    Ok(Fit {
        x,
        std,
        inflation,
        correlation,
        cost: (cost0, cost),
        rms: rms_of(&r),
        rms_start,
        iterations,
        frames: problem.frames(),
    })
}
