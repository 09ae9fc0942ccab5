//! What the robot publishes: each arm's state and operating state, and the stereo frames
//! the controller asked for.

use super::{ImagePublisher, OperatingMode, RobotProcess, RobotServer};
use crate::HilError;
use crate::convert;
use crate::msgs::{OperatingState, PoseWithCovarianceStamped, RegionRequest, StringStamped};
use ctwin_controller::driver::Timestamp;
use ctwin_geometry::camera::RectifiedCalibration;
use ctwin_geometry::grey::Rect;

impl RobotServer {
    pub(super) fn publish_operating_state(
        &self,
        k: usize,
        stamp: Timestamp,
    ) -> Result<(), HilError> {
        let crtk = self.crtk[k];
        // A CRTK arm not yet enabled is DISABLED whatever the server's own mode; once enabled
        // it follows that mode (PAUSED until commands come, ENABLED while they do).
        let state = if crtk.enabled {
            self.mode
        } else {
            OperatingMode::Disabled
        };
        self.arms[k].operating_state.send(&OperatingState {
            header: convert::header(stamp, ""),
            state: state.as_str().into(),
            is_homed: crtk.homed,
            is_busy: state == OperatingMode::Enabled,
        })
    }

    pub(super) fn publish_state(
        &mut self,
        robot: &mut dyn RobotProcess,
        stamp: Timestamp,
    ) -> Result<(), HilError> {
        self.publish_measured(robot, stamp, true)
    }

    /// Each arm's measured state (joints, jaw, `measured_cp`, the twin's truth) at `stamp`,
    /// and its operating state when `with_status`.
    pub(super) fn publish_measured(
        &mut self,
        robot: &mut dyn RobotProcess,
        stamp: Timestamp,
        with_status: bool,
    ) -> Result<(), HilError> {
        for k in 0..self.arms.len() {
            let truth = robot.truth_cp(k);
            let topics = &self.arms[k];
            // The joints go last: a client that has an arm's `measured_js` of a period has the
            // rest of that arm's state (marker, jaw, `measured_cp`, truth): a session keeps
            // its order.
            if let Some(m) = robot.tracked_marker(k) {
                let pose = convert::pose_stamped(stamp, "ll", &m.ll_t_wm);
                topics.tracker_covariance.send(&PoseWithCovarianceStamped {
                    header: pose.header.clone(),
                    position: pose.position,
                    orientation: pose.orientation,
                    covariance: m.covariance(),
                })?;
                topics.tracker_pose.send(&pose)?;
            }
            let driver = robot.arm(k);
            let js = driver
                .measured_js()
                .map_err(|e| HilError::Robot(format!("measured_js: {e}")))?;
            if let Ok(Some(jaw)) = driver.jaw_measured_js() {
                topics.jaw.send(&convert::jaw_state_with_effort(
                    stamp,
                    jaw.position,
                    jaw.velocity,
                    jaw.effort,
                ))?;
            }
            if let Ok(Some(cp)) = driver.measured_cp() {
                topics
                    .measured_cp
                    .send(&convert::pose_stamped(stamp, "tc", &cp))?;
            }
            if let Some(t) = truth {
                topics.truth.send(&convert::pose_stamped(stamp, "tc", &t))?;
            }
            topics.measured_js.send(&convert::joint_state_as(
                self.layout.joint_names(k),
                stamp,
                Some(js.position.as_vector()),
                js.velocity.as_ref().map(|v| &v.0),
            ))?;
            if with_status {
                self.publish_operating_state(k, stamp)?;
            }
        }
        if let Some(state) = robot.task_state() {
            self.task_state.send(&StringStamped {
                header: convert::header(stamp, "world"),
                string: state,
            })?;
        }
        Ok(())
    }

    /// Render and publish one stereo frame: the request's regions, or whole frames. False
    /// when the camera had none to give (its own clock's next frame has not arrived).
    pub(super) fn publish_frame(
        &mut self,
        robot: &mut dyn RobotProcess,
        calibration: &RectifiedCalibration,
        request: Option<&RegionRequest>,
    ) -> Result<bool, HilError> {
        self.publish_frame_with(robot, calibration, request, false)
    }

    /// Tell a lock-step controller that the period of `stamp` has no frame (see
    /// [`crate::layout::NO_FRAME`]).
    pub(super) fn publish_no_frame(&mut self, stamp: Timestamp) -> Result<(), HilError> {
        self.report.periods_without_frame += 1;
        self.no_frame.send(&StringStamped {
            header: convert::header(stamp, "ll"),
            string: String::new(),
        })
    }

    /// The same; with `with_state`, each arm's state at the frame's stamp goes out after the
    /// frame rendered and before its images (free-running: the state of the frame's instant,
    /// which a controller that joined while it rendered has not heard yet).
    pub(super) fn publish_frame_with(
        &mut self,
        robot: &mut dyn RobotProcess,
        calibration: &RectifiedCalibration,
        request: Option<&RegionRequest>,
        with_state: bool,
    ) -> Result<bool, HilError> {
        let camera = robot.camera();
        let (w, h) = (
            calibration.left.width as i32,
            calibration.left.height as i32,
        );
        let whole = Rect {
            x0: 0,
            y0: 0,
            x1: w,
            y1: h,
        };
        let parts = |lens: &[crate::msgs::RegionOfInterest]| -> Vec<Rect> {
            let rects: Vec<Rect> = lens.iter().filter_map(convert::rect_of).collect();
            if rects.is_empty() { vec![whole] } else { rects }
        };
        let regions = match request {
            Some(r) => [parts(&r.left), parts(&r.right)],
            None => [vec![whole], vec![whole]],
        };
        let is_whole = regions.iter().all(|p| p.len() == 1 && p[0] == whole);
        camera.request_region_parts(&regions);
        let frame = match camera.next_stereo_frame() {
            Ok(Some(f)) => f,
            Ok(None) => return Ok(false),
            Err(e) => return Err(HilError::Robot(format!("camera: {e}"))),
        };
        let left_stamp = frame.stamp();
        if with_state {
            self.publish_measured(robot, left_stamp, false)?;
        }
        let right_stamp = Timestamp(left_stamp.0 + self.config.lens_offset.as_nanos() as u64);
        for (lens, (grey, frame_id, cal, stamp)) in [
            (frame.left(), "ll", &calibration.left, left_stamp),
            (frame.right(), "rl", &calibration.right, right_stamp),
        ]
        .into_iter()
        .enumerate()
        {
            self.infos[lens].send(&convert::camera_info(stamp, frame_id, cal, grey.rect()))?;
            let encoding_failed =
                |e: crate::encoding::EncodingError| HilError::Robot(e.to_string());
            match &self.images[lens] {
                ImagePublisher::Raw(p, encoding) => p.send(
                    &convert::encoded_image(stamp, frame_id, grey, *encoding)
                        .map_err(encoding_failed)?,
                )?,
                ImagePublisher::Compressed(p, compression) => p.send(
                    &convert::compressed_image(stamp, frame_id, grey, *compression)
                        .map_err(encoding_failed)?,
                )?,
            }
        }
        self.report.frames += 1;
        if is_whole {
            self.report.whole_frames += 1;
        }
        Ok(true)
    }
}
