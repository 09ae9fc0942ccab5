//! The twin as a robot process (`ctwin serve`): its simulated arms and rendered endoscope
//! behind hil's [`RobotProcess`], on the twin's own clock, its ground truth on the twin-only
//! topics (each tip's, and a suture's task world: needle, grasps, forces, damage).

use super::{build_twin, occluder_in_frame};
use crate::record::SutureTruth;
use crate::spec::LoopSpec;
use ctwin_controller::Pose;
use ctwin_controller::driver::{ManipulatorDriver, StereoFrameSource, Timestamp};
use ctwin_hil::server::RobotProcess;
use ctwin_twin::{GroundTruth, Twin};

/// The twin of one scenario, served.
pub struct TwinRobot<'a> {
    spec: &'a LoopSpec,
    twin: Twin,
}

impl<'a> TwinRobot<'a> {
    /// The twin of `spec`, its arms settled at their first targets (a suture's task world
    /// included, though its task runs on the controller's side).
    pub fn new(spec: &'a LoopSpec) -> anyhow::Result<Self> {
        let (twin, _) = build_twin(spec)?;
        Ok(Self { spec, twin })
    }

    /// The twin (ground truth, for logs).
    pub fn twin(&self) -> &Twin {
        &self.twin
    }
}

impl RobotProcess for TwinRobot<'_> {
    fn arm_count(&self) -> usize {
        self.twin.arms().len()
    }

    fn expose(&mut self) -> Result<(), String> {
        let k = self.twin.frame() as usize;
        self.twin
            .expose(occluder_in_frame(self.spec, k))
            .map_err(|e| e.to_string())
    }

    fn arm(&mut self, k: usize) -> &mut dyn ManipulatorDriver {
        self.twin
            .arm_driver(k)
            .expect("the server asks only for the layout's arms")
    }

    fn camera(&mut self) -> &mut dyn StereoFrameSource {
        self.twin.camera_mut()
    }

    fn stamp(&self) -> Timestamp {
        self.twin.stamp_of(self.twin.frame())
    }

    fn advance(&mut self) -> Result<(), String> {
        self.twin.advance().map_err(|e| e.to_string())
    }

    fn period(&self) -> std::time::Duration {
        std::time::Duration::from_secs_f64(self.spec.dt)
    }

    fn truth_cp(&self, k: usize) -> Option<Pose> {
        self.twin.arm_truth(k).ok().map(|t| t.tc_t_tip)
    }

    fn task_state(&self) -> Option<String> {
        SutureTruth::of(&self.twin).and_then(|t| serde_json::to_string(&t).ok())
    }
}
