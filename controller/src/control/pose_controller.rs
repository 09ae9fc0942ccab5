//! The pose controller of §IV.B for one arm: eq. (7) to (10) and the switching, one
//! [`PoseController::step`] per control cycle, each stage a named step.

use super::{ControlError, ControllerConfig, Mode, ModeCause, ModeEvent};
use crate::Pose;
use crate::kinematics::{
    Configuration, ManipulatorGeometry, forward_kinematics, jacobian, pose_error,
    singularity_robust_inverse, solve_ik,
};
use crate::pose::exp_so3;
use nalgebra::{Matrix6, Vector3, Vector6};

/// What one control cycle decided.
#[derive(Clone, Debug, PartialEq)]
pub struct ControlOutput {
    /// The configuration rate to command (within every limit).
    pub rate: Vector6<f64>,
    /// The mode the cycle ran in.
    pub mode: Mode,
    /// `tc_T_tip` the cycle fed back (vision, prediction, or the kinematics in open loop).
    pub current: Pose,
    /// `tc_T_tip` from vision this cycle, when accepted.
    pub vision: Option<Pose>,
    /// The error of eq. (8) `[ε_p; ε_R]` (m, rad) against the fed-back pose.
    pub error: Vector6<f64>,
    /// Mode changes and rejected measurements of this cycle.
    pub events: Vec<ModeEvent>,
}

/// The closed-loop pose controller of one manipulator.
pub struct PoseController {
    config: ControllerConfig,
    geometry: ManipulatorGeometry,
    /// `tc_T_ll`: the endoscope's registration to the trocar.
    tc_t_ll: Pose,
    /// `wm_T_tip`: the marker's installation on the tip.
    wm_t_tip: Pose,
    mode: Mode,
    forced_open_loop: bool,
    /// The vision-anchored tip pose of last cycle (R_c^{k−1}, p_c^{k−1}): the accepted vision
    /// pose, or the prediction of eq. (10) chained from one, for at most the vision timeout.
    /// `None` once the chain is broken: the nominal kinematics of open loop is no anchor (under
    /// a load it is centimetres off), so neither predictions nor the rejection of vision jumps
    /// are taken from it.
    anchor: Option<Pose>,
    last_error: Option<Vector6<f64>>,
    last_rate: Vector6<f64>,
    last_target: Option<Pose>,
    /// The pose fed back last cycle (what a cycle without a joint state reports).
    last_current: Option<Pose>,
    /// Time vision was last accepted (s).
    last_vision_time: Option<f64>,
    /// Time of the last cycle (s): the elapsed time to the next one is the Δt of its
    /// prediction, derivative and rate-change bound.
    last_time: Option<f64>,
}

impl PoseController {
    /// A controller for `geometry`, with the endoscope at `tc_t_ll` and the marker at
    /// `wm_t_tip` from the tip.
    pub fn new(
        config: ControllerConfig,
        geometry: ManipulatorGeometry,
        tc_t_ll: Pose,
        wm_t_tip: Pose,
    ) -> Result<Self, ControlError> {
        let check = |ok: bool, field: &'static str, message: &str| {
            if ok {
                Ok(())
            } else {
                Err(ControlError::Config {
                    field,
                    message: message.into(),
                })
            }
        };
        let c = &config;
        check(
            c.dt > 0.0 && c.dt.is_finite(),
            "dt",
            "must be a positive time",
        )?;
        for (v, f) in [
            (c.p_v, "p_v"),
            (c.d_v, "d_v"),
            (c.p_w, "p_w"),
            (c.d_w, "d_w"),
        ] {
            check(
                v >= 0.0 && v.is_finite(),
                f,
                "gains must be finite and non-negative",
            )?;
        }
        check(
            c.p_v * c.dt < 1.0 && c.p_w * c.dt < 1.0,
            "p_v",
            "P·dt must stay below 1 or the loop overshoots every cycle",
        )?;
        for (v, f) in [
            (c.dead_zone_position, "dead_zone_position"),
            (c.dead_zone_angle, "dead_zone_angle"),
            (c.vision_timeout, "vision_timeout"),
            (c.max_vision_jump_position, "max_vision_jump_position"),
            (c.max_vision_jump_angle, "max_vision_jump_angle"),
            (c.min_vision_jump_position, "min_vision_jump_position"),
            (c.min_vision_jump_angle, "min_vision_jump_angle"),
            (c.vision_jump_growth[0], "vision_jump_growth"),
            (c.vision_jump_growth[1], "vision_jump_growth"),
        ] {
            check(
                v >= 0.0 && v.is_finite(),
                f,
                "must be finite and non-negative",
            )?;
        }
        check(
            c.min_vision_jump_position <= c.max_vision_jump_position
                && c.min_vision_jump_angle <= c.max_vision_jump_angle,
            "min_vision_jump_position",
            "the jump gates' minimum must not exceed their maximum",
        )?;
        check(
            (0.0..=1.0).contains(&c.feed_forward),
            "feed_forward",
            "must be between 0 and 1",
        )?;
        c.limits.validate()?;
        if !tc_t_ll.is_finite() || !wm_t_tip.is_finite() {
            return Err(ControlError::NonFinite("registration pose"));
        }
        geometry.validate()?;
        Ok(Self {
            config,
            geometry,
            tc_t_ll,
            wm_t_tip,
            mode: Mode::OpenLoop,
            forced_open_loop: false,
            anchor: None,
            last_error: None,
            last_rate: Vector6::zeros(),
            last_current: None,
            last_target: None,
            last_vision_time: None,
            last_time: None,
        })
    }

    /// The settings.
    pub fn config(&self) -> &ControllerConfig {
        &self.config
    }

    /// The current mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// Force open loop (an operation transition, paper §IV.B) or release it.
    pub fn set_operation_transition(&mut self, active: bool) {
        self.forced_open_loop = active;
    }

    /// Eq. (7): `tc_T_tip` from the tracker's `ll_T_wm`.
    pub fn tip_from_vision(&self, ll_t_wm: &Pose) -> Pose {
        self.tc_t_ll * *ll_t_wm * self.wm_t_tip
    }

    /// The jump gates (m, rad) for a vision pose at `time`: from their minimum, opening with
    /// the time since the last accepted vision pose, to their maximum (at once when there
    /// was none).
    pub fn vision_gates(&self, time: f64) -> (f64, f64) {
        let c = &self.config;
        match self.last_vision_time {
            Some(last) => {
                let blind = (time - last).max(0.0);
                (
                    (c.min_vision_jump_position + c.vision_jump_growth[0] * blind)
                        .min(c.max_vision_jump_position),
                    (c.min_vision_jump_angle + c.vision_jump_growth[1] * blind)
                        .min(c.max_vision_jump_angle),
                )
            }
            None => (c.max_vision_jump_position, c.max_vision_jump_angle),
        }
    }

    /// The tip pose after the last cycle as far as vision vouches for it: the accepted vision
    /// pose, or its prediction (eq. 10) for at most the vision timeout; `None` when there is
    /// none (at the start, after the timeout). A tracker's predicted region comes from here.
    pub fn anchor(&self) -> Option<&Pose> {
        self.anchor.as_ref()
    }

    /// The inverse of eq. (7): where the marker is, `ll_T_wm`, when the tip is at `tc_t_tip`
    /// (e.g. the pose the controller fed back, to predict the tracker's region).
    pub fn marker_from_tip(&self, tc_t_tip: &Pose) -> Pose {
        self.tc_t_ll.inverse() * *tc_t_tip * self.wm_t_tip.inverse()
    }

    /// Eq. (10): the pose `current` moved by the configuration rate `rate` at `q` for `dt`
    /// seconds (the time since the last cycle, not necessarily the nominal period).
    pub fn predict(&self, current: &Pose, q: &Configuration, rate: &Vector6<f64>, dt: f64) -> Pose {
        let twist = jacobian(&self.geometry, q) * rate * dt;
        let dp = Vector3::new(twist[0], twist[1], twist[2]);
        let dr = exp_so3(&Vector3::new(twist[3], twist[4], twist[5]));
        Pose::new(dr * current.rotation, current.translation + dp)
    }

    /// One control cycle at time `time` (s, the frame's time stamp): `q` the measured
    /// configuration, `ll_t_wm` the tracker's pose of the marker when it reported one, `target`
    /// the wanted `tc_T_tip`. The time since the last cycle (the nominal `dt` for the first) is
    /// the Δt of the prediction (eq. 10) and of the derivative (eq. 9), so a late frame is
    /// handled with the time that really passed; the rate-change bound takes at most one
    /// nominal period (commands go out once a period, however old the frame). `time` must be
    /// later than the last cycle's.
    pub fn step(
        &mut self,
        time: f64,
        q: &Configuration,
        ll_t_wm: Option<&Pose>,
        target: &Pose,
    ) -> Result<ControlOutput, ControlError> {
        let dt = self.check_step(time, q, target)?;
        let mut events = Vec::new();
        let kinematic = forward_kinematics(&self.geometry, q).tc_t_tip;
        // The prediction of eq. (10) from last cycle's anchored pose and command.
        let predicted = self
            .anchor
            .map(|c| self.predict(&c, q, &self.last_rate, dt));
        let vision = self.accept_vision(time, ll_t_wm, predicted.as_ref(), &mut events);
        if vision.is_some() {
            self.last_vision_time = Some(time);
        }
        let mode = self.switch(time, vision.is_some(), predicted.is_some(), &mut events);
        let (current, error, wanted) = match mode {
            Mode::ClosedLoop | Mode::Predicted => {
                let current = vision.or(predicted).expect("closed loop has a pose");
                let (error, wanted) = self.pd_rate(q, &current, target, dt)?;
                (current, error, wanted)
            }
            Mode::OpenLoop => {
                let wanted = self.open_loop_rate(q, target)?;
                (kinematic, pose_error(target, &kinematic), wanted)
            }
        };
        // The change from the last command is bounded over at most one nominal period: a late
        // frame stretches the time between frames, not between commands (a cycle commands
        // once a period, whatever the frame's age), so it must not widen the step.
        let command_dt = dt.min(self.config.dt);
        let rate = self.config.limits.limit_rate(
            &wanted,
            &self.last_rate,
            q,
            &self.geometry,
            command_dt,
            &jacobian(&self.geometry, q),
        );
        self.last_rate = rate;
        self.last_time = Some(time);
        self.update_anchor(time, vision, predicted);
        self.last_target = Some(*target);
        self.last_current = Some(current);
        Ok(ControlOutput {
            rate,
            mode,
            current,
            vision,
            error,
            events,
        })
    }

    /// Inputs must be finite and time must move on: the Δt since the last cycle (the
    /// nominal `dt` for the first).
    fn check_step(&self, time: f64, q: &Configuration, target: &Pose) -> Result<f64, ControlError> {
        if !time.is_finite() {
            return Err(ControlError::NonFinite("time"));
        }
        if !q.is_finite() {
            return Err(ControlError::NonFinite("configuration"));
        }
        if !target.is_finite() {
            return Err(ControlError::NonFinite("target"));
        }
        match self.last_time {
            Some(last) if time > last => Ok(time - last),
            Some(last) => Err(ControlError::TimeNotAfter { time, last }),
            None => Ok(self.config.dt),
        }
    }

    /// Eq. (7) on the tracker's pose, unless it is not finite or jumps impossibly far from
    /// the prediction (both logged as rejections).
    fn accept_vision(
        &self,
        time: f64,
        ll_t_wm: Option<&Pose>,
        predicted: Option<&Pose>,
        events: &mut Vec<ModeEvent>,
    ) -> Option<Pose> {
        let p = ll_t_wm?;
        if !p.is_finite() {
            events.push(ModeEvent::rejected(
                time,
                self.mode,
                "vision pose not finite",
            ));
            return None;
        }
        let v = self.tip_from_vision(p);
        let Some(pred) = predicted else {
            return Some(v);
        };
        let e = pose_error(&v, pred);
        let (dp, dr) = (e.fixed_rows::<3>(0).norm(), e.fixed_rows::<3>(3).norm());
        let (gate_p, gate_r) = self.vision_gates(time);
        if dp > gate_p || dr > gate_r {
            events.push(ModeEvent::rejected(
                time,
                self.mode,
                &format!(
                    "vision {:.1} mm / {:.1}° from the prediction (gate {:.1} mm / {:.1}°)",
                    dp * 1e3,
                    dr.to_degrees(),
                    gate_p * 1e3,
                    gate_r.to_degrees()
                ),
            ));
            None
        } else {
            Some(v)
        }
    }

    /// The switching of §IV.B: open loop under an operation transition, closed loop with
    /// vision, predicted (eq. 10) within the vision timeout, open loop after it. A change is
    /// logged with its cause and starts the PD history afresh (no derivative kick).
    fn switch(
        &mut self,
        time: f64,
        vision: bool,
        predicted: bool,
        events: &mut Vec<ModeEvent>,
    ) -> Mode {
        let (mode, cause) = if self.forced_open_loop {
            (Mode::OpenLoop, ModeCause::OperationTransition)
        } else if vision {
            (Mode::ClosedLoop, ModeCause::VisionAvailable)
        } else {
            let since = self.last_vision_time.map(|t| time - t);
            match since {
                Some(s) if s <= self.config.vision_timeout && predicted => {
                    (Mode::Predicted, ModeCause::VisionLost)
                }
                _ => (Mode::OpenLoop, ModeCause::VisionTimeout),
            }
        };
        if mode != self.mode {
            events.push(ModeEvent {
                time,
                from: self.mode,
                to: mode,
                cause,
                detail: String::new(),
            });
            self.last_error = None;
        }
        self.mode = mode;
        mode
    }

    /// Eqs. (8), (9) and (6): the error of `current` against `target` with the dead-zones,
    /// the PD twist (plus the target's feed-forward when on), limited, and the configuration
    /// rate that makes it. Returns the error and the wanted rate.
    fn pd_rate(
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
        for k in 0..3 {
            twist[k] += c.p_v * e[k] + c.d_v * de[k] / dt;
            twist[k + 3] += c.p_w * e[k + 3] + c.d_w * de[k + 3] / dt;
        }
        self.last_error = Some(e);
        let twist = self.config.limits.limit_twist(&twist);
        Ok((e, self.rate_for_twist(q, &twist)?))
    }

    /// Open loop: the nominal IK of the target (paper: open-loop mode of [20]), to be reached
    /// by the next cycle, a nominal period away.
    fn open_loop_rate(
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

    /// The anchor: vision when accepted (in every mode, so that a forced open loop that still
    /// sees the marker hands a good pose back), else the prediction while it is young enough.
    fn update_anchor(&mut self, time: f64, vision: Option<Pose>, predicted: Option<Pose>) {
        let fresh = self
            .last_vision_time
            .is_some_and(|t| time - t <= self.config.vision_timeout);
        self.anchor = match (vision, predicted) {
            (Some(v), _) => Some(v),
            (None, Some(p)) if fresh => Some(p),
            _ => None,
        };
    }

    /// A cycle without a joint state (the driver's `measured_js` failed): nothing to feed back
    /// or solve with, so the last command is ramped towards rest at the rate-change limit
    /// (never a jump), the vision anchor is dropped (it cannot be carried forward without the
    /// joints) and the PD history restarts. Returns what to command.
    pub fn hold(&mut self, time: f64) -> Result<ControlOutput, ControlError> {
        if !time.is_finite() {
            return Err(ControlError::NonFinite("time"));
        }
        let dt = match self.last_time {
            Some(last) if time > last => time - last,
            Some(last) => return Err(ControlError::TimeNotAfter { time, last }),
            None => self.config.dt,
        };
        let current = self.last_current.ok_or(ControlError::NonFinite(
            "joint state (none has come yet to hold from)",
        ))?;
        let mut rate = self.last_rate;
        for k in 0..6 {
            let step = self.config.limits.max_rate_change[k] * dt.min(self.config.dt);
            rate[k] -= rate[k].clamp(-step, step);
        }
        self.last_rate = rate;
        self.last_time = Some(time);
        self.anchor = None;
        self.last_error = None;
        Ok(ControlOutput {
            rate,
            mode: self.mode,
            current,
            vision: None,
            error: Vector6::zeros(),
            events: Vec::new(),
        })
    }

    /// The driver refused the last command: the device still runs `running`, so the next
    /// command's rate-change bound and prediction start from it.
    pub fn command_refused(&mut self, running: Vector6<f64>) {
        self.last_rate = running;
    }

    /// Eq. (6) on the task-scaled Jacobian: the configuration rate that produces `twist`.
    fn rate_for_twist(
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

#[cfg(test)]
mod tests;
