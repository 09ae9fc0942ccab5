//! The twin as a robot process (`ctwin serve`): its simulated arms and rendered endoscope
//! behind hil's [`RobotProcess`], on the twin's own clock, its ground truth on the twin-only
//! topics (each tip's, and a suture's task world: needle, grasps, forces, damage), a reset to
//! the scenario's start, and optionally ctwin's tracker on the robot's side
//! (`ctwin serve --tracker`), as an optical tracking system beside the robot.

pub mod reset;

use super::{build_twin, occluder_in_frame};
use crate::record::SutureTruth;
use crate::spec::LoopSpec;
use anyhow::Context;
use ctwin_controller::driver::{ManipulatorDriver, StereoFrameSource, Timestamp};
use ctwin_geometry::Pose;
use ctwin_hil::server::{RobotProcess, TrackedMarker};
use ctwin_tracker::MarkerPoseSource;
use ctwin_twin::{GroundTruth, Twin};

pub use reset::{ResetAnswer, ResetRequest};

/// The twin of one scenario, served.
pub struct TwinRobot {
    /// The scenario as served first: a reset starts from it again.
    base: LoopSpec,
    /// The scenario as it runs now (a reset's seed and load).
    spec: LoopSpec,
    twin: Twin,
    tracker: Option<RobotSideTracker>,
}

/// ctwin's tracker on the robot's side: it reads every exposure itself (its own regions) and
/// keeps the arms' markers of the last one.
struct RobotSideTracker {
    source: Box<dyn MarkerPoseSource>,
    last: Vec<Option<TrackedMarker>>,
}

impl TwinRobot {
    /// The twin of `spec`, its arms settled at their first targets (a suture's task world
    /// included, though its task runs on the controller's side).
    pub fn new(spec: &LoopSpec) -> anyhow::Result<Self> {
        let (twin, _) = build_twin(spec)?;
        Ok(Self {
            base: spec.clone(),
            spec: spec.clone(),
            twin,
            tracker: None,
        })
    }

    /// The same, with ctwin's tracker (or the scenario's registered marker source) reading
    /// each frame on the robot's side and publishing each arm's marker pose.
    pub fn with_tracker(mut self) -> anyhow::Result<Self> {
        if self.twin.camera_clock().is_some() {
            // The robot-side tracker reads each period's exposure and then exposes the same
            // scene again; a camera on its own clock has one exposure per its own period.
            anyhow::bail!(
                "the robot-side tracker (--tracker) reads a camera that exposes every period; this scenario's camera runs on its own clock ([camera] rate_hz): serve it without --tracker"
            );
        }
        self.tracker = Some(RobotSideTracker::new(&self.spec)?);
        Ok(self)
    }

    /// The twin (ground truth, for logs).
    pub fn twin(&self) -> &Twin {
        &self.twin
    }

    /// Read the exposure the twin holds with the robot-side tracker, then expose it again
    /// (same scene, same noise seed) for the frame the controller asks for.
    fn track_exposure(&mut self) -> Result<(), String> {
        let Some(tracker) = self.tracker.as_mut() else {
            return Ok(());
        };
        let parts = tracker.source.regions_wanted(&[]);
        let camera = self.twin.camera_mut();
        camera.request_region_parts(&parts);
        let frame = camera
            .next_stereo_frame()
            .map_err(|e| format!("the robot-side tracker's frame: {e}"))?;
        tracker.last = vec![None; self.twin.arms().len()];
        if let Some(frame) = frame {
            let poses = tracker
                .source
                .track(&frame, &[])
                .map_err(|e| format!("the robot-side tracker: {e}"))?;
            for (k, e) in poses.estimates.iter().enumerate().take(tracker.last.len()) {
                tracker.last[k] = e.ll_t_wm.map(|ll_t_wm| TrackedMarker {
                    ll_t_wm,
                    std: e.std,
                });
            }
        }
        Ok(())
    }

    fn expose_now(&mut self) -> Result<(), String> {
        let k = self.twin.frame() as usize;
        self.twin
            .expose(occluder_in_frame(&self.spec, k))
            .map_err(|e| e.to_string())
    }
}

impl RobotSideTracker {
    fn new(spec: &LoopSpec) -> anyhow::Result<Self> {
        let setups = super::arm_setups(spec)?;
        let designs: Vec<_> = setups.into_iter().map(|a| a.marker).collect();
        let source = ctwin_controller::plugin::build_marker_source(
            spec.marker_source.as_deref(),
            spec.tracker_rig.clone(),
            &designs,
            spec.tracker,
        )
        .context("the robot-side tracker")?;
        Ok(Self {
            source,
            last: vec![None; spec.arms.len()],
        })
    }
}

impl RobotProcess for TwinRobot {
    fn arm_count(&self) -> usize {
        self.twin.arms().len()
    }

    fn expose(&mut self) -> Result<(), String> {
        self.expose_now()?;
        if self.tracker.is_some() {
            self.track_exposure()?;
            self.expose_now()?;
        }
        Ok(())
    }

    fn camera_on_own_clock(&self) -> bool {
        self.twin.camera_clock().is_some()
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

    fn reset(&mut self, request: &str) -> Result<String, String> {
        let request = ResetRequest::parse(request)?;
        let spec = request.apply(&self.base)?;
        let (twin, setups) = build_twin(&spec).map_err(|e| format!("{e:#}"))?;
        let answer = ResetAnswer::of(&spec, &setups, twin.stamp_of(0), request.with_targets);
        self.twin = twin;
        self.spec = spec;
        if let Some(tracker) = self.tracker.as_mut() {
            tracker.source.reset();
            tracker.last.iter_mut().for_each(|m| *m = None);
        }
        serde_json::to_string(&answer).map_err(|e| e.to_string())
    }

    fn tracked_marker(&self, k: usize) -> Option<TrackedMarker> {
        self.tracker
            .as_ref()
            .and_then(|t| t.last.get(k).copied().flatten())
    }
}
