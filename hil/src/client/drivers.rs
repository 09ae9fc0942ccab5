//! The controller's drivers over the transport: each arm's [`ManipulatorDriver`] and the
//! endoscope's [`StereoFrameSource`], on the client's shared link.

use super::pairing::pick_pair;
use super::{ArmCommands, Lens, LensImage, Link, Shared};
use crate::convert;
use crate::msgs::{CameraInfo, JointState, RegionRequest};
use crate::node::RosPublisher;
use crate::robot_config::CommandKind;
use ctwin_controller::DriverError;
use ctwin_controller::driver::{
    JawState, JointState as MeasuredJoints, ManipulatorDriver, StereoFrame, StereoFrameSource,
    Timestamp, check_position_command,
};
use ctwin_controller::kinematics::{Configuration, ConfigurationRate, JointLimits};
use ctwin_geometry::Pose;
use ctwin_geometry::camera::StereoRig;
use ctwin_geometry::grey::{GreyImage, Rect};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Take the next stereo pair from what has come: `Some(Some(pair))` a pair (the oldest
/// complete one in lock-step, the newest free-running, older ones counted as dropped),
/// `Some(None)` a lock-step twin's notice that this period has no frame (each notice answers
/// one request, so one not `consumed` yet is this period's), `None` nothing yet.
fn take_pair(
    s: &mut Shared,
    slop_ns: u64,
    lock_step: bool,
    consumed: &mut Option<Timestamp>,
) -> Option<Option<(u64, Lens, Lens)>> {
    let no_frame = lock_step
        && s.no_frame_at
            .is_some_and(|t| consumed.is_none_or(|c| t > c));
    let complete = |lens: usize| -> Vec<u64> {
        s.lenses[lens]
            .iter()
            .filter(|(_, l)| l.complete())
            .map(|(t, _)| *t)
            .collect()
    };
    let Some((l, r)) = pick_pair(&complete(0), &complete(1), slop_ns, !lock_step) else {
        return no_frame.then(|| {
            *consumed = s.no_frame_at;
            None
        });
    };
    let left = s.lenses[0].remove(&l)?;
    let right = s.lenses[1].remove(&r)?;
    let older = s.lenses[0].range(..l).filter(|(_, x)| x.complete()).count();
    s.frames_dropped += older as u64;
    s.lenses[0].retain(|t, _| *t > l);
    s.lenses[1].retain(|t, _| *t > r);
    s.last_frame = Some(Timestamp(l));
    Some(Some((l, left, right)))
}

fn lost_error(why: String) -> DriverError {
    DriverError::Device(format!("robot lost: {why}"))
}

/// One arm over the transport.
pub struct RemoteManipulator {
    pub(super) name: String,
    pub(super) joint_names: [String; 6],
    pub(super) k: usize,
    pub(super) link: Arc<Link>,
    pub(super) commands: Arc<ArmCommands>,
    pub(super) limits: Option<JointLimits>,
    pub(super) timeout: Duration,
    /// Until the first command: how long a state may take (the first frames are whole, and
    /// behind a router a whole frame takes a while).
    pub(super) first_timeout: Duration,
    pub(super) commanded: bool,
    pub(super) lock_step: bool,
    pub(super) command: CommandKind,
    /// With `servo_jp`: the reference the rates have integrated, at its stamp, and the rate
    /// commanded then.
    pub(super) reference: Option<(Timestamp, Configuration, ConfigurationRate)>,
    /// The newest joint state handed to the cycle's history so far.
    pub(super) handed: Option<Timestamp>,
}

impl RemoteManipulator {
    /// The position reference at `stamp`: the last one moved on at its rate, or (the first
    /// command, or after a position command) the measured position.
    fn reference_at(&self, stamp: Timestamp) -> Result<Configuration, DriverError> {
        match self.reference {
            Some((t, q, rate)) if stamp >= t => {
                let dt = (stamp.0 - t.0) as f64 * 1e-9;
                Ok(Configuration::from_vector(q.as_vector() + rate.0 * dt))
            }
            _ => {
                let s = self.link.lock();
                s.arms[self.k]
                    .js
                    .map(|js| js.position)
                    .ok_or_else(|| lost_error("no measured_js to start servo_jp from".into()))
            }
        }
    }

    /// The stamp commands carry: that of the last frame delivered (the state they answer);
    /// lock-step, that of the period they answer, when newer.
    /// An arm that says it is `DISABLED` or in `FAULT` takes no command: the robot counts as
    /// lost, with its state as the reason.
    fn command_stamp(&self) -> Result<Timestamp, DriverError> {
        let s = self.link.lock();
        if let Some(why) = &s.lost {
            return Err(lost_error(why.clone()));
        }
        if let Some(state @ ("DISABLED" | "FAULT")) = s.arms[self.k].operating_state.as_deref() {
            let why = format!("{} is {state}", self.name);
            drop(s);
            self.link.lose(why.clone());
            return Err(lost_error(why));
        }
        let frame = s.last_frame.unwrap_or_default();
        if self.lock_step {
            // Lock-step, a command answers its period: the period's state is as new as its
            // frame, or newer when the camera runs on its own clock and the last frame came
            // periods ago (the robot goes on once each arm has answered the period).
            let period = s.arms[self.k].js.map_or(frame, |js| js.stamp);
            return Ok(frame.max(period));
        }
        Ok(frame)
    }

    fn send(
        &mut self,
        publisher: &RosPublisher<JointState>,
        m: &JointState,
    ) -> Result<(), DriverError> {
        self.commanded = true;
        publisher.send(m).map_err(|e| {
            self.link.lose(e.to_string());
            lost_error(e.to_string())
        })
    }
}

impl ManipulatorDriver for RemoteManipulator {
    fn name(&self) -> &str {
        &self.name
    }

    /// Lock-step, the state of the period of the last frame delivered; free-running, the
    /// newest (waited for, at most the frame timeout, when none has come).
    fn measured_js(&mut self) -> Result<MeasuredJoints, DriverError> {
        let k = self.k;
        let timeout = if self.commanded {
            self.timeout
        } else {
            self.first_timeout
        };
        let deadline = Instant::now() + timeout;
        let lock_step = self.lock_step;
        self.link
            .wait_for(deadline, |s| {
                if lock_step {
                    let js = s.arms[k].js?;
                    return s.last_frame.is_none_or(|f| js.stamp >= f).then_some(js);
                }
                // Free-running, the newest: now. The cycle judges each frame against the
                // states it was handed ([`Self::joint_states_heard`]) at the frame's own
                // stamp, and no state is waited for that will never come.
                s.arms[k].js
            })
            .map_err(|why| {
                let why = if why.is_empty() {
                    format!("no measured_js from {} within {timeout:?}", self.name)
                } else {
                    why
                };
                self.link.lose(why.clone());
                lost_error(why)
            })
    }

    /// Every state heard since the last call (from the first one heard, before any cycle:
    /// the robot's bring-up), within the 2 s the link keeps.
    fn joint_states_heard(&mut self) -> Vec<MeasuredJoints> {
        let handed = self.handed;
        let heard: Vec<MeasuredJoints> = self.link.lock().arms[self.k]
            .js_history
            .iter()
            .filter(|js| handed.is_none_or(|h| js.stamp > h))
            .copied()
            .collect();
        if let Some(last) = heard.last() {
            self.handed = Some(last.stamp);
        }
        heard
    }

    fn servo_jp(&mut self, goal: &Configuration) -> Result<(), DriverError> {
        match &self.limits {
            Some(l) => check_position_command(l, goal)?,
            None if !goal.is_finite() => return Err(DriverError::NonFinite { what: "servo_jp" }),
            None => {}
        }
        let stamp = self.command_stamp()?;
        self.reference = None;
        let m = convert::joint_state_as(&self.joint_names, stamp, Some(goal.as_vector()), None);
        let commands = self.commands.clone();
        self.send(&commands.servo_jp, &m)
    }

    /// The controller's rate as the robot takes it: `servo_jv`, or (a robot with position
    /// servoing only) `servo_jp` with the position the rates reach at the command's stamp and
    /// the rate as its velocity feed-forward.
    fn servo_jv(&mut self, rate: &ConfigurationRate) -> Result<(), DriverError> {
        if !rate.0.iter().all(|v| v.is_finite()) {
            return Err(DriverError::NonFinite { what: "servo_jv" });
        }
        let stamp = self.command_stamp()?;
        if self.command == CommandKind::ServoJv {
            let m = convert::joint_state_as(&self.joint_names, stamp, None, Some(&rate.0));
            let commands = self.commands.clone();
            return self.send(&commands.servo_jv, &m);
        }
        let position = self.reference_at(stamp)?;
        if let Some(l) = &self.limits {
            check_position_command(l, &position)?;
        }
        self.reference = Some((stamp, position, *rate));
        let m = convert::joint_state_as(
            &self.joint_names,
            stamp,
            Some(position.as_vector()),
            Some(&rate.0),
        );
        let commands = self.commands.clone();
        self.send(&commands.servo_jp, &m)
    }

    fn measured_cp(&mut self) -> Result<Option<Pose>, DriverError> {
        Ok(self.link.lock().arms[self.k].cp)
    }

    fn jaw_measured_js(&mut self) -> Result<Option<JawState>, DriverError> {
        Ok(self.link.lock().arms[self.k].jaw)
    }

    fn jaw_servo_jp(&mut self, angle: f64) -> Result<(), DriverError> {
        if !angle.is_finite() {
            return Err(DriverError::NonFinite {
                what: "jaw/servo_jp",
            });
        }
        let stamp = self.command_stamp()?;
        let m = convert::jaw_state(stamp, angle, None);
        let commands = self.commands.clone();
        self.send(&commands.jaw_servo_jp, &m)
    }
}

/// The endoscope over the transport.
pub struct RemoteStereoSource {
    pub(super) rig: StereoRig,
    pub(super) link: Arc<Link>,
    pub(super) region: Arc<RosPublisher<RegionRequest>>,
    pub(super) asked: bool,
    pub(super) sequence: u64,
    pub(super) first_timeout: Duration,
    pub(super) timeout: Duration,
    pub(super) sync_slop_ns: u64,
    pub(super) lock_step: bool,
    /// Free-running: how long a cycle waits for a new frame ([`super::ClientConfig`]).
    pub(super) cycle_period: Option<Duration>,
    /// When the last frame was delivered (free-running with a cycle period: the robot is
    /// lost once none has come for the frame timeout).
    pub(super) last_frame_at: Option<Instant>,
    /// When the source was made: the first frame's timeout counts from there.
    pub(super) created_at: Instant,
    /// The stamp of the last no-frame notice taken as a period's answer.
    pub(super) no_frame_consumed: Option<Timestamp>,
    pub(super) last_pixels: Option<[(Rect, Vec<u8>); 2]>,
}

impl RemoteStereoSource {
    /// Both lenses' pixels of the last frame delivered (region, `mono8` bytes), for
    /// recordings.
    pub fn last_pixels(&self) -> Option<&[(Rect, Vec<u8>); 2]> {
        self.last_pixels.as_ref()
    }

    /// This frame's timeout (the first frame's is longer), when the robot counts as lost
    /// without one, and how long this cycle waits (a cycle period cuts the wait short).
    fn deadlines(&self) -> (Duration, Instant, Instant) {
        let first = self.link.lock().last_frame.is_none();
        let timeout = if first {
            self.first_timeout
        } else {
            self.timeout
        };
        let lost_at = match (self.cycle_period, self.last_frame_at) {
            (Some(_), Some(at)) => at + timeout,
            (Some(_), None) => self.created_at + timeout,
            (None, _) => Instant::now() + timeout,
        };
        let deadline = match self.cycle_period {
            Some(period) => lost_at.min(Instant::now() + period),
            None => lost_at,
        };
        (timeout, lost_at, deadline)
    }

    /// The frame of a pair taken at `stamp`: both lenses as grey (a pair whose pixels do not
    /// convert is counted as refused and skipped), their bytes kept for the recording.
    fn frame_of(
        &mut self,
        stamp: u64,
        left: Lens,
        right: Lens,
    ) -> Result<Option<StereoFrame>, DriverError> {
        let (Some(li), Some(lc), Some(ri), Some(rc)) =
            (left.image, left.info, right.image, right.info)
        else {
            return Ok(None);
        };
        let grey = |i: &LensImage, c: &CameraInfo| match i {
            LensImage::Raw(m) => convert::grey_image(m, c),
            LensImage::Compressed(m) => convert::grey_compressed(m, c),
        };
        let (left, right) = match (grey(&li, &lc), grey(&ri, &rc)) {
            (Ok(l), Ok(r)) => (l, r),
            (Err(e), _) | (_, Err(e)) => {
                self.link.lock().frames_refused += 1;
                eprintln!("controller: dropped the frame of {stamp} ns: {e}");
                return Ok(None);
            }
        };
        let frame = StereoFrame::new(Timestamp(stamp), self.sequence, left, right)?;
        self.sequence += 1;
        let bytes = |i: LensImage, g: &GreyImage| match i {
            LensImage::Raw(m) if m.encoding == "mono8" && m.step == m.width => m.data,
            _ => g
                .data()
                .iter()
                .map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8)
                .collect(),
        };
        self.last_pixels = Some([
            (*frame.left().rect(), bytes(li, frame.left())),
            (*frame.right().rect(), bytes(ri, frame.right())),
        ]);
        Ok(Some(frame))
    }

    /// Clamp a rectangle into the frame as the robot's camera does (at least one pixel).
    fn clamp(&self, r: &Rect) -> Rect {
        let (w, h) = (self.rig.left.width as i32, self.rig.left.height as i32);
        let x0 = r.x0.clamp(0, w - 1);
        let y0 = r.y0.clamp(0, h - 1);
        Rect {
            x0,
            y0,
            x1: r.x1.clamp(x0 + 1, w),
            y1: r.y1.clamp(y0 + 1, h),
        }
    }

    fn ask(&mut self, parts: &[Vec<Rect>; 2]) {
        // Free-running, the request is only a hint (a lab's camera sends whole frames and
        // nobody reads the topic; a free-running twin draws the regions asked for last): no
        // frame waits for it.
        let last = self.link.lock().last_frame;
        let lens = |p: &Vec<Rect>| {
            p.iter()
                .map(|r| convert::region_of(&self.clamp(r)))
                .collect::<Vec<_>>()
        };
        let request = RegionRequest {
            header: convert::header(last.unwrap_or_default(), ""),
            first: last.is_none(),
            left: lens(&parts[0]),
            right: lens(&parts[1]),
        };
        if let Err(e) = self.region.send(&request) {
            self.link.lose(e.to_string());
        }
        self.asked = true;
    }
}

impl StereoFrameSource for RemoteStereoSource {
    fn rig(&self) -> &StereoRig {
        &self.rig
    }

    fn request_regions(&mut self, regions: &[Rect; 2]) {
        self.ask(&regions.each_ref().map(|r| vec![*r]));
    }

    fn request_region_parts(&mut self, parts: &[Vec<Rect>; 2]) {
        self.ask(parts);
    }

    /// The next frame newer than the last: both lenses' image and camera info of one stamp.
    /// None within the timeout, or the robot gone: [`DriverError::Device`] ("robot lost").
    /// A frame whose parts disagree (sizes, encodings) is dropped and logged: `Ok(None)`.
    fn next_stereo_frame(&mut self) -> Result<Option<StereoFrame>, DriverError> {
        if !self.asked {
            self.ask(&[Vec::new(), Vec::new()]);
        }
        self.asked = false;
        let (timeout, lost_at, deadline) = self.deadlines();
        let (slop, lock_step) = (self.sync_slop_ns, self.lock_step);
        let mut consumed = self.no_frame_consumed;
        let parts = self
            .link
            .wait_for(deadline, |s| take_pair(s, slop, lock_step, &mut consumed))
            .or_else(|why| match why.is_empty() && Instant::now() < lost_at {
                // A period without a new frame: the cycle goes on without one.
                true => Ok(None),
                false => Err(why),
            })
            .map_err(|why| {
                let why = if why.is_empty() {
                    format!("no frame within {timeout:?}")
                } else {
                    why
                };
                self.link.lose(why.clone());
                lost_error(why)
            })?;
        self.no_frame_consumed = consumed;
        let Some((stamp, left, right)) = parts else {
            return Ok(None);
        };
        self.last_frame_at = Some(Instant::now());
        self.frame_of(stamp, left, right)
    }
}
