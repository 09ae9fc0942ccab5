//! Motion limits applied to every command, whatever the target or the vision says: Cartesian
//! tip speed, configuration rate and its change per second (so that a return to closed loop
//! cannot jerk the tip), and the joint limits over the coming cycle.

use super::ControlError;
use crate::kinematics::{Configuration, ManipulatorGeometry};
use nalgebra::{Matrix6, Vector6};
use serde::{Deserialize, Serialize};

/// Limits on the commanded motion (SI: m/s, rad/s, and per second for the changes).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MotionLimits {
    /// Largest tip speed (m/s).
    pub max_tip_speed: f64,
    /// Largest tip angular speed (rad/s).
    pub max_tip_angular_speed: f64,
    /// Largest rate of each of `[φ, d, θ1, δ1, θ2, δ2]` (rad/s, m/s).
    pub max_rate: [f64; 6],
    /// Largest change of each rate per second (rad/s², m/s²).
    pub max_rate_change: [f64; 6],
}

impl Default for MotionLimits {
    /// 20 mm/s and 60°/s at the tip; 90°/s for φ and θ, 20 mm/s feed, 360°/s for the bending
    /// directions δ (they swing fast near a straight segment); rates may change by ten times
    /// their limit per second (0.1 s from rest to full speed).
    fn default() -> Self {
        let a = 90f64.to_radians();
        let d = 360f64.to_radians();
        let max_rate = [a, 0.02, a, d, a, d];
        Self {
            max_tip_speed: 0.02,
            max_tip_angular_speed: 60f64.to_radians(),
            max_rate,
            max_rate_change: max_rate.map(|r| 10.0 * r),
        }
    }
}

impl MotionLimits {
    /// Every limit positive and finite.
    pub fn validate(&self) -> Result<(), ControlError> {
        let all = [self.max_tip_speed, self.max_tip_angular_speed]
            .into_iter()
            .chain(self.max_rate)
            .chain(self.max_rate_change);
        for v in all {
            if !(v > 0.0 && v.is_finite()) {
                return Err(ControlError::Config {
                    field: "limits",
                    message: format!("every motion limit must be positive and finite, got {v}"),
                });
            }
        }
        Ok(())
    }

    /// Scale the linear and the angular parts of a tip twist down to their speed limits.
    pub fn limit_twist(&self, twist: &Vector6<f64>) -> Vector6<f64> {
        let mut t = *twist;
        let v = t.fixed_rows::<3>(0).norm();
        if v > self.max_tip_speed {
            t.fixed_rows_mut::<3>(0).scale_mut(self.max_tip_speed / v);
        }
        let w = t.fixed_rows::<3>(3).norm();
        if w > self.max_tip_angular_speed {
            t.fixed_rows_mut::<3>(3)
                .scale_mut(self.max_tip_angular_speed / w);
        }
        t
    }

    /// The rate to command instead of `wanted`: scaled (direction kept) to the Cartesian and
    /// the rate limits, its change from `last` bounded, the joints kept inside their limits over
    /// `dt`, and the tip twist `J · rate` checked against the Cartesian limits once more.
    pub fn limit_rate(
        &self,
        wanted: &Vector6<f64>,
        last: &Vector6<f64>,
        q: &Configuration,
        geometry: &ManipulatorGeometry,
        dt: f64,
        j: &Matrix6<f64>,
    ) -> Vector6<f64> {
        if !wanted.iter().all(|v| v.is_finite()) {
            return Vector6::zeros();
        }
        // Tip speed first: then the bounded change below blends two commands that both respect
        // it (the speed limits are balls, so the blend does too, up to the change of J).
        let cartesian = |r: &Vector6<f64>| {
            let twist = j * r;
            let (v, w) = (
                twist.fixed_rows::<3>(0).norm(),
                twist.fixed_rows::<3>(3).norm(),
            );
            (self.max_tip_speed / v.max(1e-300))
                .min(self.max_tip_angular_speed / w.max(1e-300))
                .min(1.0)
        };
        let mut rate = wanted * cartesian(wanted);
        rate *= fit_scale(&rate, &self.max_rate);
        let change = rate - last;
        let per_cycle = self.max_rate_change.map(|a| a * dt);
        rate = last + change * fit_scale(&change, &per_cycle);
        // Joint limits over the coming cycle: never move further out, stop at the bound.
        // (Safety before smoothness: this stop may exceed the rate-change bound.)
        let bounds = geometry.limits.bounds();
        let psi = q.as_vector();
        let within_joints = |rate| within_joint_bounds(rate, psi, &bounds, dt);
        rate = within_joints(rate);
        if cartesian(&rate) >= 1.0 {
            return rate;
        }
        // The tip over its speed limits (the clamping, or J having changed since the last
        // command, turned the twist): the step is taken from the last command scaled to fit
        // (a change of (1 − c) times it, far inside the bound for the change of J one cycle
        // brings) and shortened until the twist fits. Both ends keep the change bound and the limits are balls, so every point
        // between them keeps the bound, and the longest one that fits is found by bisection;
        // scaling the whole rate instead would break the bound when the rate is slowing.
        let from = last * cartesian(last);
        let step = rate - from;
        let (mut lo, mut hi) = (0.0, 1.0);
        for _ in 0..40 {
            let mid = 0.5 * (lo + hi);
            if cartesian(&(from + step * mid)) >= 1.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        rate = within_joints(from + step * lo);
        // Whatever is left over the limits (J changed under the last command, or the joints'
        // stops turned the twist again) is scaled down: that keeps every joint inside its
        // stop and the tip within its speed.
        rate * cartesian(&rate)
    }
}

/// The largest factor (≤ 1) that brings every component of `v` within its `limit`.
fn fit_scale(v: &Vector6<f64>, limit: &[f64; 6]) -> f64 {
    (0..6)
        .map(|k| {
            if v[k].abs() > limit[k] {
                limit[k] / v[k].abs()
            } else {
                1.0
            }
        })
        .fold(1.0, f64::min)
}

/// `rate` with each joint that would pass its bound within `dt` from `psi` stopped at the
/// bound (never moved further out).
fn within_joint_bounds(
    mut rate: Vector6<f64>,
    psi: &Vector6<f64>,
    bounds: &[[f64; 2]; 6],
    dt: f64,
) -> Vector6<f64> {
    for k in 0..6 {
        let [lo, hi] = bounds[k];
        let next = psi[k] + rate[k] * dt;
        if next > hi {
            rate[k] = ((hi - psi[k]) / dt).max(0.0);
        } else if next < lo {
            rate[k] = ((lo - psi[k]) / dt).min(0.0);
        }
    }
    rate
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::jacobian;
    use rand::{Rng, SeedableRng};

    /// Wanted rates that swing from full speed one way to full speed the other while the arm
    /// moves (so J changes under the last command), with a change bound gentle enough to bind
    /// on rates the tip speed already limits: every command keeps the tip within its speed
    /// limits and changes each joint's rate by no more than its bound per elapsed time, away
    /// from the joints' stops. (The closed loop's transition test in `tests/` caught the case
    /// this guards: scaling the whole rate to the speed limit broke the change bound by 1e-4
    /// while the rate was slowing.)
    #[test]
    fn commands_keep_the_speed_limits_and_the_change_bound_together() {
        // A gentle change bound, so that it binds on rates the tip speed already limits.
        let defaults = MotionLimits::default();
        let limits = MotionLimits {
            max_rate_change: defaults.max_rate.map(|r| 0.5 * r),
            ..defaults
        };
        let g = ManipulatorGeometry::default();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let dt = 1.0 / 60.0;
        let mut q = Configuration::new(0.2, 0.05, 0.6, 0.3, 0.7, -0.5);
        let mut last = Vector6::zeros();
        let mut worst = 0.0f64;
        for i in 0..3000 {
            // Full speed one way, then the other: the change bound binds, the rate slows.
            let sign = if (i / 20) % 2 == 0 { 1.0 } else { -1.0 };
            let wanted =
                Vector6::from_fn(|k, _| sign * rng.random_range(0.5..2.0) * limits.max_rate[k]);
            let j = jacobian(&g, &q);
            let rate = limits.limit_rate(&wanted, &last, &q, &g, dt, &j);
            let twist = j * rate;
            assert!(twist.fixed_rows::<3>(0).norm() <= limits.max_tip_speed * (1.0 + 1e-9));
            assert!(twist.fixed_rows::<3>(3).norm() <= limits.max_tip_angular_speed * (1.0 + 1e-9));
            let next = Configuration::from_vector(q.as_vector() + rate * dt);
            let near_a_stop = g
                .limits
                .bounds()
                .iter()
                .zip(next.as_vector().iter())
                .any(|([lo, hi], v)| (v - lo).abs() < 1e-3 || (hi - v).abs() < 1e-3);
            if !near_a_stop {
                for k in 0..6 {
                    let over = (rate[k] - last[k]).abs() / (limits.max_rate_change[k] * dt);
                    worst = worst.max(over);
                }
            }
            q = g.limits.clamp(&next);
            last = rate;
        }
        assert!(worst <= 1.0 + 1e-9, "a change reached {worst} of its bound");
    }
}
