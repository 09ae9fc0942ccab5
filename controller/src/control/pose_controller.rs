//! The pose controller of §IV.B for one arm: eq. (7) to (10) and the switching, one
//! [`PoseController::step`] per control cycle, each stage a named step.

use super::config::EffectiveGains;
use super::feedback::{AcceptedFrame, Command, FeedbackLaw, law_of};
use super::law::{ArmController, ControlInput, ControlOutput};
use super::timing::CameraTiming;
use super::tracking::apply_offset;
use super::{ControlError, ControllerConfig, Mode};
use crate::kinematics::{
    Configuration, ManipulatorGeometry, forward_kinematics, jacobian, pose_error,
};
use ctwin_geometry::Pose;
use ctwin_geometry::pose::exp_so3;
use nalgebra::{Vector3, Vector6};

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
    /// The law's own decisions and memory (the paper's, or `tracking` with its offset
    /// filter).
    law: Box<dyn FeedbackLaw>,
    /// When the last accepted frame arrived (the cycle's time, s): a frame's correction
    /// stands until the next is due.
    last_vision_arrival: Option<f64>,
    /// The P gains in force.
    gains: EffectiveGains,
}

/// A frame's pose of the marker as the controller takes it in.
#[derive(Clone, Copy, Debug)]
struct Seen {
    ll_t_wm: Pose,
    /// The tracker's standard deviations (NaN: none).
    std: [f64; 2],
    /// The configuration at the frame's stamp.
    then: Configuration,
}

/// A frame's latency and period must be finite and not negative, its joints finite.
fn check_frame(latency: f64, frame_period: f64, seen: Option<&Seen>) -> Result<(), ControlError> {
    if !(latency.is_finite() && latency >= 0.0) {
        return Err(ControlError::NonFinite("latency (must be finite and ≥ 0)"));
    }
    if !(frame_period.is_finite() && frame_period > 0.0) {
        return Err(ControlError::NonFinite(
            "frame period (must be finite and > 0)",
        ));
    }
    if seen.is_some_and(|s| !s.then.is_finite()) {
        return Err(ControlError::NonFinite(
            "configuration at the frame's stamp",
        ));
    }
    Ok(())
}

/// How many frame periods a frame's correction stands without the next one before vision
/// counts as lost: one missed frame is ridden out in closed loop, two are a loss.
pub const FRESH_PERIODS: f64 = 2.5;

impl PoseController {
    /// A controller for `geometry`, with the endoscope at `tc_t_ll` and the marker at
    /// `wm_t_tip` from the tip.
    pub fn new(
        config: ControllerConfig,
        geometry: ManipulatorGeometry,
        tc_t_ll: Pose,
        wm_t_tip: Pose,
    ) -> Result<Self, ControlError> {
        config.validate()?;
        if !tc_t_ll.is_finite() || !wm_t_tip.is_finite() {
            return Err(ControlError::NonFinite("registration pose"));
        }
        geometry.validate()?;
        let gains = config.effective_gains(None);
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
            law: law_of(&config),
            last_vision_arrival: None,
            gains,
        })
    }

    /// The P gains in force, with the timing they were derived for.
    pub fn gains(&self) -> &EffectiveGains {
        &self.gains
    }

    /// Derive the gains again for the camera's measured `timing` (when the gains follow the
    /// timing and its delay differs from the one they were derived for by more than a fifth).
    pub fn set_camera_timing(&mut self, timing: &CameraTiming) {
        let dt = self.config.dt;
        let (now, new) = (
            self.gains.timing.effective_delay(dt),
            timing.effective_delay(dt),
        );
        if (new - now).abs() > 0.2 * now {
            self.gains = self.config.effective_gains(Some(timing));
        }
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
        let seen = ll_t_wm.map(|p| Seen {
            ll_t_wm: *p,
            std: [f64::NAN; 2],
            then: *q,
        });
        self.step_with(time, 0.0, q, seen, true, self.config.dt, target)
    }

    /// [`step`](Self::step) from the cycle's inputs: the frame's latency (from its stamp to
    /// the joint state's), the configuration at its stamp and the tracker's standard
    /// deviations come with them, and the goal's operation transition is applied first.
    pub fn step_input(&mut self, input: &ControlInput<'_>) -> Result<ControlOutput, ControlError> {
        self.set_operation_transition(input.goal.operation_transition);
        let seen = input.vision.map(|v| Seen {
            ll_t_wm: v.ll_t_wm,
            std: v.std,
            then: v.configuration_at_stamp,
        });
        self.step_with(
            input.time,
            input.latency,
            &input.measured.position,
            seen,
            input.frame_arrived,
            input.frame_period,
            &input.goal.target,
        )
    }

    /// One cycle at `time` (now) with the vision pose `seen` of a frame `latency` seconds
    /// older than `q`; `frame_arrived` whether a new frame came at all, `frame_period` the
    /// camera's measured period.
    #[allow(clippy::too_many_arguments)] // one cycle's inputs, named where they are read
    fn step_with(
        &mut self,
        time: f64,
        latency: f64,
        q: &Configuration,
        seen: Option<Seen>,
        frame_arrived: bool,
        frame_period: f64,
        target: &Pose,
    ) -> Result<ControlOutput, ControlError> {
        let dt = self.check_step(time, q, target)?;
        check_frame(latency, frame_period, seen.as_ref())?;
        let mut events = Vec::new();
        let kinematic = forward_kinematics(&self.geometry, q).tc_t_tip;
        let vision = self.judge_frame(time, latency, dt, q, seen, &kinematic, &mut events);
        // The pose for now: the kinematics of the joints just measured, corrected by the
        // law's offset when it keeps one.
        let corrected = self.law.offset().map(|o| apply_offset(&o, &kinematic));
        let frame_now = seen.is_some_and(|s| s.then == *q);
        let vision_now = vision.map(|v| self.law.vision_now(v, corrected, frame_now));
        let predicted_now = self
            .law
            .predicted_now(self.anchor.as_ref(), corrected, &|c| {
                self.predict(c, q, &self.last_rate, dt)
            });
        let carried = self.correction_stands(time, frame_arrived, frame_period, &corrected);
        let mode = self.switch(
            time,
            vision.is_some() || carried,
            predicted_now.is_some(),
            &mut events,
        );
        let aim_ahead = if self.config.delay_compensation {
            0.0
        } else {
            latency
        };
        let (current, error, wanted) = match self.law.command(mode, corrected, target) {
            Command::Track { current } => {
                let (error, wanted) = self.tracking_rate(q, &current, target, dt, aim_ahead)?;
                (current, error, wanted)
            }
            Command::Pd => {
                let current = match mode {
                    Mode::ClosedLoop => vision_now.or(corrected),
                    _ => predicted_now,
                }
                .expect("closed loop and prediction have a pose");
                let (error, wanted) = self.pd_rate(q, &current, target, dt)?;
                (current, error, wanted)
            }
            Command::OpenLoopTowards { current, aim } => {
                let wanted = self.open_loop_rate(q, &aim)?;
                (current, pose_error(target, &current), wanted)
            }
            Command::Nominal => {
                let wanted = self.open_loop_rate(q, target)?;
                (kinematic, pose_error(target, &kinematic), wanted)
            }
        };
        let rate = self.limited(&wanted, q, dt);
        self.last_time = Some(time);
        // The anchor is now's pose: an accepted frame carried to now.
        self.update_anchor(time, vision_now, predicted_now);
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

    /// Between a slow camera's frames (none arrived this cycle) the last frame's correction
    /// stands, in closed loop and under delay compensation, while it is fresh.
    fn correction_stands(
        &self,
        time: f64,
        frame_arrived: bool,
        frame_period: f64,
        corrected: &Option<Pose>,
    ) -> bool {
        self.config.delay_compensation
            && !frame_arrived
            && self.mode == Mode::ClosedLoop
            && corrected.is_some()
            && self
                .last_vision_arrival
                .is_some_and(|t| time - t <= FRESH_PERIODS * frame_period)
    }

    /// The frame's vision pose judged against the prediction of the pose at its stamp (from
    /// last cycle's anchor: the kinematics then corrected by the law's offset, or without one
    /// eq. (10) from the anchor: the paper's law as published, the frame taken as now's);
    /// an accepted one is what the law learns from. Returns the accepted pose, `tc_T_tip`.
    #[allow(clippy::too_many_arguments)] // the cycle's inputs the judgement reads
    fn judge_frame(
        &mut self,
        time: f64,
        latency: f64,
        dt: f64,
        q: &Configuration,
        seen: Option<Seen>,
        kinematic: &Pose,
        events: &mut Vec<super::ModeEvent>,
    ) -> Option<Pose> {
        // The kinematics at the frame's stamp (the joints then), against which the frame's
        // vision pose is judged and its offset measured.
        let kinematic_at_frame = seen.map(|s| forward_kinematics(&self.geometry, &s.then).tc_t_tip);
        let offset = self.law.offset();
        let predicted_at_frame = self.anchor.map(|c| match offset {
            Some(o) => apply_offset(&o, &kinematic_at_frame.unwrap_or(*kinematic)),
            None => self.predict(&c, q, &self.last_rate, dt),
        });
        let frame_time = time - latency;
        let gate_time = if self.config.delay_compensation {
            frame_time
        } else {
            time
        };
        let ll_t_wm = seen.map(|s| s.ll_t_wm);
        let vision = self.accept_vision(
            gate_time,
            ll_t_wm.as_ref(),
            predicted_at_frame.as_ref(),
            events,
        );
        if let (Some(v), Some(k_then), Some(s)) = (&vision, &kinematic_at_frame, &seen) {
            self.last_vision_time = Some(gate_time);
            self.last_vision_arrival = Some(time);
            let frame = AcceptedFrame {
                time: frame_time,
                vision: v,
                kinematic_then: k_then,
                std: s.std,
                forced_open_loop: self.forced_open_loop,
            };
            self.law.learn(&self.config, &frame);
        }
        vision
    }

    /// The wanted rate bounded by the limits, the change from the last command over at most
    /// one nominal period: a late frame stretches the time between frames, not between
    /// commands (a cycle commands once a period, whatever the frame's age), so it must not
    /// widen the step. The bounded rate is the last command from now on.
    fn limited(&mut self, wanted: &Vector6<f64>, q: &Configuration, dt: f64) -> Vector6<f64> {
        let command_dt = dt.min(self.config.dt);
        let rate = self.config.limits.limit_rate(
            wanted,
            &self.last_rate,
            q,
            &self.geometry,
            command_dt,
            &jacobian(&self.geometry, q),
        );
        self.last_rate = rate;
        rate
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
}

impl ArmController for PoseController {
    fn law_name(&self) -> &str {
        self.config.law.name()
    }

    fn step(&mut self, input: &ControlInput<'_>) -> Result<ControlOutput, ControlError> {
        self.step_input(input)
    }

    fn hold(&mut self, time: f64) -> Result<ControlOutput, ControlError> {
        PoseController::hold(self, time)
    }

    fn command_refused(&mut self, running: Vector6<f64>) {
        PoseController::command_refused(self, running)
    }

    fn mode(&self) -> Mode {
        PoseController::mode(self)
    }

    fn anchor(&self) -> Option<Pose> {
        PoseController::anchor(self).copied()
    }

    fn camera_timing(&mut self, timing: &CameraTiming) {
        self.set_camera_timing(timing)
    }
}

mod rates;
mod switching;

#[cfg(test)]
mod tests;
