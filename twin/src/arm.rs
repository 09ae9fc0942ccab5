//! One simulated instrument of the twin: the Cosserat arm behind the driver trait, its mounting
//! (believed and true) and its wrist marker.

use crate::TwinError;
use ctwin_controller::kinematics::{Configuration, IkOptions, solve_ik};
use ctwin_geometry::Pose;
use ctwin_render::scene::{Instrument, MARKER_OFFSET, MarkerInstance};
use ctwin_sim::manipulator::{ArmLoad, ArmParameters, ArmState, SimulatedArm, SimulatedJaw};
use ctwin_sim::rod::Wrench;

/// `wm_T_tip` of the instrument the renderer draws (the marker 4.5 mm past `2e`).
pub fn wm_t_tip(params: &ArmParameters) -> Pose {
    Pose::translation_z(params.geometry.tip_offset - MARKER_OFFSET)
}

/// A simulated arm in the twin's world.
pub struct TwinArm {
    name: String,
    sim: SimulatedArm,
    marker_id: u32,
    world_t_tc: Pose,
    true_world_t_tc: Pose,
    wm_t_tip: Pose,
}

impl TwinArm {
    /// Arm `name` of `params` carrying marker `marker_id` under `load_kg`, settled at the
    /// nominal inverse kinematics of `first_target` (`tc_T_tip` in the believed trocar frame).
    pub fn new(
        name: &str,
        params: &ArmParameters,
        marker_id: u32,
        load_kg: f64,
        first_target: &Pose,
    ) -> Result<Self, TwinError> {
        let start = solve_ik(
            &params.geometry,
            first_target,
            &Configuration::default_start(),
            &IkOptions::default(),
        )?
        .configuration;
        let sim = SimulatedArm::new(name, params.clone(), start, ArmLoad::grams(load_kg * 1e3))?;
        Ok(Self {
            name: name.to_string(),
            sim,
            marker_id,
            world_t_tc: params.world_t_tc,
            true_world_t_tc: params.true_world_t_tc(),
            wm_t_tip: wm_t_tip(params),
        })
    }

    /// The arm's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The instrument with a gripper (the default [`SimulatedJaw`], open).
    pub fn with_gripper(mut self) -> Self {
        self.sim = self.sim.with_jaw(SimulatedJaw::default());
        self
    }

    /// The simulated arm (ground truth: its jaw, its load).
    pub fn sim(&self) -> &SimulatedArm {
        &self.sim
    }

    /// The wrench of a grasp at the tip (true trocar frame, about the tip), the shape of this
    /// step solved again under it (the task coupling's iterations).
    pub fn resolve_grasp_load(&mut self, wrench: Wrench) -> Result<(), TwinError> {
        let load = ArmLoad {
            tip_wrench: wrench,
            ..*self.sim.load()
        };
        self.sim.resolve_load(load)?;
        Ok(())
    }

    /// The tip mass (kg) from the next step on.
    pub fn set_tip_mass(&mut self, kg: f64) {
        let load = ArmLoad {
            tip_mass: kg,
            ..*self.sim.load()
        };
        self.sim.set_load(load);
    }

    /// Swap the plant (stiffness, mismatch, the true mounting) where the arm stands; the
    /// believed mounting stays the controller's.
    pub fn set_params(&mut self, params: &ArmParameters) -> Result<(), TwinError> {
        self.sim.set_params(params.clone())?;
        self.true_world_t_tc = params.true_world_t_tc();
        Ok(())
    }

    /// What the jaws hold between them from now on (see [`SimulatedJaw::stop`]).
    pub fn set_jaw_stop(&mut self, stop: Option<f64>) {
        self.sim.set_jaw_stop(stop);
    }

    /// The torque the jaws' contacts put on their hinge now (N m; see
    /// [`SimulatedJaw::contact_torque`]).
    pub fn set_jaw_contact_torque(&mut self, torque: f64) {
        self.sim.set_contact_torque(torque);
    }

    /// The simulated arm: the driver the controller commands.
    pub fn driver(&mut self) -> &mut SimulatedArm {
        &mut self.sim
    }

    /// The marker on its wrist.
    pub fn marker_id(&self) -> u32 {
        self.marker_id
    }

    /// `world_T_tc` as the controller believes it.
    pub fn world_t_tc(&self) -> &Pose {
        &self.world_t_tc
    }

    /// `world_T_tc` as it is (with the registration error).
    pub fn true_world_t_tc(&self) -> &Pose {
        &self.true_world_t_tc
    }

    /// `wm_T_tip`.
    pub fn wm_t_tip(&self) -> &Pose {
        &self.wm_t_tip
    }

    /// The solved shape (true trocar frame).
    pub fn state(&self) -> Result<&ArmState, TwinError> {
        self.sim
            .sim()
            .state()
            .ok_or(TwinError::Unsolved(self.name.clone()))
    }

    /// The true `tc_T_tip` in the believed trocar frame, where targets are given.
    pub fn true_tip(&self) -> Result<Pose, TwinError> {
        Ok(self.world_t_tc.inverse() * self.true_world_t_tc * self.state()?.tc_t_tip())
    }

    /// Let `dt` seconds pass.
    pub fn advance(&mut self, dt: f64) -> Result<(), TwinError> {
        self.sim.advance(dt)?;
        Ok(())
    }

    /// The instrument as the renderer draws it and its marker, world frame.
    pub fn instrument(&self) -> Result<(Instrument, MarkerInstance), TwinError> {
        let state = self.state()?;
        let to_world = self.true_world_t_tc;
        // The simulated centre line runs to the tip; the instrument's tube (and its spacer
        // disks) ends at the wrist, which carries the marker.
        let end = state
            .centerline
            .iter()
            .enumerate()
            .min_by(|a, b| {
                let d = |p: &Pose| (p.translation - state.frames.tc_t_2e.translation).norm();
                d(a.1).total_cmp(&d(b.1))
            })
            .map_or(0, |(i, _)| i);
        let mut centerline: Vec<Pose> = state.centerline[..end]
            .iter()
            .map(|p| to_world * *p)
            .collect();
        centerline.push(to_world * state.frames.tc_t_2e);
        let (mut instrument, world_t_wm) = Instrument::with_marker(
            &self.sim.sim().params().geometry,
            centerline,
            to_world * state.frames.tc_t_2e,
            to_world * state.frames.tc_t_tip,
        );
        instrument.jaw_opening = self.sim.jaw().map_or(0.0, |j| j.opening);
        Ok((
            instrument,
            MarkerInstance {
                id: self.marker_id,
                world_t_wm,
            },
        ))
    }
}
