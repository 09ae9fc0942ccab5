//! Bringing a robot up before the first cycle: its calibration from the wire, and a CRTK arm
//! enabled and homed.

use super::{RobotClient, Shared};
use crate::HilError;
use crate::convert;
use crate::layout::arm;
use crate::msgs::{RegionRequest, StringStamped};
use ctwin_controller::driver::Timestamp;
use ctwin_geometry::camera::StereoRig;
use std::time::{Duration, Instant};

/// How long a bring-up command is given before it is sent again (then twice as long each
/// time): longer than a CRTK arm takes to answer, shorter than a homing takes to give up.
pub const RESEND_AFTER: Duration = Duration::from_secs(1);

impl RobotClient {
    /// The rig of the robot's `camera_info` messages (the first pair within `timeout`; a
    /// lock-step robot sends them with its first frame, so one is asked for).
    pub fn camera_info_rig(&self, timeout: Duration) -> Result<StereoRig, HilError> {
        if self.config.lock_step {
            // A whole frame, as the first request of a run asks.
            let _ = self.region.send(&RegionRequest {
                header: convert::header(Timestamp::default(), ""),
                first: true,
                left: Vec::new(),
                right: Vec::new(),
            });
        }
        let infos = self
            .link
            .wait_for(Instant::now() + timeout, |s| {
                Some((s.latest_info[0].clone()?, s.latest_info[1].clone()?))
            })
            .map_err(|why| {
                HilError::RobotLost(if why.is_empty() {
                    format!("no camera_info on both lenses within {timeout:?}")
                } else {
                    why
                })
            })?;
        let topics = [self.layout.info_topic(0), self.layout.info_topic(1)];
        crate::ros_calibration::rig_of_camera_infos(&infos.0, &infos.1, topics)
            .map_err(|e| HilError::Refused(format!("the robot's camera_info: {e}")))
    }

    /// Bring arm `k` up as a CRTK arm wants: `state_command` `enable` once, wait for `ENABLED`
    /// (or `PAUSED`: enabled, holding until commands come), then `home` once, wait until it
    /// says it is homed; each within `timeout`. A command is sent again only after
    /// [`RESEND_AFTER`] without the state it asks for, and then after twice as long each time. An arm that does not get there is
    /// [`HilError::Refused`], naming the state it reached.
    pub fn enable_and_home(&self, k: usize, timeout: Duration) -> Result<(), HilError> {
        let arm_name = self.layout.arms()[k].clone();
        let send = |command: &str| {
            let stamp = self
                .link
                .lock()
                .arms
                .get(k)
                .and_then(|a| a.js.map(|js| js.stamp))
                .unwrap_or_default();
            self.commands[k].state_command.send(&StringStamped {
                header: convert::header(stamp, ""),
                string: command.into(),
            })
        };
        let enabled = |s: &Shared| {
            matches!(
                s.arms[k].operating_state.as_deref(),
                Some("ENABLED") | Some("PAUSED")
            )
        };
        let reached = |what: &str| {
            let s = self.link.lock();
            let a = &s.arms[k];
            HilError::Refused(format!(
                "{arm_name} did not {what} within {timeout:?}: it reached {} and {} (state_command on {})",
                a.operating_state.as_deref().unwrap_or("no operating_state"),
                if a.homed { "homed" } else { "not homed" },
                self.layout.arm_topic(k, arm::STATE_COMMAND)
            ))
        };
        // Each command is sent once, then its state watched; it is sent again only when the
        // arm has not got there within RESEND_AFTER, then after twice that, and so on (a
        // robot that subscribed late, through a router, still hears one; one whose homing
        // restarts on every `home` is given ever longer to finish).
        for (command, what, done) in [
            ("enable", "enable", &enabled as &dyn Fn(&Shared) -> bool),
            ("home", "home", &|s: &Shared| enabled(s) && s.arms[k].homed),
        ] {
            let deadline = Instant::now() + timeout;
            let mut wait = RESEND_AFTER;
            loop {
                send(command)?;
                let slice = (Instant::now() + wait).min(deadline);
                match self.link.wait_for(slice, |s| done(s).then_some(())) {
                    Ok(()) => break,
                    Err(why) if !why.is_empty() => return Err(HilError::RobotLost(why)),
                    Err(_) if Instant::now() >= deadline => return Err(reached(what)),
                    Err(_) => wait *= 2,
                }
            }
        }
        Ok(())
    }
}
