//! The lock-step serve (see the module docs of [`super`]): one period at a time, paced by
//! the controller's region requests and commands.

use super::{Inbound, OperatingMode, RobotProcess, RobotServer};
use crate::HilError;
use crate::msgs::{RegionRequest, RosMessage};
use crate::{convert, server::Command};
use ctwin_controller::driver::Timestamp;
use ctwin_geometry::camera::RectifiedCalibration;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// One lock-step period as it is answered.
struct Period {
    /// The robot's stamp of this period.
    stamp: Timestamp,
    /// The camera has exposed at this period's instant and no frame has used the exposure.
    exposed: bool,
    /// This period's frame has gone out.
    frame_sent: bool,
    /// A camera on its own clock exposes by itself (a second exposure would be a second
    /// frame); each period is answered once, with its frame or with none.
    own_clock: bool,
    /// The controller was told this period has no frame.
    told_none: bool,
    /// Which arms have commanded for this period (the period ends when all have).
    answered: Vec<bool>,
    /// When the controller counts as silent.
    deadline: Instant,
}

impl RobotServer {
    pub(super) fn serve(
        &mut self,
        robot: &mut dyn RobotProcess,
        calibration: &RectifiedCalibration,
        stop: &AtomicBool,
    ) -> Result<(), HilError> {
        // When the controller last completed a period: its next region request follows its
        // commands at once, so the watchdog counts from there; the commands answering a frame
        // are counted from the frame.
        let mut answered_at: Option<Instant> = None;
        let mut last_whole: Option<Instant> = None;
        'period: while !stop.load(Ordering::Relaxed) {
            robot.expose().map_err(HilError::Robot)?;
            let stamp = robot.stamp();
            self.publish_state(robot, stamp)?;
            let since = match (self.mode, answered_at) {
                (OperatingMode::Enabled, Some(at)) => at,
                _ => Instant::now(),
            };
            let mut period = Period {
                stamp,
                exposed: true,
                frame_sent: false,
                own_clock: robot.camera_on_own_clock(),
                told_none: false,
                answered: vec![false; self.arms.len()],
                deadline: since + self.config.watchdog,
            };
            let mut request = self.pending_region.take();
            while !period.answered.iter().all(|a| *a) {
                if let Some(r) = request.take() {
                    self.answer_request(robot, calibration, &mut period, r)?;
                }
                match self.next_inbound(period.deadline, stop) {
                    None if stop.load(Ordering::Relaxed) => return Ok(()),
                    None => {
                        let idle = answered_at.is_some();
                        self.controller_silent(
                            robot,
                            calibration,
                            &mut period,
                            idle,
                            &mut last_whole,
                        )?;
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
                            period.answered[k] = true;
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

    /// A region request: answered with this period's frame (or, from a camera on its own
    /// clock with nothing new, with a notice of none), unless the client has this period's
    /// answer already; then it is for the next period and waits.
    fn answer_request(
        &mut self,
        robot: &mut dyn RobotProcess,
        calibration: &RectifiedCalibration,
        period: &mut Period,
        r: RegionRequest,
    ) -> Result<(), HilError> {
        let has_it = !r.first && convert::timestamp(&r.header).is_ok_and(|t| t >= period.stamp);
        if (period.frame_sent && has_it) || period.told_none {
            self.pending_region = Some(r);
            return Ok(());
        }
        if !period.exposed && !period.own_clock {
            robot.expose().map_err(HilError::Robot)?;
        }
        let sent = self.publish_frame(robot, calibration, Some(&r))?;
        if !sent && period.own_clock {
            // Nothing has arrived by this period: say so, so that the controller goes on
            // without a frame, as it does in process.
            self.publish_no_frame(period.stamp)?;
            period.told_none = true;
        }
        period.exposed = false;
        period.frame_sent = sent;
        period.deadline = Instant::now() + self.config.watchdog;
        Ok(())
    }

    /// The controller is silent: hold, and wait on at this stamp (the twin's clock runs only
    /// with its controller), telling the world: the state, and once the controller has run a
    /// period (`idle`), a whole frame every idle-frame period for whoever watches.
    fn controller_silent(
        &mut self,
        robot: &mut dyn RobotProcess,
        calibration: &RectifiedCalibration,
        period: &mut Period,
        idle: bool,
        last_whole: &mut Option<Instant>,
    ) -> Result<(), HilError> {
        if self.mode == OperatingMode::Enabled {
            self.watchdog_hold(robot, period.stamp)?;
        }
        self.publish_state(robot, period.stamp)?;
        let due = last_whole.is_none_or(|t| t.elapsed() >= self.config.idle_frame_period);
        if idle && due && !period.own_clock {
            if !period.exposed {
                robot.expose().map_err(HilError::Robot)?;
            }
            self.publish_frame(robot, calibration, None)?;
            period.exposed = false;
            period.frame_sent = true;
            *last_whole = Some(Instant::now());
        }
        period.deadline = Instant::now() + self.config.watchdog;
        Ok(())
    }
}
