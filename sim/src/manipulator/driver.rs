//! The simulated arm behind the controller's [`ManipulatorDriver`] trait, so the controller
//! drives the simulator exactly as it would drive hardware.

use super::arm::{ArmLoad, ArmSim, ArmState};
use super::params::ArmParameters;
use crate::SimError;
use ctwin_controller::DriverError;
use ctwin_controller::driver::{
    JawState, JointState, ManipulatorDriver, Timestamp, check_position_command,
};
use ctwin_controller::kinematics::{Configuration, ConfigurationRate};
use ctwin_geometry::Pose;

/// The gripper of a simulated instrument: its opening moves towards the commanded one at a
/// bounded rate. Defaults: 0–60° of opening, 180°/s (a needle driver closes in a third of a
/// second), open at the start, a 0.1 N m grip (about 20 N on a wire 5 mm from the hinge, the
/// order of a robotic needle driver's).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimulatedJaw {
    /// Largest opening (rad).
    pub max_opening: f64,
    /// Fastest opening or closing (rad/s).
    pub max_rate: f64,
    /// Opening now (rad).
    pub opening: f64,
    /// Commanded opening (rad).
    pub command: f64,
    /// Something held between the jaws stops them closing below this opening (rad): a wire
    /// in the jaws stops them at [`HOLDING`](Self::HOLDING), and the encoder shows it.
    pub stop: Option<f64>,
    /// The torque the servo squeezes with when something stops the jaws short of their
    /// command (N m): its torque limit.
    pub grip_torque: f64,
    /// The torque the jaws' contacts put on their hinge now (N m, closing against them), as
    /// the world that holds them says ([`set_contact_torque`](SimulatedArm::set_contact_torque)).
    pub contact_torque: f64,
}

impl Default for SimulatedJaw {
    fn default() -> Self {
        let open = 60f64.to_radians();
        Self {
            max_opening: open,
            max_rate: 180f64.to_radians(),
            opening: open,
            command: open,
            stop: None,
            grip_torque: 0.1,
            contact_torque: 0.0,
        }
    }
}

impl SimulatedJaw {
    /// Opening below which the jaws hold what is between them (rad): a 0.4 mm wire 1 mm
    /// inside the jaws closes them to about 2°.
    pub const HOLDING: f64 = 0.035;

    /// Whether the jaws are closed enough to hold a needle.
    pub fn closed(&self) -> bool {
        self.opening <= Self::HOLDING
    }

    /// The torque the servo closes with (N m): its grip where a stop holds the jaws open of
    /// their command (the wire between them), else what their contacts push back with (a
    /// blade on the grape), 0 closing on nothing.
    pub fn effort(&self) -> f64 {
        let stopped = self
            .stop
            .is_some_and(|s| self.command < s && self.opening <= s + 1e-9);
        if stopped {
            self.grip_torque
        } else {
            self.contact_torque.clamp(0.0, self.grip_torque)
        }
    }

    fn advance(&mut self, dt: f64) -> f64 {
        let goal = self.command.max(self.stop.unwrap_or(0.0));
        let step = (goal - self.opening).clamp(-self.max_rate * dt, self.max_rate * dt);
        self.opening += step;
        if dt > 0.0 { step / dt } else { 0.0 }
    }
}

/// A simulated arm with a clock: commands are set-points, [`advance`](Self::advance) lets time
/// pass and solves the new shape.
#[derive(Clone, Debug)]
pub struct SimulatedArm {
    name: String,
    sim: ArmSim,
    command: Configuration,
    rate: ConfigurationRate,
    load: ArmLoad,
    /// Seconds simulated: the clock is this to the nearest ns (not a sum of rounded steps,
    /// which drifts from the twin's frame stamps by a third of a ns a period at 60 Hz).
    elapsed: f64,
    clock: Timestamp,
    jaw: Option<SimulatedJaw>,
    jaw_rate: f64,
}

impl SimulatedArm {
    /// An arm at `start` (within the joint limits) under `load`, solved once.
    pub fn new(
        name: &str,
        params: ArmParameters,
        start: Configuration,
        load: ArmLoad,
    ) -> Result<Self, SimError> {
        if !params.geometry.limits.contains(&start) {
            return Err(SimError::InvalidInput(format!(
                "start {start:?} is outside the joint limits"
            )));
        }
        let mut sim = ArmSim::new(params)?;
        sim.step(&start, None, 0.0, &load)?;
        Ok(Self {
            name: name.to_string(),
            sim,
            command: start,
            rate: ConfigurationRate::default(),
            load,
            elapsed: 0.0,
            clock: Timestamp(0),
            jaw: None,
            jaw_rate: 0.0,
        })
    }

    /// The instrument with a gripper.
    pub fn with_jaw(mut self, jaw: SimulatedJaw) -> Self {
        self.jaw = Some(jaw);
        self
    }

    /// The gripper, if the instrument has one (ground truth).
    pub fn jaw(&self) -> Option<&SimulatedJaw> {
        self.jaw.as_ref()
    }

    /// What is held between the jaws from now on (see [`SimulatedJaw::stop`]); nothing
    /// without a gripper.
    pub fn set_jaw_stop(&mut self, stop: Option<f64>) {
        if let Some(jaw) = self.jaw.as_mut() {
            jaw.stop = stop;
            // The jaws cannot close through the wire: a step that took them past it ends on it.
            if let Some(stop) = stop {
                jaw.opening = jaw.opening.max(stop);
            }
        }
    }

    /// The torque the jaws' contacts put on their hinge now (see
    /// [`SimulatedJaw::contact_torque`]); nothing without a gripper.
    pub fn set_contact_torque(&mut self, torque: f64) {
        if let Some(jaw) = self.jaw.as_mut() {
            jaw.contact_torque = torque;
        }
    }

    /// The external load.
    pub fn load(&self) -> &ArmLoad {
        &self.load
    }

    /// Change the external load from the next step on.
    pub fn set_load(&mut self, load: ArmLoad) {
        self.load = load;
    }

    /// Change the external load and solve this step's shape again under it (the clock, the
    /// command and the actuators stay): how a load that depends on where the tip is gets
    /// found within one step.
    pub fn resolve_load(&mut self, load: ArmLoad) -> Result<&ArmState, SimError> {
        self.sim.resolve(&load)?;
        self.load = load;
        Ok(self.sim.state().expect("solved"))
    }

    /// Let `dt` seconds pass: integrate the commanded rate (clamped to the limits) and solve.
    pub fn advance(&mut self, dt: f64) -> Result<&ArmState, SimError> {
        if !(dt.is_finite() && dt >= 0.0) {
            return Err(SimError::InvalidInput(format!(
                "time step must be finite and ≥ 0, got {dt}"
            )));
        }
        let limits = self.sim.params().geometry.limits;
        let next = limits.clamp(&Configuration::from_vector(
            self.command.as_vector() + self.rate.0 * dt,
        ));
        self.sim.step(&next, None, dt, &self.load)?;
        self.command = next;
        if let Some(jaw) = self.jaw.as_mut() {
            self.jaw_rate = jaw.advance(dt);
        }
        self.elapsed += dt;
        self.clock = Timestamp((self.elapsed * 1e9).round() as u64);
        Ok(self.sim.state().expect("stepped"))
    }

    /// Swap the plant for `params` (another stiffness, no mismatch…) where the arm stands:
    /// the actuators start again without backlash memory and the shape is solved at once.
    pub fn set_params(&mut self, params: ArmParameters) -> Result<(), SimError> {
        let mut sim = ArmSim::new(params)?;
        sim.step(&self.command, None, 0.0, &self.load)?;
        self.sim = sim;
        Ok(())
    }

    /// The simulator (ground truth).
    pub fn sim(&self) -> &ArmSim {
        &self.sim
    }
}

impl ManipulatorDriver for SimulatedArm {
    fn name(&self) -> &str {
        &self.name
    }

    /// The encoders: the actuator-side configuration the arm was commanded to, not the shape.
    fn measured_js(&mut self) -> Result<JointState, DriverError> {
        Ok(JointState {
            stamp: self.clock,
            position: self.command,
            velocity: Some(self.rate),
        })
    }

    fn servo_jp(&mut self, goal: &Configuration) -> Result<(), DriverError> {
        check_position_command(&self.sim.params().geometry.limits, goal)?;
        self.command = *goal;
        self.rate = ConfigurationRate::default();
        Ok(())
    }

    fn servo_jv(&mut self, rate: &ConfigurationRate) -> Result<(), DriverError> {
        if !rate.0.iter().all(|v| v.is_finite()) {
            return Err(DriverError::NonFinite { what: "servo_jv" });
        }
        self.rate = *rate;
        Ok(())
    }

    /// Ground truth `tc_T_tip` of the simulation (true trocar frame).
    fn measured_cp(&mut self) -> Result<Option<Pose>, DriverError> {
        Ok(self.sim.state().map(|s| s.tc_t_tip()))
    }

    fn jaw_measured_js(&mut self) -> Result<Option<JawState>, DriverError> {
        Ok(self.jaw.map(|j| JawState {
            stamp: self.clock,
            position: j.opening,
            velocity: Some(self.jaw_rate),
            effort: Some(j.effort()),
        }))
    }

    fn jaw_servo_jp(&mut self, angle: f64) -> Result<(), DriverError> {
        let Some(jaw) = self.jaw.as_mut() else {
            return Err(DriverError::Unsupported("jaw/servo_jp"));
        };
        if !angle.is_finite() {
            return Err(DriverError::NonFinite {
                what: "jaw/servo_jp",
            });
        }
        if !(0.0..=jaw.max_opening).contains(&angle) {
            return Err(DriverError::OutOfLimits(format!(
                "jaw/servo_jp {:.1}° outside 0–{:.1}°",
                angle.to_degrees(),
                jaw.max_opening.to_degrees()
            )));
        }
        jaw.command = angle;
        Ok(())
    }
}

#[cfg(test)]
mod jaw_tests {
    use super::*;
    use crate::manipulator::params::ArmParameters;

    #[test]
    fn the_jaw_closes_at_its_rate_refuses_bad_commands_and_is_absent_by_default() {
        let start = Configuration::new(0.0, 0.03, 0.3, 0.0, 0.2, 0.0);
        let params = ArmParameters::default();
        let mut bare =
            SimulatedArm::new("bare", params.clone(), start, ArmLoad::default()).unwrap();
        assert_eq!(bare.jaw_measured_js().unwrap(), None);
        assert_eq!(
            bare.jaw_servo_jp(0.0),
            Err(DriverError::Unsupported("jaw/servo_jp"))
        );
        let mut arm = SimulatedArm::new("arm", params, start, ArmLoad::default())
            .unwrap()
            .with_jaw(SimulatedJaw::default());
        arm.jaw_servo_jp(0.0).unwrap();
        // 60° at 180°/s: a third of a second.
        for _ in 0..10 {
            arm.advance(1.0 / 60.0).unwrap();
        }
        let j = arm.jaw_measured_js().unwrap().unwrap();
        assert!(
            (j.position - 30f64.to_radians()).abs() < 1e-9,
            "{}",
            j.position.to_degrees()
        );
        assert!((j.velocity.unwrap() + 180f64.to_radians()).abs() < 1e-9);
        assert!(!arm.jaw().unwrap().closed());
        for _ in 0..11 {
            arm.advance(1.0 / 60.0).unwrap();
        }
        assert!(arm.jaw().unwrap().closed());
        assert_eq!(arm.jaw().unwrap().opening, 0.0);
        // A wire between the jaws stops them at the holding opening; the encoder shows it.
        arm.jaw_servo_jp(0.2).unwrap();
        for _ in 0..10 {
            arm.advance(1.0 / 60.0).unwrap();
        }
        arm.set_jaw_stop(Some(SimulatedJaw::HOLDING));
        arm.jaw_servo_jp(0.0).unwrap();
        for _ in 0..10 {
            arm.advance(1.0 / 60.0).unwrap();
        }
        let j = arm.jaw_measured_js().unwrap().unwrap();
        assert!((j.position - SimulatedJaw::HOLDING).abs() < 1e-12);
        assert!(arm.jaw().unwrap().closed());
        assert!(matches!(
            arm.jaw_servo_jp(f64::NAN),
            Err(DriverError::NonFinite { .. })
        ));
        assert!(matches!(
            arm.jaw_servo_jp(2.0),
            Err(DriverError::OutOfLimits(_))
        ));
        assert!(matches!(
            arm.jaw_servo_jp(-0.1),
            Err(DriverError::OutOfLimits(_))
        ));
    }

    #[test]
    fn the_jaw_reports_its_grip_on_a_stop_and_its_contacts_otherwise() {
        let start = Configuration::new(0.0, 0.03, 0.3, 0.0, 0.2, 0.0);
        let mut arm = SimulatedArm::new("arm", ArmParameters::default(), start, ArmLoad::default())
            .unwrap()
            .with_jaw(SimulatedJaw::default());
        let effort = |arm: &mut SimulatedArm| arm.jaw_measured_js().unwrap().unwrap().effort;
        // Open and closing on nothing: no effort.
        assert_eq!(effort(&mut arm), Some(0.0));
        arm.jaw_servo_jp(0.0).unwrap();
        arm.advance(1.0 / 60.0).unwrap();
        assert_eq!(effort(&mut arm), Some(0.0));
        // A wire between the jaws stops them at 2°: commanded shut, the servo squeezes at its
        // grip.
        arm.set_jaw_stop(Some(SimulatedJaw::HOLDING));
        for _ in 0..30 {
            arm.advance(1.0 / 60.0).unwrap();
        }
        let grip = SimulatedJaw::default().grip_torque;
        assert_eq!(effort(&mut arm), Some(grip));
        // Commanded open past the stop, the jaws leave it: nothing squeezed.
        arm.jaw_servo_jp(0.5).unwrap();
        arm.advance(1.0 / 60.0).unwrap();
        assert_eq!(effort(&mut arm), Some(0.0));
        // Free of stops, a blade pressing the grape: the contacts' torque, at most the grip.
        arm.set_jaw_stop(None);
        arm.set_contact_torque(0.02);
        assert_eq!(effort(&mut arm), Some(0.02));
        arm.set_contact_torque(1.0);
        assert_eq!(effort(&mut arm), Some(grip));
    }
}
