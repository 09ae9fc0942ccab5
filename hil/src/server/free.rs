//! The robot running free, as a lab's rig does: its clock follows the wall clock, its arms'
//! states go out at their own rate, its cameras send frames as fast as they render (or at a
//! set rate), and nothing waits for the controller. Commands take effect when they arrive;
//! the watchdog still holds the arms when they stop.
//!
//! A camera on its own clock ([`RobotProcess::camera_on_own_clock`]) is shown every period's
//! world and sends each frame when it arrives on the robot's clock, in place of the frames
//! at a set rate.
//!
//! The twin's simulation and its renderer share this thread: the clock catches up with the
//! wall clock between frames, so while a frame renders (tens of ms on lavapipe) no state goes
//! out, and the states that follow jump by the periods the render took. A region request, when
//! one comes, is a hint: later frames cover those regions (a lab's camera ignores the topic and
//! sends whole frames; so does this one until a request comes).

use super::{Command, Inbound, OperatingMode, RobotProcess, RobotServer};
use crate::HilError;
use crate::msgs::{RegionRequest, RosMessage};
use ctwin_controller::driver::Timestamp;
use ctwin_geometry::camera::RectifiedCalibration;
use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::RecvTimeoutError;
use std::time::{Duration, Instant};

/// How often the operating state goes out while nothing changes it.
const STATUS_EVERY: Duration = Duration::from_millis(100);

/// The next time a thing due every `every` is due after `now`, on its own grid from `last`
/// (a late loop skips the beats it missed instead of bunching them).
fn next_beat(last: Instant, every: Duration, now: Instant) -> Instant {
    let mut next = last + every;
    if next <= now {
        let behind = (now - next).as_nanos() / every.as_nanos().max(1) + 1;
        next += every * behind as u32;
    }
    next
}

/// The free-running robot's clock and beats.
struct FreeClock {
    /// The wall-clock instant and the robot's stamp at the start: the robot's clock is the
    /// wall clock from there.
    started: Instant,
    start_stamp: Timestamp,
    period_ns: u64,
    state_every: Duration,
    /// The set frame rate's period (`None`: as fast as frames render).
    frame_every: Option<Duration>,
    next_state: Instant,
    next_frame: Instant,
    next_status: Instant,
    own_clock: bool,
}

impl FreeClock {
    /// Now on the robot's clock (ns).
    fn now_ns(&self) -> u64 {
        self.start_stamp.0 + self.started.elapsed().as_nanos() as u64
    }
}

/// What the free-running loop keeps between its passes.
#[derive(Default)]
struct FreeState {
    /// When the last motion command was taken (the watchdog counts from there).
    last_command: Option<Instant>,
    /// The latest region request: later frames cover its regions.
    hint: Option<RegionRequest>,
    /// Messages that arrived while the loop waited, handled on its next pass.
    early: VecDeque<Inbound>,
}

impl RobotServer {
    pub(super) fn serve_free(
        &mut self,
        robot: &mut dyn RobotProcess,
        calibration: &RectifiedCalibration,
        stop: &AtomicBool,
    ) -> Result<(), HilError> {
        let started = Instant::now();
        let mut clock = FreeClock {
            started,
            start_stamp: robot.stamp(),
            period_ns: robot.period().as_nanos().max(1) as u64,
            state_every: Duration::from_secs_f64(1.0 / self.config.state_rate_hz.max(1e-3)),
            frame_every: self
                .config
                .frame_rate_hz
                .map(|hz| Duration::from_secs_f64(1.0 / hz.max(1e-3))),
            next_state: started,
            next_frame: started,
            next_status: started,
            own_clock: robot.camera_on_own_clock(),
        };
        if clock.own_clock {
            robot.expose().map_err(HilError::Robot)?;
            self.publish_frame_with(robot, calibration, None, false)?;
        }
        let mut state = FreeState::default();
        while !stop.load(Ordering::Relaxed) {
            let stamp = robot.stamp();
            while let Some(m) = state
                .early
                .pop_front()
                .or_else(|| self.inbox.try_recv().ok())
            {
                self.take_free(robot, m, &clock, &mut state, stamp)?;
            }
            let silent = state
                .last_command
                .is_some_and(|t| t.elapsed() > self.config.watchdog);
            if self.mode == OperatingMode::Enabled && silent {
                self.watchdog_hold(robot, stamp)?;
            }
            self.catch_up(robot, calibration, &mut clock, state.hint.as_ref())?;
            let now = Instant::now();
            self.publish_due(robot, &mut clock, now)?;
            if !clock.own_clock && clock.frame_every.is_none_or(|_| now >= clock.next_frame) {
                // The state at the frame's own stamp goes out with it, once it has rendered (a
                // rig's state stream has one within a period of any frame; the twin's truth
                // must match a frame, also for a controller that joined while it rendered).
                robot.expose().map_err(HilError::Robot)?;
                self.publish_frame_with(robot, calibration, state.hint.as_ref(), true)?;
                if let Some(every) = clock.frame_every {
                    clock.next_frame = next_beat(clock.next_frame, every, Instant::now());
                }
                continue;
            }
            let wake = if clock.own_clock {
                // The next period, when the camera's next exposure or arrival may fall.
                Instant::now() + Duration::from_nanos(clock.period_ns)
            } else {
                clock.next_frame
            };
            let wake = clock.next_state.min(wake).min(clock.next_status);
            let wait = wake
                .saturating_duration_since(Instant::now())
                .min(Duration::from_millis(20));
            match self.inbox.recv_timeout(wait) {
                Ok(m) => state.early.push_back(m),
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => return Ok(()),
            }
        }
        Ok(())
    }

    /// One message, taken when it arrives: a motion command (its latency from the frame it
    /// answers measured on the robot's clock; the first enables the robot), a region hint, a
    /// reset or a state command.
    fn take_free(
        &mut self,
        robot: &mut dyn RobotProcess,
        m: Inbound,
        clock: &FreeClock,
        state: &mut FreeState,
        stamp: Timestamp,
    ) -> Result<(), HilError> {
        match m {
            Inbound::Command(k, command, payload, gid) => {
                let answered = self
                    .admit(k, command, gid)
                    .then(|| self.handle_command(robot, k, command, &payload))
                    .flatten();
                if let Some(t) = answered.filter(|_| command != Command::JawServoJp) {
                    // The frame's stamp on the robot's clock, which is the wall clock.
                    self.report
                        .command_latency_s
                        .push(clock.now_ns().saturating_sub(t.0) as f64 * 1e-9);
                }
                if answered.is_some() && command != Command::JawServoJp {
                    state.last_command = Some(Instant::now());
                    if self.mode != OperatingMode::Enabled {
                        self.set_mode(OperatingMode::Enabled, stamp)?;
                    }
                }
            }
            Inbound::Region(payload) => match RegionRequest::decode(&payload) {
                Ok(r) => state.hint = Some(r),
                Err(e) => self.drops.drop_payload("robot", "region_request", &e),
            },
            Inbound::Reset(payload) => {
                self.handle_reset(robot, &payload)?;
            }
            Inbound::StateCommand(k, payload) => {
                self.handle_state_command(k, &payload, stamp)?;
            }
        }
        Ok(())
    }

    /// The robot's clock to the wall clock, one period at a time. A camera on its own clock
    /// takes its exposures on it, whatever the state rate: it is shown every period's world
    /// and sends a frame once one arrives (its latency after mid-exposure, on the robot's
    /// clock); the states go on while the clock catches up after a render.
    fn catch_up(
        &mut self,
        robot: &mut dyn RobotProcess,
        calibration: &RectifiedCalibration,
        clock: &mut FreeClock,
        hint: Option<&RegionRequest>,
    ) -> Result<(), HilError> {
        let due = clock.now_ns();
        while robot.stamp().0 + clock.period_ns <= due {
            robot.advance().map_err(HilError::Robot)?;
            self.report.periods += 1;
            if clock.own_clock {
                let now = Instant::now();
                if now >= clock.next_state {
                    let stamp = robot.stamp();
                    self.publish_measured(robot, stamp, false)?;
                    clock.next_state = next_beat(clock.next_state, clock.state_every, now);
                }
                robot.expose().map_err(HilError::Robot)?;
                // Its frame goes out alone: the states of its instant went out when they
                // were due (a frame arriving late is not a state of now).
                self.publish_frame_with(robot, calibration, hint, false)?;
            }
        }
        Ok(())
    }

    /// The arms' states and operating states, when their beats are due at `now`.
    fn publish_due(
        &mut self,
        robot: &mut dyn RobotProcess,
        clock: &mut FreeClock,
        now: Instant,
    ) -> Result<(), HilError> {
        let stamp = robot.stamp();
        if now >= clock.next_state {
            self.publish_measured(robot, stamp, false)?;
            clock.next_state = next_beat(clock.next_state, clock.state_every, now);
        }
        if now >= clock.next_status {
            for k in 0..self.arms.len() {
                self.publish_operating_state(k, stamp)?;
            }
            clock.next_status = now + STATUS_EVERY;
        }
        Ok(())
    }
}
