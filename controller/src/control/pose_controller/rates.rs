//! The laws' last stage: the fed-back pose against the target turned into the configuration
//! rate to command — the paper's PD (eqs. 8, 9, 6), the `tracking` law, and open loop's
//! nominal IK.

use super::PoseController;
use crate::control::ControlError;
use crate::control::tracking::ahead_of;
use crate::kinematics::{
    Configuration, jacobian, pose_error, singularity_robust_inverse, solve_ik,
};
use ctwin_geometry::Pose;
use nalgebra::{Matrix6, Vector6};

impl PoseController {
    /// Eqs. (8), (9) and (6): the error of `current` against `target` with the dead-zones,
    /// the PD twist (plus the target's feed-forward when on), limited, and the configuration
    /// rate that makes it. Returns the error and the wanted rate.
    pub(super) fn pd_rate(
        &mut self,
        q: &Configuration,
        current: &Pose,
        target: &Pose,
        dt: f64,
    ) -> Result<(Vector6<f64>, Vector6<f64>), ControlError> {
        let mut e = pose_error(target, current);
        dead_zone(
            &mut e,
            self.config.dead_zone_position,
            self.config.dead_zone_angle,
        );
        let previous = self.last_error.unwrap_or(e);
        let c = &self.config;
        let de = e - previous;
        let mut twist = match &self.last_target {
            Some(last) if c.feed_forward > 0.0 => pose_error(target, last) * (c.feed_forward / dt),
            _ => Vector6::zeros(),
        };
        let (p_v, p_w) = (self.gains.p_v, self.gains.p_w);
        for k in 0..3 {
            twist[k] += p_v * e[k] + c.d_v * de[k] / dt;
            twist[k + 3] += p_w * e[k + 3] + c.d_w * de[k + 3] / dt;
        }
        self.last_error = Some(e);
        let twist = self.config.limits.limit_twist(&twist);
        Ok((e, self.rate_for_twist(q, &twist)?))
    }

    /// The `tracking` law: the target's own twist fed forward, the target moved on by the
    /// frame's latency (the fed-back pose is now's, the target was the frame's), P and D of the
    /// error past the law's own dead-zones, limited, and the configuration rate that makes it.
    pub(super) fn tracking_rate(
        &mut self,
        q: &Configuration,
        current: &Pose,
        target: &Pose,
        dt: f64,
        latency: f64,
    ) -> Result<(Vector6<f64>, Vector6<f64>), ControlError> {
        let c = &self.config;
        let t = &c.tracking;
        let velocity = match &self.last_target {
            Some(last) => pose_error(target, last) / dt,
            None => Vector6::zeros(),
        };
        let aim = ahead_of(target, &velocity, latency + t.actuation_delay);
        let mut e = pose_error(&aim, current);
        dead_zone(&mut e, t.dead_zone_position, t.dead_zone_angle);
        let de = e - self.last_error.unwrap_or(e);
        let mut twist = velocity * t.feed_forward;
        let (p_v, p_w) = (self.gains.p_v, self.gains.p_w);
        for k in 0..3 {
            twist[k] += p_v * e[k] + c.d_v * de[k] / dt;
            twist[k + 3] += p_w * e[k + 3] + c.d_w * de[k + 3] / dt;
        }
        self.last_error = Some(e);
        let twist = c.limits.limit_twist(&twist);
        Ok((e, self.rate_for_twist(q, &twist)?))
    }

    /// Open loop: the nominal IK of the target (paper: open-loop mode of [20]), to be reached
    /// by the next cycle, a nominal period away.
    pub(super) fn open_loop_rate(
        &mut self,
        q: &Configuration,
        target: &Pose,
    ) -> Result<Vector6<f64>, ControlError> {
        let ik = solve_ik(&self.geometry, target, q, &self.config.ik)?;
        let mut step = ik.configuration.as_vector() - q.as_vector();
        step[3] = crate::kinematics::wrap_angle(step[3]);
        step[5] = crate::kinematics::wrap_angle(step[5]);
        self.last_error = None;
        Ok(step / self.config.dt)
    }

    /// Eq. (6) on the task-scaled Jacobian: the configuration rate that produces `twist`.
    pub(super) fn rate_for_twist(
        &self,
        q: &Configuration,
        twist: &Vector6<f64>,
    ) -> Result<Vector6<f64>, ControlError> {
        let l = self.config.ik.orientation_weight;
        let w = Matrix6::from_diagonal(&Vector6::new(1.0 / l, 1.0 / l, 1.0 / l, 1.0, 1.0, 1.0));
        let j = w * jacobian(&self.geometry, q);
        let (inv, _) = singularity_robust_inverse(&j, self.config.ik.gamma, self.config.ik.xi)?;
        Ok(inv * (w * twist))
    }
}

/// Zero the position error inside the position dead-zone and the orientation error inside the
/// angle dead-zone (each as a whole vector).
fn dead_zone(e: &mut Vector6<f64>, position: f64, angle: f64) {
    if e.fixed_rows::<3>(0).norm() < position {
        e.fixed_rows_mut::<3>(0).fill(0.0);
    }
    if e.fixed_rows::<3>(3).norm() < angle {
        e.fixed_rows_mut::<3>(3).fill(0.0);
    }
}
