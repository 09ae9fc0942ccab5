//! The singularity-robust inverse of eq. (6) and an iterative inverse kinematics built on it.

use super::{Configuration, ManipulatorGeometry, forward_kinematics, jacobian};
use crate::error::KinematicsError;
use ctwin_geometry::pose::{Pose, angle_error};
use nalgebra::{Matrix6, Vector6};
use serde::{Deserialize, Serialize};

/// Settings of [`solve_ik`], with the paper's γ and ξ as defaults.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct IkOptions {
    /// Damping γ of eq. (6), applied to `J Jᵀ` in SI units (m, rad).
    pub gamma: f64,
    /// Threshold ξ on the smallest singular value below which eq. (6) damps.
    pub xi: f64,
    /// Iterations per start.
    pub max_iterations: usize,
    /// Position tolerance (m).
    pub position_tolerance: f64,
    /// Orientation tolerance, the norm of `dθ` (rad).
    pub orientation_tolerance: f64,
    /// Largest change of φ, θt or δt in one iteration (rad).
    pub max_step_angle: f64,
    /// Largest change of the feed in one iteration (m).
    pub max_step_feed: f64,
    /// Length ℓ that weighs one radian of orientation error against metres of position error:
    /// the IK applies eq. (6) to `diag(I/ℓ, I) J` so γ and ξ compare like with like, and
    /// judges progress and "closest" (for unreachable targets) by `|e_p|² + ℓ² |e_R|²` (m/rad).
    pub orientation_weight: f64,
    /// Further deterministic starts (a Halton sequence over the joint space) tried when the
    /// given start does not converge; 0 trusts the start alone.
    pub restarts: usize,
}

impl Default for IkOptions {
    /// γ = 1e-4, ξ = 1e-3 (paper), 100 iterations, 1e-9 m and 1e-8 rad tolerances, steps of at
    /// most 0.25 rad and 5 mm, 10 mm per radian, 24 restarts.
    fn default() -> Self {
        Self {
            gamma: 1e-4,
            xi: 1e-3,
            max_iterations: 100,
            position_tolerance: 1e-9,
            orientation_tolerance: 1e-8,
            max_step_angle: 0.25,
            max_step_feed: 5e-3,
            orientation_weight: 0.01,
            restarts: 24,
        }
    }
}

/// How an IK solve ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IkStatus {
    /// Within both tolerances.
    Converged,
    /// No start reached the target: the result is the closest pose found (in the weighted
    /// metric of [`IkOptions::orientation_weight`]), within the joint limits.
    Unreachable,
}

/// The result of [`solve_ik`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct IkSolution {
    /// The configuration found, within the joint limits, δ wrapped to (−π, π].
    pub configuration: Configuration,
    /// Its tip pose `tc_T_tip`.
    pub tc_t_tip: Pose,
    /// Converged or unreachable.
    pub status: IkStatus,
    /// Iterations used, over all starts.
    pub iterations: usize,
    /// Starts tried (1 when the given start converged).
    pub attempts: usize,
    /// Remaining position error `|p_t − p|` (m).
    pub position_error: f64,
    /// Remaining orientation error `|dθ(R_t, R)|` (rad).
    pub orientation_error: f64,
}

impl IkSolution {
    /// Whether the target was reached.
    pub fn converged(&self) -> bool {
        self.status == IkStatus::Converged
    }
}

/// The pose error of eq. (8) stacked as `[p_t − p_c; dθ(R_t, R_c)]` (m, rad).
pub fn pose_error(target: &Pose, current: &Pose) -> Vector6<f64> {
    let ep = target.translation - current.translation;
    let er = angle_error(&target.rotation, &current.rotation);
    Vector6::new(ep.x, ep.y, ep.z, er.x, er.y, er.z)
}

/// The singularity-robust inverse of eq. (6): `J⁻¹` when the smallest singular value
/// σ_min ≥ ξ, else `Jᵀ (J Jᵀ + γ I)⁻¹`. Returns the inverse and σ_min.
///
/// The paper takes σ_min as the smallest *non-zero* singular value; for a square `J` that is
/// exactly rank-deficient (a straight segment makes a δ column zero) `J⁻¹` does not exist, so
/// here σ_min is the smallest singular value, zero included, and such a `J` is damped.
pub fn singularity_robust_inverse(
    j: &Matrix6<f64>,
    gamma: f64,
    xi: f64,
) -> Result<(Matrix6<f64>, f64), KinematicsError> {
    let sigma = j.singular_values();
    let sigma_min = sigma.min();
    if !sigma_min.is_finite() {
        return Err(KinematicsError::NonFinite { what: "Jacobian" });
    }
    if sigma_min >= xi
        && let Some(inv) = j.try_inverse()
    {
        return Ok((inv, sigma_min));
    }
    let jjt = j * j.transpose() + Matrix6::identity() * gamma;
    let inv = jjt
        .cholesky()
        .map(|c| c.inverse())
        .ok_or(KinematicsError::SingularJacobian { sigma_min })?;
    Ok((j.transpose() * inv, sigma_min))
}

/// Iterative inverse kinematics to `target = tc_T_tip`, starting from `initial`.
///
/// Each iteration takes the step `Δψ = J⁺ e` of eq. (6) on the error of [`pose_error`], both
/// scaled by `W = diag(I/ℓ, I)` with ℓ = [`IkOptions::orientation_weight`], with
/// joints resting on a limit and pushed outward frozen, scaled to the step limits, and halved
/// until the weighted error decreases (so the error never grows). If the start does not reach
/// the target, [`IkOptions::restarts`] further deterministic starts are tried and the best
/// result is kept. Never returns NaN: bad input is an error, an unreachable target is a
/// solution with [`IkStatus::Unreachable`].
pub fn solve_ik(
    geometry: &ManipulatorGeometry,
    target: &Pose,
    initial: &Configuration,
    options: &IkOptions,
) -> Result<IkSolution, KinematicsError> {
    if !target.is_finite() {
        return Err(KinematicsError::NonFinite { what: "IK target" });
    }
    if !initial.is_finite() {
        return Err(KinematicsError::NonFinite {
            what: "IK initial configuration",
        });
    }
    geometry.validate()?;
    let mut best = descend(geometry, target, initial, options)?;
    let mut iterations = best.iterations;
    let mut attempts = 1;
    for k in 0..options.restarts {
        if best.converged() {
            break;
        }
        let start = halton_configuration(geometry, k + 1);
        let candidate = descend(geometry, target, &start, options)?;
        iterations += candidate.iterations;
        attempts += 1;
        if weighted_cost(&candidate, options) < weighted_cost(&best, options)
            || candidate.converged()
        {
            best = candidate;
        }
    }
    best.iterations = iterations;
    best.attempts = attempts;
    best.configuration = best.configuration.with_wrapped_directions();
    Ok(best)
}

fn weighted_cost(s: &IkSolution, options: &IkOptions) -> f64 {
    s.position_error.powi(2) + (options.orientation_weight * s.orientation_error).powi(2)
}

fn error_cost(e: &Vector6<f64>, options: &IkOptions) -> f64 {
    let w = options.orientation_weight;
    e.fixed_rows::<3>(0).norm_squared() + w * w * e.fixed_rows::<3>(3).norm_squared()
}

/// One damped-Newton descent from one start.
fn descend(
    geometry: &ManipulatorGeometry,
    target: &Pose,
    initial: &Configuration,
    options: &IkOptions,
) -> Result<IkSolution, KinematicsError> {
    let limits = &geometry.limits;
    let bounds = limits.bounds();
    let mut q = limits.clamp(initial);
    let mut tip = forward_kinematics(geometry, &q).tc_t_tip;
    let mut e = pose_error(target, &tip);
    let mut cost = error_cost(&e, options);
    let mut status = IkStatus::Unreachable;
    let mut iterations = 0;
    while iterations < options.max_iterations {
        if e.fixed_rows::<3>(0).norm() <= options.position_tolerance
            && e.fixed_rows::<3>(3).norm() <= options.orientation_tolerance
        {
            status = IkStatus::Converged;
            break;
        }
        iterations += 1;
        // Task scaling W = diag(I/ℓ, I): position in units of ℓ, so that γ and ξ weigh
        // position and orientation alike. With σ_min ≥ ξ the step J⁻¹e is unchanged by W.
        let mut j = jacobian(geometry, &q);
        j.fixed_rows_mut::<3>(0)
            .scale_mut(1.0 / options.orientation_weight);
        let mut e_w = e;
        e_w.fixed_rows_mut::<3>(0)
            .scale_mut(1.0 / options.orientation_weight);
        let psi = *q.as_vector();
        let mut step = Vector6::zeros();
        // Active set: freeze joints that rest on a limit and would be pushed through it.
        for _ in 0..6 {
            step = singularity_robust_inverse(&j, options.gamma, options.xi)?.0 * e_w;
            let mut frozen_any = false;
            for i in 0..6 {
                let at_low = psi[i] <= bounds[i][0] && step[i] < 0.0;
                let at_high = psi[i] >= bounds[i][1] && step[i] > 0.0;
                if (at_low || at_high) && j.column(i).norm() > 0.0 {
                    j.column_mut(i).fill(0.0);
                    frozen_any = true;
                }
            }
            if !frozen_any {
                break;
            }
        }
        let largest_angle = [0, 2, 3, 4, 5]
            .iter()
            .map(|&i| step[i].abs())
            .fold(0.0, f64::max);
        let scale = 1f64
            .min(options.max_step_angle / largest_angle.max(f64::MIN_POSITIVE))
            .min(options.max_step_feed / step[1].abs().max(f64::MIN_POSITIVE));
        step *= scale;
        // Backtracking: accept the first halving that lowers the weighted error.
        let mut alpha = 1.0;
        let mut accepted = false;
        for _ in 0..30 {
            let trial = limits.clamp(&Configuration::from_vector(psi + step * alpha));
            let trial_tip = forward_kinematics(geometry, &trial).tc_t_tip;
            let trial_e = pose_error(target, &trial_tip);
            let trial_cost = error_cost(&trial_e, options);
            if trial_cost < cost {
                q = trial;
                tip = trial_tip;
                e = trial_e;
                cost = trial_cost;
                accepted = true;
                break;
            }
            alpha *= 0.5;
        }
        if !accepted {
            // No descent direction within the limits: a local minimum of the error.
            break;
        }
    }
    if status != IkStatus::Converged
        && e.fixed_rows::<3>(0).norm() <= options.position_tolerance
        && e.fixed_rows::<3>(3).norm() <= options.orientation_tolerance
    {
        status = IkStatus::Converged;
    }
    Ok(IkSolution {
        configuration: q,
        tc_t_tip: tip,
        status,
        iterations,
        attempts: 1,
        position_error: e.fixed_rows::<3>(0).norm(),
        orientation_error: e.fixed_rows::<3>(3).norm(),
    })
}

/// The `k`-th point (k ≥ 1) of a Halton sequence mapped into the joint limits: deterministic,
/// well-spread starts for the restarts.
fn halton_configuration(geometry: &ManipulatorGeometry, k: usize) -> Configuration {
    fn radical_inverse(mut i: usize, base: usize) -> f64 {
        let (mut f, mut r) = (1.0, 0.0);
        while i > 0 {
            f /= base as f64;
            r += f * (i % base) as f64;
            i /= base;
        }
        r
    }
    let l = &geometry.limits;
    let lerp = |r: [f64; 2], t: f64| r[0] + (r[1] - r[0]) * t;
    let pi = std::f64::consts::PI;
    let h = |base| radical_inverse(k, base);
    Configuration::new(
        lerp(l.phi, h(2)),
        lerp(l.feed, h(3)),
        lerp([-l.theta_max, l.theta_max], h(5)) * 0.9,
        lerp([-pi, pi], h(7)),
        lerp([-l.theta_max, l.theta_max], h(11)) * 0.9,
        lerp([-pi, pi], h(13)),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use std::f64::consts::PI;

    fn random_configuration(rng: &mut ChaCha8Rng, g: &ManipulatorGeometry) -> Configuration {
        let l = &g.limits;
        Configuration::new(
            rng.random_range(l.phi[0]..l.phi[1]),
            rng.random_range(l.feed[0]..l.feed[1]),
            rng.random_range(-l.theta_max..l.theta_max),
            rng.random_range(-PI..PI),
            rng.random_range(-l.theta_max..l.theta_max),
            rng.random_range(-PI..PI),
        )
    }

    fn home() -> Configuration {
        Configuration::default_start()
    }

    #[test]
    fn reaches_seeded_random_reachable_targets() {
        let g = ManipulatorGeometry::default();
        let options = IkOptions::default();
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let n = 1000;
        let (mut converged, mut first_start, mut iterations) = (0, 0, 0);
        let mut failures = Vec::new();
        for _ in 0..n {
            let truth = random_configuration(&mut rng, &g);
            let target = forward_kinematics(&g, &truth).tc_t_tip;
            let s = solve_ik(&g, &target, &home(), &options).unwrap();
            assert!(
                g.limits
                    .contains(&s.configuration.with_wrapped_directions())
            );
            assert!(s.position_error.is_finite() && s.orientation_error.is_finite());
            if s.converged() && s.position_error <= 1e-6 && s.orientation_error <= 1e-5 {
                converged += 1;
                iterations += s.iterations;
                if s.attempts == 1 {
                    first_start += 1;
                }
            } else {
                failures.push((truth, s.position_error, s.orientation_error));
            }
        }
        eprintln!(
            "IK: {converged}/{n} converged ({first_start} from the first start), mean {:.1} iterations; failures: {failures:?}",
            iterations as f64 / converged.max(1) as f64
        );
        assert!(converged * 100 >= 99 * n, "only {converged}/{n} converged");
    }

    #[test]
    fn unreachable_targets_give_the_closest_pose_within_limits() {
        let g = ManipulatorGeometry::default();
        // 0.5 m away: far beyond the 190 mm reach.
        let target = Pose::from_translation(nalgebra::Vector3::new(0.0, 0.0, 0.5));
        let s = solve_ik(&g, &target, &home(), &IkOptions::default()).unwrap();
        assert_eq!(s.status, IkStatus::Unreachable);
        assert!(g.limits.contains(&s.configuration));
        // Closest: straight and fully fed, so 0.5 − (0.1 + 0.09) m short.
        let reach = g.limits.feed[1]
            + g.segment1_length
            + g.rigid_link_length
            + g.segment2_length
            + g.tip_offset;
        assert!(
            (s.position_error - (0.5 - reach)).abs() < 1e-6,
            "{}",
            s.position_error
        );
        assert!(s.tc_t_tip.is_finite());
    }

    #[test]
    fn joint_limits_are_never_exceeded() {
        let g = ManipulatorGeometry::default();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for _ in 0..300 {
            // Targets anywhere in a box around the workspace, most of them unreachable.
            let p = nalgebra::Vector3::new(
                rng.random_range(-0.2..0.2),
                rng.random_range(-0.2..0.2),
                rng.random_range(-0.1..0.3),
            );
            let target = Pose::from_rpy(
                rng.random_range(-3.0..3.0),
                rng.random_range(-1.5..1.5),
                rng.random_range(-3.0..3.0),
                p,
            );
            let options = IkOptions {
                restarts: 2,
                ..IkOptions::default()
            };
            let s = solve_ik(&g, &target, &home(), &options).unwrap();
            assert!(g.limits.contains(&s.configuration), "{:?}", s.configuration);
            assert!(s.configuration.is_finite());
        }
    }

    #[test]
    fn bad_input_is_an_error_not_nan() {
        let g = ManipulatorGeometry::default();
        let mut target = Pose::identity();
        target.translation.x = f64::NAN;
        assert!(solve_ik(&g, &target, &home(), &IkOptions::default()).is_err());
        let q = Configuration::new(f64::INFINITY, 0.0, 0.0, 0.0, 0.0, 0.0);
        assert!(solve_ik(&g, &Pose::identity(), &q, &IkOptions::default()).is_err());
    }

    #[test]
    fn robust_inverse_switches_at_xi() {
        let g = ManipulatorGeometry::default();
        // Well-conditioned: exact inverse.
        let j = jacobian(&g, &Configuration::new(0.1, 0.04, 0.9, 0.3, 0.8, 2.0));
        let (inv, sigma) = singularity_robust_inverse(&j, 1e-4, 1e-3).unwrap();
        if sigma >= 1e-3 {
            assert!((inv * j - Matrix6::identity()).norm() < 1e-9);
        }
        // Straight: singular, damped, finite.
        let j = jacobian(&g, &Configuration::new(0.0, 0.04, 0.0, 0.0, 0.0, 0.0));
        let (inv, sigma) = singularity_robust_inverse(&j, 1e-4, 1e-3).unwrap();
        assert!(sigma < 1e-3);
        assert!(inv.iter().all(|v| v.is_finite()));
        let damped = j.transpose()
            * (j * j.transpose() + Matrix6::identity() * 1e-4)
                .try_inverse()
                .unwrap();
        assert!((inv - damped).norm() < 1e-9 * damped.norm());
    }
}
