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
use ctwin_controller::Pose;
use ctwin_controller::camera::StereoRig;
use ctwin_controller::driver::{JawState, JointState as MeasuredJoints, Timestamp};
use ctwin_controller::kinematics::JointLimits;
use std::collections::BTreeMap;
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};
use zenoh::Wait;
use zenoh::sample::SampleKind;

mod drivers;

pub use drivers::{RemoteManipulator, RemoteStereoSource};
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
