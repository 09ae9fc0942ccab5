//! The simulated arm behind the controller's [`ManipulatorDriver`] trait, so the controller
//! drives the simulator exactly as it would drive hardware.

use super::arm::{ArmLoad, ArmSim, ArmState};
use super::params::ArmParameters;
use crate::SimError;
use ctwin_controller::driver::{JointState, ManipulatorDriver, Timestamp, check_position_command};
use ctwin_controller::kinematics::{Configuration, ConfigurationRate};
use ctwin_controller::{DriverError, Pose};

/// A simulated arm with a clock: commands are set-points, [`advance`](Self::advance) lets time
/// pass and solves the new shape.
#[derive(Clone, Debug)]
pub struct SimulatedArm {
    name: String,
    sim: ArmSim,
    command: Configuration,
    rate: ConfigurationRate,
    load: ArmLoad,
    clock: Timestamp,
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
            clock: Timestamp(0),
        })
    }

    /// Change the external load from the next step on.
    pub fn set_load(&mut self, load: ArmLoad) {
        self.load = load;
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
        self.clock = Timestamp(self.clock.0 + (dt * 1e9).round() as u64);
        Ok(self.sim.state().expect("stepped"))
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
}
