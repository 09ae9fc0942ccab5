//! The controller's side: a robot over Zenoh as the controller's driver traits, so that the
//! identical control cycle runs on it.
//!
//! What arrives is decoded on Zenoh's threads into the latest state per topic (a payload that
//! does not decode is logged and dropped); the drivers read it. Each command is stamped with
//! the stamp of the last frame delivered to the cycle (the state it answers: see the server's
//! lock-step). The robot is watched through its node's liveliness token: when it goes (the
//! process ended, the link broke, or it went silent for the link lease of
//! [`LINK_LEASE_MS`](crate::node::LINK_LEASE_MS)), or when no frame comes within
//! [`ClientConfig::frame_timeout`], the robot is lost: every driver call then fails, so the
//! cycle stops commanding, and [`RobotClient::lost`] says why.

use crate::HilError;
use crate::convert;
use crate::layout::{RobotLayout, arm, camera};
use crate::msgs::{
    CameraInfo, Image, JointState, OperatingState, PoseStamped, RegionRequest, RosMessage,
};
use crate::node::{DropLog, Endpoints, RosNode, RosPublisher, RosSubscription, open_session};
use ctwin_controller::DriverError;
use ctwin_controller::Pose;
use ctwin_controller::camera::StereoRig;
use ctwin_controller::driver::{
    JawState, JointState as MeasuredJoints, ManipulatorDriver, StereoFrame, StereoFrameSource,
    Timestamp, check_position_command,
};
use ctwin_controller::kinematics::{Configuration, ConfigurationRate, JointLimits};
use ctwin_controller::tracker::grey::Rect;
use std::collections::BTreeMap;
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};
use zenoh::Wait;
use zenoh::sample::SampleKind;

/// The controller side's settings.
#[derive(Clone, Debug, PartialEq)]
pub struct ClientConfig {
    /// ROS domain.
    pub domain: u32,
    /// How long to look for the robot before giving up (1.5 s).
    pub find_timeout: Duration,
    /// How long the first frame may take (the robot's renderer warms up; 30 s).
    pub first_frame_timeout: Duration,
    /// How long any later frame, or a state, may take before the robot counts as lost while
    /// its link is alive (a robot whose link dies is lost within the link lease, 400 ms; this
    /// catches a robot that answers keep-alives but sends nothing: 2 s).
    pub frame_timeout: Duration,
}

impl Default for ClientConfig {
    fn default() -> Self {
        Self {
            domain: 0,
            find_timeout: Duration::from_millis(1500),
            first_frame_timeout: Duration::from_secs(30),
            frame_timeout: Duration::from_secs(2),
        }
    }
}

#[derive(Default)]
struct Lens {
    image: Option<Image>,
    info: Option<CameraInfo>,
}

#[derive(Default)]
struct ArmState {
    js: Option<MeasuredJoints>,
    jaw: Option<JawState>,
    cp: Option<Pose>,
    /// The last few truths, oldest first.
    truth: std::collections::VecDeque<(Timestamp, Pose)>,
    operating_state: Option<String>,
}

#[derive(Default)]
struct Shared {
    arms: Vec<ArmState>,
    /// Frames being assembled, by stamp (ns): both lenses' image and camera info.
    frames: BTreeMap<u64, [Lens; 2]>,
    robot_seen: bool,
    lost: Option<String>,
    /// The stamp of the last frame delivered to the cycle.
    last_frame: Option<Timestamp>,
    bytes_received: u64,
    frame_bytes_received: u64,
}

/// Frames being assembled that are kept at most: a lens whose parts never all come must not
/// grow the map.
const FRAMES_KEPT: usize = 8;

fn trim_frames(frames: &mut BTreeMap<u64, [Lens; 2]>) {
    while frames.len() > FRAMES_KEPT {
        frames.pop_first();
    }
}

struct Link {
    shared: Mutex<Shared>,
    changed: Condvar,
}

impl Link {
    fn lock(&self) -> MutexGuard<'_, Shared> {
        self.shared.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn update(&self, f: impl FnOnce(&mut Shared)) {
        f(&mut self.lock());
        self.changed.notify_all();
    }

    /// Wait until `ready` gives a value, the robot is lost, or `deadline`.
    fn wait_for<T>(
        &self,
        deadline: Instant,
        mut ready: impl FnMut(&mut Shared) -> Option<T>,
    ) -> Result<T, String> {
        let mut s = self.lock();
        loop {
            if let Some(why) = &s.lost {
                return Err(why.clone());
            }
            if let Some(v) = ready(&mut s) {
                return Ok(v);
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(String::new());
            }
            s = self
                .changed
                .wait_timeout(s, deadline - now)
                .unwrap_or_else(|p| p.into_inner())
                .0;
        }
    }

    fn lose(&self, why: String) {
        self.update(|s| {
            s.lost.get_or_insert(why);
        });
    }
}

struct ArmCommands {
    servo_jp: RosPublisher<JointState>,
    servo_jv: RosPublisher<JointState>,
    jaw_servo_jp: RosPublisher<JointState>,
}

/// A connection to one robot process.
pub struct RobotClient {
    node: RosNode,
    layout: RobotLayout,
    config: ClientConfig,
    endpoint: String,
    link: Arc<Link>,
    drops: Arc<DropLog>,
    commands: Vec<Arc<ArmCommands>>,
    region: Arc<RosPublisher<RegionRequest>>,
    _subscriptions: Vec<RosSubscription>,
    _liveliness: zenoh::pubsub::Subscriber<()>,
}

fn decode_into<M: RosMessage>(
    link: &Arc<Link>,
    drops: &Arc<DropLog>,
    topic: String,
    camera: bool,
    apply: impl Fn(&mut Shared, M) -> Result<(), crate::cdr::CdrError> + Send + Sync + 'static,
) -> impl Fn(Vec<u8>) + Send + Sync + 'static {
    let (link, drops) = (link.clone(), drops.clone());
    move |payload: Vec<u8>| {
        let n = payload.len() as u64;
        let result = M::decode(&payload).and_then(|m| {
            let mut s = link.lock();
            s.bytes_received += n;
            if camera {
                s.frame_bytes_received += n;
            }
            apply(&mut s, m)
        });
        match result {
            Ok(()) => link.changed.notify_all(),
            Err(e) => drops.drop_payload("controller", &topic, &e),
        }
    }
}

impl RobotClient {
    /// Connect to the robot of `layout` at `endpoint` (`tcp/127.0.0.1:7447`) and wait, at most
    /// [`ClientConfig::find_timeout`], until it is there: its node token and a state of every
    /// arm. Nobody there is [`HilError::NoRobot`].
    pub fn connect(
        endpoint: &str,
        layout: RobotLayout,
        config: ClientConfig,
    ) -> Result<Self, HilError> {
        let started = Instant::now();
        let session = open_session(&Endpoints {
            listen: Vec::new(),
            connect: vec![endpoint.to_string()],
        })?;
        let node = RosNode::new(session, config.domain, layout.controller_node())?;
        let n = layout.arms().len();
        let link = Arc::new(Link {
            shared: Mutex::new(Shared {
                arms: (0..n).map(|_| ArmState::default()).collect(),
                ..Shared::default()
            }),
            changed: Condvar::new(),
        });
        let drops = DropLog::new();
        let mut subs = Vec::new();
        for k in 0..n {
            let t = layout.arm_topic(k, arm::MEASURED_JS);
            subs.push(node.subscribe::<JointState>(
                &t,
                decode_into(&link, &drops, t.clone(), false, move |s, m: JointState| {
                    s.arms[k].js = Some(MeasuredJoints {
                        stamp: convert::timestamp(&m.header)?,
                        position: convert::configuration(&m)?,
                        velocity: convert::optional_rate(&m)?,
                    });
                    Ok(())
                }),
            )?);
            let t = layout.arm_topic(k, arm::JAW_MEASURED_JS);
            subs.push(node.subscribe::<JointState>(
                &t,
                decode_into(&link, &drops, t.clone(), false, move |s, m: JointState| {
                    let (position, velocity) = convert::jaw_opening(&m)?;
                    s.arms[k].jaw = Some(JawState {
                        stamp: convert::timestamp(&m.header)?,
                        position,
                        velocity,
                    });
                    Ok(())
                }),
            )?);
            let t = layout.arm_topic(k, arm::MEASURED_CP);
            subs.push(node.subscribe::<PoseStamped>(
                &t,
                decode_into(&link, &drops, t.clone(), false, move |s, m: PoseStamped| {
                    s.arms[k].cp = Some(convert::pose(&m)?);
                    Ok(())
                }),
            )?);
            let t = layout.truth_topic(k);
            subs.push(node.subscribe::<PoseStamped>(
                &t,
                decode_into(&link, &drops, t.clone(), false, move |s, m: PoseStamped| {
                    let truths = &mut s.arms[k].truth;
                    truths.push_back((convert::timestamp(&m.header)?, convert::pose(&m)?));
                    while truths.len() > FRAMES_KEPT {
                        truths.pop_front();
                    }
                    Ok(())
                }),
            )?);
            let t = layout.arm_topic(k, arm::OPERATING_STATE);
            subs.push(node.subscribe::<OperatingState>(
                &t,
                decode_into(
                    &link,
                    &drops,
                    t.clone(),
                    false,
                    move |s, m: OperatingState| {
                        s.arms[k].operating_state = Some(m.state);
                        Ok(())
                    },
                ),
            )?);
        }
        for lens in 0..2 {
            let t = layout.camera_topic(camera::IMAGE[lens]);
            subs.push(node.subscribe::<Image>(
                &t,
                decode_into(&link, &drops, t.clone(), true, move |s, m: Image| {
                    let stamp = convert::timestamp(&m.header)?.0;
                    if s.last_frame.is_none_or(|l| stamp > l.0) {
                        s.frames.entry(stamp).or_default()[lens].image = Some(m);
                        trim_frames(&mut s.frames);
                    }
                    Ok(())
                }),
            )?);
            let t = layout.camera_topic(camera::INFO[lens]);
            subs.push(node.subscribe::<CameraInfo>(
                &t,
                decode_into(&link, &drops, t.clone(), true, move |s, m: CameraInfo| {
                    let stamp = convert::timestamp(&m.header)?.0;
                    if s.last_frame.is_none_or(|l| stamp > l.0) {
                        s.frames.entry(stamp).or_default()[lens].info = Some(m);
                        trim_frames(&mut s.frames);
                    }
                    Ok(())
                }),
            )?);
        }
        let token = RosNode::node_token_pattern(config.domain, &layout.robot_node());
        let watch = link.clone();
        let liveliness = node
            .session()
            .liveliness()
            .declare_subscriber(token.clone())
            .history(true)
            .callback(move |sample| match sample.kind() {
                SampleKind::Put => watch.update(|s| s.robot_seen = true),
                SampleKind::Delete => watch.update(|s| {
                    s.lost.get_or_insert_with(|| {
                        "the robot's node left the network (its process ended or the link broke)"
                            .into()
                    });
                }),
            })
            .wait()
            .map_err(|e| HilError::Transport(format!("liveliness {token}: {e}")))?;
        let mut commands = Vec::new();
        for k in 0..n {
            commands.push(Arc::new(ArmCommands {
                servo_jp: node.publisher(&layout.arm_topic(k, arm::SERVO_JP))?,
                servo_jv: node.publisher(&layout.arm_topic(k, arm::SERVO_JV))?,
                jaw_servo_jp: node.publisher(&layout.arm_topic(k, arm::JAW_SERVO_JP))?,
            }));
        }
        let region = Arc::new(node.publisher(&layout.camera_topic(camera::REGION_REQUEST))?);
        let found = link.wait_for(started + config.find_timeout, |s| {
            (s.robot_seen && s.arms.iter().all(|a| a.js.is_some())).then_some(())
        });
        if found.is_err() {
            return Err(HilError::NoRobot {
                endpoint: endpoint.to_string(),
                namespace: layout.namespace().to_string(),
                waited_s: started.elapsed().as_secs_f64(),
            });
        }
        Ok(Self {
            node,
            layout,
            config,
            endpoint: endpoint.to_string(),
            link,
            drops,
            commands,
            region,
            _subscriptions: subs,
            _liveliness: liveliness,
        })
    }

    /// Arm `k`'s driver (joint limits, if given, are checked before a position command is
    /// sent; the robot checks its own again).
    pub fn manipulator(&self, k: usize, limits: Option<JointLimits>) -> Option<RemoteManipulator> {
        Some(RemoteManipulator {
            name: self.layout.arms().get(k)?.clone(),
            k,
            link: self.link.clone(),
            commands: self.commands[k].clone(),
            limits,
            timeout: self.config.frame_timeout,
        })
    }

    /// The endoscope, read with `rig` (the tracker's calibration; its frame size must be the
    /// robot's).
    pub fn stereo_source(&self, rig: StereoRig) -> RemoteStereoSource {
        RemoteStereoSource {
            rig,
            link: self.link.clone(),
            region: self.region.clone(),
            asked: false,
            sequence: 0,
            first_timeout: self.config.first_frame_timeout,
            timeout: self.config.frame_timeout,
            last_pixels: None,
        }
    }

    /// Arm `k`'s true `tc_T_tip` at `stamp` from the twin-only topic (a robot that is not a
    /// twin never sends one; the last few are kept).
    pub fn truth_at(&self, k: usize, stamp: Timestamp) -> Option<Pose> {
        let s = self.link.lock();
        s.arms
            .get(k)?
            .truth
            .iter()
            .find(|(t, _)| *t == stamp)
            .map(|(_, p)| *p)
    }

    /// Whether the robot has sent any ground truth (it is a twin).
    pub fn has_truth(&self) -> bool {
        self.link.lock().arms.iter().any(|a| !a.truth.is_empty())
    }

    /// Wait until arm `k` reports a state stamped after `after` (the robot moved on), at most
    /// `timeout`.
    pub fn wait_measured_after(
        &self,
        k: usize,
        after: Timestamp,
        timeout: Duration,
    ) -> Result<MeasuredJoints, HilError> {
        self.link
            .wait_for(Instant::now() + timeout, |s| {
                s.arms.get(k)?.js.filter(|js| js.stamp > after)
            })
            .map_err(|why| {
                HilError::RobotLost(if why.is_empty() {
                    format!("no state after {} ns within {timeout:?}", after.0)
                } else {
                    why
                })
            })
    }

    /// Arm `k`'s last `operating_state`.
    pub fn operating_state(&self, k: usize) -> Option<String> {
        self.link.lock().arms.get(k)?.operating_state.clone()
    }

    /// Why the robot counts as lost, once it does.
    pub fn lost(&self) -> Option<String> {
        self.link.lock().lost.clone()
    }

    /// Payloads that did not decode.
    pub fn dropped(&self) -> u64 {
        self.drops.dropped()
    }

    /// Payload bytes received that decoded.
    pub fn bytes_received(&self) -> u64 {
        self.link.lock().bytes_received
    }

    /// Of those, images and camera infos.
    pub fn frame_bytes_received(&self) -> u64 {
        self.link.lock().frame_bytes_received
    }

    /// The layout.
    pub fn layout(&self) -> &RobotLayout {
        &self.layout
    }

    /// Where the robot is.
    pub fn endpoint(&self) -> &str {
        &self.endpoint
    }

    /// The Zenoh session id.
    pub fn zid(&self) -> String {
        self.node.session().zid().to_string()
    }
}

fn lost_error(why: String) -> DriverError {
    DriverError::Device(format!("robot lost: {why}"))
}

/// One arm over the transport.
pub struct RemoteManipulator {
    name: String,
    k: usize,
    link: Arc<Link>,
    commands: Arc<ArmCommands>,
    limits: Option<JointLimits>,
    timeout: Duration,
}

impl RemoteManipulator {
    /// The stamp commands carry: that of the last frame delivered (the state they answer).
    fn command_stamp(&self) -> Result<Timestamp, DriverError> {
        let s = self.link.lock();
        if let Some(why) = &s.lost {
            return Err(lost_error(why.clone()));
        }
        Ok(s.last_frame.unwrap_or_default())
    }

    fn send(
        &self,
        publisher: &RosPublisher<JointState>,
        m: &JointState,
    ) -> Result<(), DriverError> {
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

    /// The state published with the last frame delivered (waited for, at most the frame
    /// timeout).
    fn measured_js(&mut self) -> Result<MeasuredJoints, DriverError> {
        let k = self.k;
        let deadline = Instant::now() + self.timeout;
        self.link
            .wait_for(deadline, |s| {
                let js = s.arms[k].js?;
                (s.last_frame.is_none_or(|f| js.stamp >= f)).then_some(js)
            })
            .map_err(|why| {
                let why = if why.is_empty() {
                    format!(
                        "no measured_js from {} within {:?}",
                        self.name, self.timeout
                    )
                } else {
                    why
                };
                self.link.lose(why.clone());
                lost_error(why)
            })
    }

    fn servo_jp(&mut self, goal: &Configuration) -> Result<(), DriverError> {
        match &self.limits {
            Some(l) => check_position_command(l, goal)?,
            None if !goal.is_finite() => return Err(DriverError::NonFinite { what: "servo_jp" }),
            None => {}
        }
        let stamp = self.command_stamp()?;
        let m = convert::joint_state(stamp, Some(goal.as_vector()), None);
        self.send(&self.commands.servo_jp, &m)
    }

    fn servo_jv(&mut self, rate: &ConfigurationRate) -> Result<(), DriverError> {
        if !rate.0.iter().all(|v| v.is_finite()) {
            return Err(DriverError::NonFinite { what: "servo_jv" });
        }
        let stamp = self.command_stamp()?;
        let m = convert::joint_state(stamp, None, Some(&rate.0));
        self.send(&self.commands.servo_jv, &m)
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
        self.send(&self.commands.jaw_servo_jp, &m)
    }
}

/// The endoscope over the transport.
pub struct RemoteStereoSource {
    rig: StereoRig,
    link: Arc<Link>,
    region: Arc<RosPublisher<RegionRequest>>,
    asked: bool,
    sequence: u64,
    first_timeout: Duration,
    timeout: Duration,
    last_pixels: Option<[(Rect, Vec<u8>); 2]>,
}

impl RemoteStereoSource {
    /// Both lenses' pixels of the last frame delivered (region, `mono8` bytes), for
    /// recordings.
    pub fn last_pixels(&self) -> Option<&[(Rect, Vec<u8>); 2]> {
        self.last_pixels.as_ref()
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
        let first = self.link.lock().last_frame.is_none();
        let timeout = if first {
            self.first_timeout
        } else {
            self.timeout
        };
        let parts = self
            .link
            .wait_for(Instant::now() + timeout, |s| {
                let stamp = s
                    .frames
                    .iter()
                    .find(|(_, l)| l.iter().all(|l| l.image.is_some() && l.info.is_some()))
                    .map(|(t, _)| *t)?;
                let mut lenses = s.frames.remove(&stamp)?;
                s.frames.retain(|t, _| *t > stamp);
                s.last_frame = Some(Timestamp(stamp));
                let take = |l: &mut Lens| (l.image.take(), l.info.take());
                Some((stamp, take(&mut lenses[0]), take(&mut lenses[1])))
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
        let (stamp, (Some(li), Some(lc)), (Some(ri), Some(rc))) = parts else {
            return Ok(None);
        };
        let grey = |i: &Image, c: &CameraInfo| convert::grey_image(i, c);
        let (left, right) = match (grey(&li, &lc), grey(&ri, &rc)) {
            (Ok(l), Ok(r)) => (l, r),
            (Err(e), _) | (_, Err(e)) => {
                eprintln!("controller: dropped the frame of {stamp} ns: {e}");
                return Ok(None);
            }
        };
        let frame = StereoFrame::new(Timestamp(stamp), self.sequence, left, right)?;
        self.sequence += 1;
        self.last_pixels = Some([
            (*frame.left().rect(), li.data),
            (*frame.right().rect(), ri.data),
        ]);
        Ok(Some(frame))
    }
}
