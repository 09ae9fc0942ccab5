//! The lock-step serve (see the module docs of [`super`]): one period at a time, paced by
//! the controller's region requests and commands.

use super::{Inbound, OperatingMode, RobotProcess, RobotServer};
use crate::HilError;
use crate::msgs::{RegionRequest, RosMessage};
use crate::{convert, server::Command};
use ctwin_geometry::camera::RectifiedCalibration;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

impl RobotServer {
    pub(super) fn serve(
        &mut self,
        robot: &mut dyn RobotProcess,
        calibration: &RectifiedCalibration,
        stop: &AtomicBool,
    ) -> Result<(), HilError> {
        let n = self.arms.len();
        // When the controller last completed a period: its next region request follows its
        // commands at once, so the watchdog counts from there; the commands answering a frame
        // are counted from the frame.
        let mut answered_at: Option<Instant> = None;
        let mut last_whole: Option<Instant> = None;
        'period: while !stop.load(Ordering::Relaxed) {
            robot.expose().map_err(HilError::Robot)?;
            let mut exposed = true;
            let stamp = robot.stamp();
            self.publish_state(robot, stamp)?;
            let mut frame_sent = false;
            // A camera on its own clock exposed at this period's instant already (a second
            // exposure would be a second frame); each period is answered once, with its
            // frame or with none.
            let own_clock = robot.camera_on_own_clock();
            let mut told_none = false;
            let mut answered = vec![false; n];
            let since = match (self.mode, answered_at) {
                (OperatingMode::Enabled, Some(at)) => at,
                _ => Instant::now(),
            };
            let mut deadline = since + self.config.watchdog;
            let mut request = self.pending_region.take();
            while !answered.iter().all(|a| *a) {
                if let Some(r) = request.take() {
                    let has_it =
                        !r.first && convert::timestamp(&r.header).is_ok_and(|t| t >= stamp);
                    if (frame_sent && has_it) || told_none {
                        // The client has this period's answer: the request is for the next.
                        self.pending_region = Some(r);
                    } else {
                        if !exposed && !own_clock {
                            robot.expose().map_err(HilError::Robot)?;
                        }
                        let sent = self.publish_frame(robot, calibration, Some(&r))?;
                        if !sent && own_clock {
                            // Nothing has arrived by this period: say so, so that the
                            // controller goes on without a frame, as it does in process.
                            self.publish_no_frame(stamp)?;
                            told_none = true;
                        }
                        exposed = false;
                        frame_sent = sent;
                        deadline = Instant::now() + self.config.watchdog;
                    }
                }
                match self.next_inbound(deadline, stop) {
                    None if stop.load(Ordering::Relaxed) => return Ok(()),
                    None => {
                        // The controller is silent: hold, and wait on at this stamp (the
                        // twin's clock runs only with its controller), telling the world.
                        if self.mode == OperatingMode::Enabled {
                            self.watchdog_hold(robot, stamp)?;
                        }
                        self.publish_state(robot, stamp)?;
                        let due =
                            last_whole.is_none_or(|t| t.elapsed() >= self.config.idle_frame_period);
                        if answered_at.is_some() && due && !own_clock {
                            if !exposed {
                                robot.expose().map_err(HilError::Robot)?;
                            }
                            self.publish_frame(robot, calibration, None)?;
                            exposed = false;
                            frame_sent = true;
                            last_whole = Some(Instant::now());
                        }
                        deadline = Instant::now() + self.config.watchdog;
                    }
                    Some(Inbound::StateCommand(k, payload)) => {
                        self.handle_state_command(k, &payload, stamp)?;
                    }
                    Some(Inbound::Reset(payload)) => {
                        if self.handle_reset(robot, &payload)? {
                            // Back at the start: the period begins afresh at the new stamp,
                            // and a request made before the reset is void.
                            self.pending_region = None;
                            continue 'period;
                        }
                    }
                    Some(Inbound::Region(payload)) => match RegionRequest::decode(&payload) {
                        Ok(r) => request = Some(r),
                        Err(e) => self.drops.drop_payload("robot", "region_request", &e),
                    },
                    Some(Inbound::Command(k, command, payload, gid)) => {
                        if let Some(t) = self
                            .admit(k, command, gid)
                            .then(|| self.handle_command(robot, k, command, &payload))
                            .flatten()
                            && t >= stamp
                            && command != Command::JawServoJp
                        {
                            answered[k] = true;
                        }
                    }
                }
            }
            answered_at = Some(Instant::now());
            self.set_mode(OperatingMode::Enabled, stamp)?;
            robot.advance().map_err(HilError::Robot)?;
            self.report.periods += 1;
        }
        Ok(())
    }
}
