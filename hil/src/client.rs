//! The controller's side: a robot over Zenoh as the controller's driver traits, so that the
//! identical control cycle runs on it.
//!
//! What arrives is decoded on Zenoh's threads into the latest state per topic (a payload that
//! does not decode is logged and dropped); the drivers read it. Each command is stamped with
//! the stamp of the last frame delivered to the cycle (the state it answers: see the server's
//! lock-step). The robot is found by its arms' `measured_js` (a lab's arm need not be a node
//! named as ctwin's), and lost when its data stop: no frame or state within
//! [`ClientConfig::frame_timeout`] (through a router, Zenoh's own lease is the router's, a
//! minute, so only the data tell). When the robot announces ctwin's node token, its going (the
//! process ended, the link broke, or it went silent for the link lease of
//! [`LINK_LEASE_MS`](crate::node::LINK_LEASE_MS)) loses it at once. Once lost, every driver
//! call fails, so the cycle stops commanding, and [`RobotClient::lost`] says why.

use crate::HilError;
use crate::layout::{RobotLayout, arm};
use crate::msgs::{
    CameraInfo, CompressedImage, Image, JointState, RegionRequest, RosMessage, StringStamped,
};
use crate::node::{DropLog, Endpoints, RosNode, RosPublisher, RosSubscription, open_session_as};
use crate::robot_config::{CommandKind, TlsFiles, TransportMode};
use ctwin_controller::driver::{JawState, JointState as MeasuredJoints, Timestamp};
use ctwin_controller::kinematics::JointLimits;
use ctwin_geometry::Pose;
use ctwin_geometry::camera::StereoRig;
use std::collections::BTreeMap;
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};
use zenoh::Wait;
use zenoh::sample::SampleKind;

mod bring_up;
pub use bring_up::RESEND_AFTER;
mod drivers;
mod link;
mod listen;
mod state_waits;

use link::Link;
pub mod pairing;

pub use drivers::{RemoteManipulator, RemoteStereoSource};
/// The controller side's settings.
#[derive(Clone, Debug, PartialEq)]
pub struct ClientConfig {
    /// ROS domain.
    pub domain: u32,
    /// Peer to peer with the robot, or a client of a router (the endpoint is then the
    /// router's).
    pub mode: TransportMode,
    /// How long to look for the robot before giving up (1.5 s).
    pub find_timeout: Duration,
    /// How long the first frame may take (the robot's renderer warms up; 30 s).
    pub first_frame_timeout: Duration,
    /// How long any later frame, or a state, may take before the robot counts as lost while
    /// its link is alive (a robot whose link dies is lost within the link lease, 400 ms; this
    /// catches a robot that answers keep-alives but sends nothing: 2 s).
    pub frame_timeout: Duration,
    /// How far apart a stereo pair's stamps may be: zero, as one stereo head stamps both
    /// lenses; a few ms for two free-running camera nodes (the closest within it is taken).
    pub sync_slop: Duration,
    /// Lock-step (ask for each frame's regions, take frames in order) or free-running (ask
    /// for nothing, take the newest complete pair and drop older ones).
    pub lock_step: bool,
    /// Free-running: the longest a cycle waits for a new frame before it goes on without one
    /// (zero: it takes what has come, and the controller paces itself at its own period
    /// beside a slower camera, as in process); `None`: until a frame comes (the cycle runs
    /// at the camera's rate).
    pub cycle_period: Option<Duration>,
    /// Per arm, how the controller's rates are sent (`servo_jv` for an arm not listed).
    pub commands: Vec<CommandKind>,
    /// Mutual TLS (the endpoint is then a `quic/` or `tls/` one).
    pub tls: Option<TlsFiles>,
}

impl Default for ClientConfig {
    fn default() -> Self {
        Self {
            domain: 0,
            mode: TransportMode::Peer,
            find_timeout: Duration::from_millis(1500),
            first_frame_timeout: Duration::from_secs(30),
            frame_timeout: Duration::from_secs(2),
            sync_slop: Duration::ZERO,
            lock_step: true,
            cycle_period: None,
            commands: Vec::new(),
            tls: None,
        }
    }
}

/// One lens's image as it came: raw in some encoding, or compressed.
enum LensImage {
    Raw(Image),
    Compressed(CompressedImage),
}

#[derive(Default)]
struct Lens {
    image: Option<LensImage>,
    info: Option<CameraInfo>,
}

impl Lens {
    fn complete(&self) -> bool {
        self.image.is_some() && self.info.is_some()
    }
}

#[derive(Default)]
struct ArmState {
    js: Option<MeasuredJoints>,
    jaw: Option<JawState>,
    cp: Option<Pose>,
    /// The last two seconds of truths, oldest first.
    truth: std::collections::VecDeque<(Timestamp, Pose)>,
    operating_state: Option<String>,
    /// Whether the arm says it is homed.
    homed: bool,
    /// The last two seconds of states, oldest first (a free-running robot's state at a frame's
    /// stamp).
    js_history: std::collections::VecDeque<MeasuredJoints>,
    /// Why the last `measured_js` was refused, while none was taken.
    js_refused: Option<String>,
}

#[derive(Default)]
struct Shared {
    arms: Vec<ArmState>,
    /// Each lens's images being assembled, by its own stamp (ns): image and camera info.
    lenses: [BTreeMap<u64, Lens>; 2],
    /// Complete frames passed over for a newer one (free-running).
    frames_dropped: u64,
    /// Frames refused for their pixels (an unknown encoding, sizes that disagree).
    frames_refused: u64,
    /// Each lens's last `camera_info` (the calibration on the wire).
    latest_info: [Option<CameraInfo>; 2],
    lost: Option<String>,
    /// The stamp of the last frame delivered to the cycle.
    last_frame: Option<Timestamp>,
    /// The newest lock-step period a twin whose camera runs on its own clock said has no
    /// frame ([`crate::layout::NO_FRAME`]).
    no_frame_at: Option<Timestamp>,
    /// The last two seconds of the twin's task states (JSON), oldest first.
    task_states: std::collections::VecDeque<(Timestamp, String)>,
    bytes_received: u64,
    frame_bytes_received: u64,
}

/// How much of each arm's state (and the twin's truth) is kept, by stamp: a frame is taken
/// after it has crossed the wire whole (a whole rgb8 stereo pair is 12 MB; through a router on
/// a busy machine that takes hundreds of ms), and its state must still be there, however many
/// states came meanwhile.
const STATE_HISTORY_NS: u64 = 2_000_000_000;

/// Drop what is older than [`STATE_HISTORY_NS`] before the newest (always keeping the newest).
fn keep_recent<T>(history: &mut std::collections::VecDeque<T>, stamp: impl Fn(&T) -> u64) {
    let Some(newest) = history.back().map(&stamp) else {
        return;
    };
    while history.len() > 1
        && history
            .front()
            .is_some_and(|t| newest.saturating_sub(stamp(t)) > STATE_HISTORY_NS)
    {
        history.pop_front();
    }
}

/// Frames being assembled that are kept at most: a lens whose parts never all come must not
/// grow the map.
const FRAMES_KEPT: usize = 8;

fn trim_frames(frames: &mut BTreeMap<u64, Lens>) {
    while frames.len() > FRAMES_KEPT {
        frames.pop_first();
    }
}

struct ArmCommands {
    state_command: RosPublisher<StringStamped>,
    servo_jp: RosPublisher<JointState>,
    servo_jv: RosPublisher<JointState>,
    jaw_servo_jp: RosPublisher<JointState>,
}

impl ArmCommands {
    /// Arm `k`'s command publishers.
    fn declare(node: &RosNode, layout: &RobotLayout, k: usize) -> Result<Self, HilError> {
        Ok(Self {
            state_command: node.publisher(&layout.arm_topic(k, arm::STATE_COMMAND))?,
            servo_jp: node.publisher(&layout.arm_topic(k, arm::SERVO_JP))?,
            servo_jv: node.publisher(&layout.arm_topic(k, arm::SERVO_JV))?,
            jaw_servo_jp: node.publisher(&layout.arm_topic(k, arm::JAW_SERVO_JP))?,
        })
    }
}

/// Watch the robot's node token (history included, so a robot already there counts): its
/// going loses the robot at once.
fn watch_robot_node(
    node: &RosNode,
    domain: u32,
    layout: &RobotLayout,
    link: &Arc<Link>,
) -> Result<zenoh::pubsub::Subscriber<()>, HilError> {
    let token = RosNode::node_token_pattern(domain, &layout.robot_node());
    let watch = link.clone();
    node.session()
        .liveliness()
        .declare_subscriber(token.clone())
        .history(true)
        .callback(move |sample| match sample.kind() {
            SampleKind::Put => {}
            SampleKind::Delete => watch.update(|s| {
                s.lost.get_or_insert_with(|| {
                    "the robot's node left the network (its process ended or the link broke)".into()
                });
            }),
        })
        .wait()
        .map_err(|e| HilError::Transport(format!("liveliness {token}: {e}")))
}

/// Why no robot was found: an arm's `measured_js` that came but did not fit its joint names
/// (the likely mistake in a rig's file), else nobody there.
fn not_found(s: &Shared, layout: &RobotLayout, endpoint: &str, started: Instant) -> HilError {
    if let Some((k, why)) = s
        .arms
        .iter()
        .enumerate()
        .find_map(|(k, a)| a.js_refused.as_ref().map(|w| (k, w)))
    {
        return HilError::Refused(format!(
            "{}'s measured_js on {} does not fit the robot's joint names {:?}: {why} (set [arm] joint_names in the robot-config file)",
            layout.arms()[k],
            layout.arm_topic(k, arm::MEASURED_JS),
            layout.joint_names(k)
        ));
    }
    HilError::NoRobot {
        endpoint: endpoint.to_string(),
        namespace: layout.namespace().to_string(),
        waited_s: started.elapsed().as_secs_f64(),
    }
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
        let session = open_session_as(
            &Endpoints {
                listen: Vec::new(),
                connect: vec![endpoint.to_string()],
            },
            config.mode,
            config.tls.as_ref(),
        )?;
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
        let subs = listen::Listener::new(&node, &layout, &link, &drops).all()?;
        let liveliness = watch_robot_node(&node, config.domain, &layout, &link)?;
        let commands = (0..layout.arms().len())
            .map(|k| ArmCommands::declare(&node, &layout, k).map(Arc::new))
            .collect::<Result<Vec<_>, _>>()?;
        let region = Arc::new(node.publisher(layout.region_request_topic())?);
        // The robot is found by its state, not by a node name: a lab's arm is whatever node
        // publishes its measured_js (its node token, when it has ctwin's, only speeds up
        // noticing that it left).
        let found = link.wait_for(started + config.find_timeout, |s| {
            s.arms.iter().all(|a| a.js.is_some()).then_some(())
        });
        if found.is_err() {
            return Err(not_found(&link.lock(), &layout, endpoint, started));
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
            joint_names: self.layout.joint_names(k).clone(),
            k,
            link: self.link.clone(),
            commands: self.commands[k].clone(),
            limits,
            timeout: self.config.frame_timeout,
            first_timeout: self.config.first_frame_timeout,
            commanded: false,
            lock_step: self.config.lock_step,
            command: self
                .config
                .commands
                .get(k)
                .copied()
                .unwrap_or(CommandKind::ServoJv),
            reference: None,
            handed: None,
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
            sync_slop_ns: self.config.sync_slop.as_nanos() as u64,
            lock_step: self.config.lock_step,
            cycle_period: self.config.cycle_period.filter(|_| !self.config.lock_step),
            last_frame_at: None,
            created_at: Instant::now(),
            no_frame_consumed: None,
            last_pixels: None,
        }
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

    /// Complete stereo frames passed over for a newer one (free-running).
    pub fn frames_dropped(&self) -> u64 {
        self.link.lock().frames_dropped
    }

    /// Frames refused for their pixels (an unknown encoding, sizes that disagree).
    pub fn frames_refused(&self) -> u64 {
        self.link.lock().frames_refused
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
