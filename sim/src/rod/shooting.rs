//! Static equilibrium of a [`Chain`] by shooting: guess the base wrench `[n(0), m(0)]`,
//! integrate out to the free end, and drive the end-wrench mismatch to zero with Newton's
//! method.
//!
//! The Jacobian comes from the variational equations, carried by integrating the same RK4
//! map in [`Dual6`] numbers: exact for the discretised residual, so Newton converges
//! quadratically. A warm start reuses the previous solution and its inverse Jacobian,
//! updated by Broyden's method (plain `f64` integrations only), until the steps stop
//! contracting fast. When a cold Newton fails, the
//! loads are applied in increments (continuation) before an error is returned.

use super::chain::{Chain, Element};
use super::dual::{Dual6, Real};
use super::ode;
use super::options::SolverOptions;
use super::plan::{Plan, Step, plan};
use super::shape_record::Recorder;
use crate::SimError;
use ctwin_geometry::Pose;
use nalgebra::{Matrix6, Vector3, Vector6};
use serde::{Deserialize, Serialize};

/// The solved shape.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Solution {
    /// Internal force at the base, `n(0)`: the force the chain exerts on its clamp (N, world).
    pub base_force: Vector3<f64>,
    /// Internal moment at the base, `m(0)`, about the base point (N m, world).
    pub base_moment: Vector3<f64>,
    /// Newton (and chord) iterations used.
    pub iterations: usize,
    /// Integrations in dual numbers (each one a residual with its Jacobian, ~7× the cost of
    /// a plain integration); a good warm start needs none.
    pub jacobian_evaluations: usize,
    /// Final end-wrench mismatch, scaled (dimensionless; see [`SolverOptions::tolerance`]).
    pub residual: f64,
    /// World pose of the distal end of every element.
    pub element_ends: Vec<Pose>,
    /// World poses along every element: each RK4 node of a rod, both ends of a rigid body.
    pub samples: Vec<Vec<Pose>>,
    /// Arc length within its element of every sample (m; 0 and the offset length for a rigid
    /// body).
    pub sample_arc_lengths: Vec<Vec<f64>>,
}

impl Solution {
    /// Pose of the free end.
    pub fn tip(&self) -> Pose {
        *self
            .element_ends
            .last()
            .expect("a chain has at least one element")
    }
}

/// What a warm start keeps between solves.
#[derive(Clone, Debug, PartialEq)]
pub struct WarmStart {
    x: Vector6<f64>,
    jacobian_inverse: Option<Matrix6<f64>>,
}

/// Integrate from the base with base wrench `x` and loads scaled by `load_scale`; return the
/// end-wrench mismatch (scaled), or `None` if the state stopped being finite.
fn integrate<T: Real>(
    plan: &Plan,
    x: [T; 6],
    load_scale: f64,
    rec: &mut Recorder,
) -> Option<[T; 6]> {
    let mut y = [T::constant(0.0); 18];
    let b = &plan.base;
    let rb = b.rotation.matrix();
    for i in 0..3 {
        y[ode::P + i] = T::constant(b.translation[i]);
        for j in 0..3 {
            y[ode::R + 3 * i + j] = T::constant(rb[(i, j)]);
        }
        // x is dimensionless: the base wrench in units of the problem's force and moment scales.
        y[ode::N + i] = x[i].scale(plan.force_scale);
        y[ode::M + i] = x[3 + i].scale(plan.moment_scale);
    }
    rec.start(y.map(|v| v.value()));
    for step in &plan.steps {
        match step {
            Step::Rod {
                nodes,
                frames,
                f,
                h,
                steps,
            } => {
                // Inside the piece the rotation block holds Q, with R = Q E(s); at its start
                // E = I so Q = R.
                let f = f.map(|v| v * load_scale);
                for k in 0..*steps {
                    y = ode::rk4_step(
                        &y,
                        *h,
                        &f,
                        [&nodes[2 * k], &nodes[2 * k + 1], &nodes[2 * k + 2]],
                    );
                    let mut shown = y.map(|v| v.value());
                    ode::rotate_block(&mut shown, &frames[k + 1]);
                    rec.push(shown, *h);
                }
                ode::rotate_block(&mut y, &frames[*steps]);
            }
            Step::PointLoad { force, moment } => {
                for i in 0..3 {
                    y[ode::N + i] = y[ode::N + i] - T::constant(force[i] * load_scale);
                    y[ode::M + i] = y[ode::M + i] - T::constant(moment[i] * load_scale);
                }
                rec.replace_last(y.map(|v| v.value()));
            }
            Step::Rigid {
                offset,
                weight,
                centre_of_mass,
            } => {
                let r = |i: usize, j: usize| y[ode::R + 3 * i + j];
                let rotate = |v: &Vector3<f64>| {
                    [0, 1, 2].map(|i| r(i, 0).scale(v.x) + r(i, 1).scale(v.y) + r(i, 2).scale(v.z))
                };
                let arm_b = rotate(&offset.translation); // p_B − p_A
                let arm_c = rotate(centre_of_mass); // p_C − p_A
                let w = weight * load_scale;
                let ro = offset.rotation.matrix();
                let mut next = y;
                for i in 0..3 {
                    next[ode::P + i] = y[ode::P + i] + arm_b[i];
                    for j in 0..3 {
                        next[ode::R + 3 * i + j] = r(i, 0).scale(ro[(0, j)])
                            + r(i, 1).scale(ro[(1, j)])
                            + r(i, 2).scale(ro[(2, j)]);
                    }
                    next[ode::N + i] = y[ode::N + i] - T::constant(w[i]);
                }
                // m_B = m_A − (p_B − p_A) × n_B − (p_C − p_A) × W.
                let nb = [next[ode::N], next[ode::N + 1], next[ode::N + 2]];
                let cross_b = [
                    arm_b[1] * nb[2] - arm_b[2] * nb[1],
                    arm_b[2] * nb[0] - arm_b[0] * nb[2],
                    arm_b[0] * nb[1] - arm_b[1] * nb[0],
                ];
                let cross_c = [
                    arm_c[1].scale(w[2]) - arm_c[2].scale(w[1]),
                    arm_c[2].scale(w[0]) - arm_c[0].scale(w[2]),
                    arm_c[0].scale(w[1]) - arm_c[1].scale(w[0]),
                ];
                for i in 0..3 {
                    next[ode::M + i] = y[ode::M + i] - cross_b[i] - cross_c[i];
                }
                y = next;
                rec.push(y.map(|v| v.value()), offset.translation.norm());
            }
            Step::EndOfElement => rec.end_element(),
        }
        if !y.iter().all(|v| v.value().is_finite()) {
            return None;
        }
    }
    let mut r = [T::constant(0.0); 6];
    for i in 0..3 {
        r[i] =
            (y[ode::N + i] - T::constant(plan.tip[i] * load_scale)).scale(1.0 / plan.force_scale);
        r[3 + i] = (y[ode::M + i] - T::constant(plan.tip[3 + i] * load_scale))
            .scale(1.0 / plan.moment_scale);
    }
    Some(r)
}

fn residual(
    plan: &Plan,
    x: &Vector6<f64>,
    load_scale: f64,
    rec: &mut Recorder,
) -> Option<Vector6<f64>> {
    integrate::<f64>(plan, (*x).into(), load_scale, rec).map(Vector6::from)
}

fn residual_and_jacobian(
    plan: &Plan,
    x: &Vector6<f64>,
    load_scale: f64,
    rec: &mut Recorder,
) -> Option<(Vector6<f64>, Matrix6<f64>)> {
    let seeded: [Dual6; 6] = std::array::from_fn(|k| Dual6::variable(x[k], k));
    let r = integrate(plan, seeded, load_scale, rec)?;
    let mut j = Matrix6::zeros();
    let mut value = Vector6::zeros();
    for i in 0..6 {
        value[i] = r[i].v;
        for k in 0..6 {
            j[(i, k)] = r[i].d[k];
        }
    }
    Some((value, j))
}

/// Work done by a solve, and the recordings of the last integrations.
#[derive(Default)]
struct Workspace {
    iterations: usize,
    jacobians: usize,
    /// Holds the shape of the iterate whose residual was evaluated last at the accepted x.
    current: Recorder,
    /// Scratch for trial steps.
    trial: Recorder,
}

/// Full Newton with backtracking from `x`; returns the converged x and the inverse Jacobian at
/// the last full evaluation, or the last residual norm on failure. On success
/// `work.current` holds the converged shape.
fn newton(
    plan: &Plan,
    mut x: Vector6<f64>,
    load_scale: f64,
    options: &SolverOptions,
    work: &mut Workspace,
) -> Result<(Vector6<f64>, Option<Matrix6<f64>>), f64> {
    let mut last_norm = f64::INFINITY;
    let mut inverse = None;
    for _ in 0..=options.max_iterations {
        work.jacobians += 1;
        let Some((r, j)) = residual_and_jacobian(plan, &x, load_scale, &mut work.current) else {
            return Err(last_norm);
        };
        let norm = r.amax();
        last_norm = norm;
        if norm <= options.tolerance {
            return Ok((x, inverse));
        }
        work.iterations += 1;
        let Some(j_inv) = j.try_inverse() else {
            return Err(norm);
        };
        inverse = Some(j_inv);
        let dx = -(j_inv * r);
        let mut alpha = 1.0;
        let mut accepted = false;
        for _ in 0..12 {
            let trial = x + dx * alpha;
            if let Some(rt) = residual(plan, &trial, load_scale, &mut work.trial)
                && rt.amax() < norm
            {
                x = trial;
                accepted = true;
                break;
            }
            alpha *= 0.5;
        }
        if !accepted {
            return Err(norm);
        }
    }
    Err(last_norm)
}

/// Equilibrium of the chain at the unloaded shape: a cheap first guess of the base wrench.
fn unloaded_guess(chain: &Chain, plan: &Plan, rec: &mut Recorder) -> Vector6<f64> {
    let _ = integrate::<f64>(plan, [0.0; 6], 0.0, rec);
    let (ends, samples, _) = rec.finish();
    let origin = plan.base.translation;
    let mut moment = chain.tip_load.moment;
    if let Some(end) = ends.last() {
        moment += (end.translation - origin).cross(&chain.tip_load.force);
    }
    for (element, samples) in chain.elements.iter().zip(&samples) {
        match element {
            Element::Rod(rod) => {
                let w = chain.gravity
                    * (rod.mass_per_length * rod.length / samples.len().max(1) as f64);
                for p in samples {
                    moment += (p.translation - origin).cross(&w);
                }
                for load in &rod.point_loads {
                    let k = ((load.s / rod.length) * (samples.len() - 1) as f64).round() as usize;
                    moment += (samples[k].translation - origin).cross(&load.wrench.force)
                        + load.wrench.moment;
                }
            }
            Element::Rigid(body) => {
                let at = samples[0].transform_point(&nalgebra::Point3::from(body.centre_of_mass));
                moment += (at.coords - origin).cross(&(chain.gravity * body.mass));
            }
        }
    }
    let f = chain.total_force();
    Vector6::new(
        f.x / plan.force_scale,
        f.y / plan.force_scale,
        f.z / plan.force_scale,
        moment.x / plan.moment_scale,
        moment.y / plan.moment_scale,
        moment.z / plan.moment_scale,
    )
}

/// Solve the chain's static equilibrium; `warm` (from the previous solve of a nearby problem)
/// speeds it up. Returns the solution and the warm start for the next solve.
pub fn solve(
    chain: &Chain,
    options: &SolverOptions,
    warm: Option<&WarmStart>,
) -> Result<(Solution, WarmStart), SimError> {
    chain.validate()?;
    if !(options.max_step > 0.0 && options.max_turn > 0.0 && options.tolerance > 0.0) {
        return Err(SimError::InvalidInput(
            "solver step, turn and tolerance must be positive".into(),
        ));
    }
    let plan = plan(chain, options)?;
    let mut work = Workspace::default();
    let mut found = warm.and_then(|w| warm_solve(&plan, w, options, &mut work));
    let mut last = f64::NAN;
    if found.is_none() {
        match cold_solve(chain, &plan, options, &mut work) {
            Ok(v) => found = Some(v),
            Err(norm) => last = norm,
        }
    }
    let Some((x, jacobian_inverse)) = found else {
        return Err(SimError::NotConverged {
            iterations: work.iterations,
            residual: last,
        });
    };
    // `work.current` holds the integration at exactly x.
    let r = residual_of_record(&plan, &work.current);
    let (element_ends, samples, sample_arc_lengths) = work.current.finish();
    let solution = Solution {
        base_force: Vector3::new(x[0], x[1], x[2]) * plan.force_scale,
        base_moment: Vector3::new(x[3], x[4], x[5]) * plan.moment_scale,
        iterations: work.iterations,
        jacobian_evaluations: work.jacobians,
        residual: r,
        element_ends,
        samples,
        sample_arc_lengths,
    };
    Ok((
        solution,
        WarmStart {
            x,
            jacobian_inverse,
        },
    ))
}

/// A converged shot: the scaled base wrench and, when known, the inverse Jacobian there.
type Shot = (Vector6<f64>, Option<Matrix6<f64>>);

/// Warm start: quasi-Newton steps from the previous solution, with its inverse Jacobian kept
/// current by Broyden's ("good") update while they contract fast, then Newton from where they
/// stopped.
fn warm_solve(
    plan: &Plan,
    w: &WarmStart,
    options: &SolverOptions,
    work: &mut Workspace,
) -> Option<Shot> {
    let mut found: Option<Shot> = None;
    let mut x = w.x;
    if let (Some(mut h), Some(mut r)) = (
        w.jacobian_inverse,
        residual(plan, &w.x, 1.0, &mut work.current),
    ) {
        for _ in 0..8 {
            if r.amax() <= options.tolerance {
                found = Some((x, Some(h)));
                break;
            }
            let dx = -(h * r);
            let trial = x + dx;
            work.iterations += 1;
            match residual(plan, &trial, 1.0, &mut work.trial) {
                Some(rt) if rt.amax() < 0.5 * r.amax() => {
                    let dr = rt - r;
                    let h_dr = h * dr;
                    let denominator = dx.dot(&h_dr);
                    if denominator.abs() > 1e-300 {
                        h += (dx - h_dr) * (dx.transpose() * h) / denominator;
                    }
                    x = trial;
                    r = rt;
                    std::mem::swap(&mut work.current, &mut work.trial);
                }
                _ => break,
            }
        }
        if found.is_none() && r.amax() <= options.tolerance {
            found = Some((x, Some(h)));
        }
    }
    if found.is_none() {
        found = newton(plan, x, 1.0, options, work).ok();
    }
    found
}

/// A cold solve: Newton from the unloaded guess, else load continuation (the loads applied in
/// 16 increments); the last residual norm when both fail.
fn cold_solve(
    chain: &Chain,
    plan: &Plan,
    options: &SolverOptions,
    work: &mut Workspace,
) -> Result<Shot, f64> {
    let guess = unloaded_guess(chain, plan, &mut work.trial);
    let mut last = match newton(plan, guess, 1.0, options, work) {
        Ok(v) => return Ok(v),
        Err(norm) => norm,
    };
    // Continuation: apply the loads in increments.
    let stages = 16;
    let mut x = Vector6::zeros();
    for k in 1..=stages {
        match newton(plan, x, k as f64 / stages as f64, options, work) {
            Ok((xk, j)) => {
                x = xk;
                if k == stages {
                    return Ok((xk, j));
                }
            }
            Err(norm) => {
                last = norm;
                break;
            }
        }
    }
    Err(last)
}

/// The scaled end-wrench mismatch of a recorded integration at full load.
fn residual_of_record(plan: &Plan, rec: &Recorder) -> f64 {
    let y = rec
        .nodes
        .last()
        .expect("an integration records its base at least");
    (0..6)
        .map(|i| {
            let (value, scale) = if i < 3 {
                (y[ode::N + i], plan.force_scale)
            } else {
                (y[ode::M + i - 3], plan.moment_scale)
            };
            ((value - plan.tip[i]) / scale).abs()
        })
        .fold(0.0, f64::max)
}
