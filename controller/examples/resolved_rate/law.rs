//! A minimal resolved-rate P controller, as a lab would write its own against ctwin's
//! [`ArmController`] plug-in point: the twist `K · e` towards the goal from the vision pose
//! when there is one (the nominal kinematics when not), through the singularity-robust inverse
//! of eq. (6), within the arm's motion limits. No D term, no feed-forward, no jump gate, no
//! prediction: a baseline, not a recommendation.

use ctwin_controller::control::{
    ArmController, ArmSetup, ControlError, ControlInput, ControlOutput, Mode,
};
use ctwin_controller::kinematics::{
    forward_kinematics, jacobian, pose_error, singularity_robust_inverse,
};
use ctwin_geometry::Pose;
use nalgebra::Vector6;

/// The name it is registered under.
pub const NAME: &str = "resolved_rate";

/// The controller.
pub struct ResolvedRate {
    setup: ArmSetup,
    /// The proportional gain (1/s).
    gain: f64,
    mode: Mode,
    last_rate: Vector6<f64>,
    last_time: Option<f64>,
}

/// What the registry calls: a controller for one arm.
pub fn build(setup: &ArmSetup) -> Result<Box<dyn ArmController>, ControlError> {
    setup.config.validate()?;
    Ok(Box::new(ResolvedRate {
        setup: setup.clone(),
        gain: 6.0,
        mode: Mode::OpenLoop,
        last_rate: Vector6::zeros(),
        last_time: None,
    }))
}

/// Register it (once per process; a second call is refused, and ignored here).
pub fn register() {
    let _ = ctwin_controller::plugin::register_controller(NAME, build);
}

impl ArmController for ResolvedRate {
    fn law_name(&self) -> &str {
        NAME
    }

    fn step(&mut self, input: &ControlInput<'_>) -> Result<ControlOutput, ControlError> {
        let (g, c) = (&self.setup.geometry, &self.setup.config);
        let q = input.measured.position;
        let vision = input
            .vision
            .filter(|_| !input.goal.operation_transition)
            .map(|v| v.tc_t_tip);
        let (current, mode): (Pose, Mode) = match vision {
            Some(v) => (v, Mode::ClosedLoop),
            None => (forward_kinematics(g, &q).tc_t_tip, Mode::OpenLoop),
        };
        let error = pose_error(&input.goal.target, &current);
        let twist = c.limits.limit_twist(&(error * self.gain));
        let j = jacobian(g, &q);
        let (inverse, _) = singularity_robust_inverse(&j, c.ik.gamma, c.ik.xi)?;
        let dt = self
            .last_time
            .map_or(c.dt, |t| (input.time - t).clamp(1e-6, c.dt));
        let rate = c
            .limits
            .limit_rate(&(inverse * twist), &self.last_rate, &q, g, dt, &j);
        self.last_rate = rate;
        self.last_time = Some(input.time);
        self.mode = mode;
        Ok(ControlOutput {
            rate,
            mode,
            current,
            vision,
            error,
            events: Vec::new(),
        })
    }

    fn hold(&mut self, time: f64) -> Result<ControlOutput, ControlError> {
        let c = &self.setup.config;
        for k in 0..6 {
            let step = c.limits.max_rate_change[k] * c.dt;
            self.last_rate[k] -= self.last_rate[k].clamp(-step, step);
        }
        self.last_time = Some(time);
        Ok(ControlOutput {
            rate: self.last_rate,
            mode: self.mode,
            current: Pose::identity(),
            vision: None,
            error: Vector6::zeros(),
            events: Vec::new(),
        })
    }

    fn command_refused(&mut self, running: Vector6<f64>) {
        self.last_rate = running;
    }

    fn mode(&self) -> Mode {
        self.mode
    }
}
