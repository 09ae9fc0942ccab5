//! The robot process's side: serve a [`RobotProcess`] (the twin, or a hardware driver behind
//! the same traits) over Zenoh, with the safety a real controller box has.
//!
//! **Pacing.** The robot runs in lock-step with its controller: each period it publishes its
//! state (stamped on its own clock), waits for the controller's region request, renders and
//! publishes that stereo frame, waits for a command for every arm answering it (stamped with
//! that frame's stamp), then lets one period pass. So a run over the transport follows the
//! same simulated time as an in-process run, however long rendering or tracking take in wall
//! time, and gives the same commands bit for bit. The robot's clock runs only with its
//! controller: before the first command, and while held, it waits at its current stamp (a
//! request from a client that has not seen that frame gets it again).
//!
//! **Watchdog.** If the controller sends nothing for [`ServerConfig::watchdog`] (100 ms)
//! after its last commands, or leaves a frame unanswered that long, every arm is held
//! (`servo_jv` zero) and `operating_state` turns `PAUSED` at once (announced at most one
//! frame's rendering later than that), and stays so until commands come again (`ENABLED`).
//! While nobody asks for frames after that, the camera sends whole frames every
//! [`ServerConfig::idle_frame_period`]; before any controller spoke, frames come only on
//! request (a region request with no rectangles asks for whole frames).
//!
//! **Limits.** Commands that do not decode are dropped and logged; commands beyond the
//! robot's limits (rates beyond [`ServerConfig::max_rate`], positions outside the joint
//! limits, non-finite values) are refused, logged and counted, and the arm holds.
//!
//! **Shutdown.** On stop (Ctrl-C) every arm is held and `operating_state` is `DISABLED`; a
//! failure of the robot itself is `FAULT`.

use crate::HilError;
use crate::encoding::{Compression, Encoding};
use crate::layout::{RobotLayout, arm};
use crate::msgs::{
    CameraInfo, CompressedImage, Image, JointState, OperatingState, PoseStamped,
    PoseWithCovarianceStamped, RegionRequest, StringStamped,
};
use crate::node::{DropLog, Endpoints, RosNode, RosPublisher, RosSubscription, open_session_as};
use crate::robot_config::{TlsFiles, TransportMode};
use ctwin_controller::driver::{ManipulatorDriver, StereoFrameSource, Timestamp};
use ctwin_controller::kinematics::ConfigurationRate;
use ctwin_geometry::Pose;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender, channel};
use std::time::{Duration, Instant};

mod allow;
mod commands;
mod free;
mod lock_step;
mod publish;
mod reset;

pub use reset::TrackedMarker;

/// What a robot process serves: its arms, its endoscope, its clock.
pub trait RobotProcess {
    /// Arms, in the layout's order.
    fn arm_count(&self) -> usize;
    /// Show the world as it is now to the camera: its next frame (the twin renders lazily, on
    /// the request that follows; a camera need do nothing).
    fn expose(&mut self) -> Result<(), String>;
    /// Arm `k`'s driver.
    fn arm(&mut self, k: usize) -> &mut dyn ManipulatorDriver;
    /// The endoscope.
    fn camera(&mut self) -> &mut dyn StereoFrameSource;
    /// The time of the state now, on the robot's clock.
    fn stamp(&self) -> Timestamp;
    /// Let one period pass.
    fn advance(&mut self) -> Result<(), String>;
    /// How long one period is (a free-running serve advances its clock in these steps to
    /// keep up with the wall clock).
    fn period(&self) -> Duration;
    /// Arm `k`'s true `tc_T_tip` (twin only; hardware has none).
    fn truth_cp(&self, k: usize) -> Option<Pose> {
        let _ = k;
        None
    }
    /// The task world's truth now, as JSON (twin only, and only with a task: a suture's
    /// needle, grasps and damage), published on [`RobotLayout::task_topic`] with each state.
    fn task_state(&self) -> Option<String> {
        None
    }
    /// Go back to the start, as `request` (JSON, e.g. `{"seed": 7}`) asks: twin only, over
    /// [`RobotLayout::reset_topic`]. The answer (JSON) goes back on
    /// [`RobotLayout::reset_done_topic`]; an error is answered as `{"error": "…"}`. A robot
    /// that is not a twin cannot go back in time, and says so.
    fn reset(&mut self, request: &str) -> Result<String, String> {
        let _ = request;
        Err("this robot cannot be reset: only a twin goes back to its start".into())
    }
    /// Whether the camera runs on a clock of its own (the twin's `[camera] rate_hz`): it
    /// takes its exposures at its own instants whatever the period, and a frame arrives
    /// its latency after mid-exposure. The server then exposes every period, and in
    /// lock-step answers a period whose frame has not arrived on
    /// [`RobotLayout::no_frame_topic`]. Off (a camera that shows each period's world when
    /// asked, or hardware, whose frames simply come): as before.
    fn camera_on_own_clock(&self) -> bool {
        false
    }
    /// Arm `k`'s wrist marker as a tracker on the robot's side read the frame exposed last
    /// (`ctwin serve --tracker`), published with each state; `None` when there is no such
    /// tracker or it lost the marker.
    fn tracked_marker(&self, k: usize) -> Option<TrackedMarker> {
        let _ = k;
        None
    }
}

/// The robot side's settings.
#[derive(Clone, Debug, PartialEq)]
pub struct ServerConfig {
    /// ROS domain.
    pub domain: u32,
    /// Peer (listening) or client of a router (connecting).
    pub mode: TransportMode,
    /// How long the robot waits for its controller before it holds (100 ms).
    pub watchdog: Duration,
    /// The largest configuration rate the robot accepts, per joint (rad/s, m/s).
    pub max_rate: [f64; 6],
    /// With nobody asking for frames, a whole frame this often.
    pub idle_frame_period: Duration,
    /// The encoding of raw images (`mono8`; a lens on a `…/compressed` topic sends JPEG).
    pub encoding: Encoding,
    /// The quality of JPEG frames (1–100).
    pub jpeg_quality: u8,
    /// The right lens is stamped this much after the left (two free cameras never stamp a
    /// pair alike; 0 as one synchronised stereo head does).
    pub lens_offset: Duration,
    /// Play a CRTK arm that must be told: `DISABLED` and not homed until its controller sends
    /// `state_command` `enable` and `home`; motion commands before that are refused and
    /// counted. Off: ready at once, as ctwin's own robot.
    pub crtk_enable: bool,
    /// Free-running (a lab's rig): the clock follows the wall clock, states go out at
    /// [`state_rate_hz`](Self::state_rate_hz), frames as fast as they render (or at
    /// [`frame_rate_hz`](Self::frame_rate_hz)), and nothing waits for the controller.
    /// Off: lock-step (see the module's docs).
    pub free_running: bool,
    /// Free-running: `measured_js` per second.
    pub state_rate_hz: f64,
    /// Free-running: frames per second (`None`: as fast as they render).
    pub frame_rate_hz: Option<f64>,
    /// The Zenoh ids (as they print) that may command the robot; empty: anyone who reaches
    /// it. A command from anyone else is refused, counted in [`ServeReport::unauthorized`]
    /// and logged, never applied (see the `allow` module's docs for what this does not stop).
    pub allow: Vec<String>,
    /// Mutual TLS (every endpoint is then a `quic/` or `tls/` one): only holders of a certificate the
    /// authority signed reach the robot at all.
    pub tls: Option<TlsFiles>,
}

impl Default for ServerConfig {
    /// Domain 0, a 100 ms watchdog, twice the controller's default rate limits
    /// (180°/s for φ and the bending angles, 40 mm/s feed, 720°/s for the bending
    /// directions), a whole frame every 0.5 s when idle.
    fn default() -> Self {
        let a = 180f64.to_radians();
        let d = 720f64.to_radians();
        Self {
            domain: 0,
            mode: TransportMode::Peer,
            watchdog: Duration::from_millis(100),
            max_rate: [a, 0.04, a, d, a, d],
            idle_frame_period: Duration::from_millis(500),
            encoding: Encoding::Mono8,
            jpeg_quality: 90,
            lens_offset: Duration::ZERO,
            crtk_enable: false,
            free_running: false,
            state_rate_hz: 200.0,
            frame_rate_hz: None,
            allow: Vec::new(),
            tls: None,
        }
    }
}

/// CRTK's operating states.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OperatingMode {
    /// Following commands.
    Enabled,
    /// Holding: no commands yet, or they stopped.
    Paused,
    /// Shut down.
    Disabled,
    /// The robot failed.
    Fault,
}

impl OperatingMode {
    /// As CRTK spells it.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Enabled => "ENABLED",
            Self::Paused => "PAUSED",
            Self::Disabled => "DISABLED",
            Self::Fault => "FAULT",
        }
    }
}

/// Counts over a serve.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ServeReport {
    /// Periods the robot's clock advanced.
    pub periods: u64,
    /// Stereo frames published.
    pub frames: u64,
    /// Of those, whole frames.
    pub whole_frames: u64,
    /// Lock-step periods answered with no frame (the camera's own clock had none ready).
    pub periods_without_frame: u64,
    /// Commands applied.
    pub commands: u64,
    /// Commands refused (limits, non-finite).
    pub refused: u64,
    /// Payloads dropped (did not decode).
    pub dropped: u64,
    /// Times the watchdog held the arms.
    pub holds: u64,
    /// Image and camera-info bytes published.
    pub frame_bytes: u64,
    /// Of the refused commands, those from a sender not on the allow-list.
    pub unauthorized: u64,
    /// Free-running: for each command, from the stamp of the frame it answers to its arrival,
    /// on the robot's clock (s).
    pub command_latency_s: Vec<f64>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Command {
    ServoJp,
    ServoJv,
    JawServoJp,
}

impl Command {
    /// The arm's topic leaf the command comes on.
    fn leaf(self) -> &'static str {
        match self {
            Command::ServoJp => arm::SERVO_JP,
            Command::ServoJv => arm::SERVO_JV,
            Command::JawServoJp => arm::JAW_SERVO_JP,
        }
    }
}

enum Inbound {
    Command(usize, Command, Vec<u8>, Option<[u8; 16]>),
    Region(Vec<u8>),
    StateCommand(usize, Vec<u8>),
    Reset(Vec<u8>),
}

/// Where a CRTK arm stands on its controller's `state_command`s.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
struct CrtkState {
    enabled: bool,
    homed: bool,
}

struct ArmTopics {
    measured_js: RosPublisher<JointState>,
    measured_cp: RosPublisher<PoseStamped>,
    operating_state: RosPublisher<OperatingState>,
    jaw: RosPublisher<JointState>,
    truth: RosPublisher<PoseStamped>,
    tracker_pose: RosPublisher<PoseStamped>,
    tracker_covariance: RosPublisher<PoseWithCovarianceStamped>,
}

/// One lens's image topic: raw in an encoding, or compressed.
enum ImagePublisher {
    Raw(RosPublisher<Image>, Encoding),
    Compressed(RosPublisher<CompressedImage>, Compression),
}

impl ImagePublisher {
    fn bytes_sent(&self) -> u64 {
        match self {
            Self::Raw(p, _) => p.bytes_sent(),
            Self::Compressed(p, _) => p.bytes_sent(),
        }
    }
}

/// A robot process on the network.
pub struct RobotServer {
    node: RosNode,
    layout: RobotLayout,
    config: ServerConfig,
    arms: Vec<ArmTopics>,
    task_state: RosPublisher<StringStamped>,
    reset_done: RosPublisher<StringStamped>,
    no_frame: RosPublisher<StringStamped>,
    images: [ImagePublisher; 2],
    infos: [RosPublisher<CameraInfo>; 2],
    inbox: Receiver<Inbound>,
    drops: Arc<DropLog>,
    _subscriptions: Vec<RosSubscription>,
    mode: OperatingMode,
    pending_region: Option<RegionRequest>,
    report: ServeReport,
    refusals_logged: u64,
    /// Per arm; every arm is enabled and homed when the robot needs no telling.
    crtk: Vec<CrtkState>,
    /// Who sent what, for the allow-list.
    senders: allow::Senders,
    _senders_watch: Option<zenoh::pubsub::Subscriber<()>>,
}

/// One refusal in words, for the log.
fn refuse(server: &mut RobotServer, arm: usize, what: &str, why: &dyn std::fmt::Display) {
    server.report.refused += 1;
    server.refusals_logged += 1;
    let n = server.refusals_logged;
    if n <= 10 || n.is_multiple_of(100) {
        eprintln!(
            "robot: refused {what} for {} ({n} so far): {why}; the arm holds",
            server.layout.arms()[arm]
        );
    }
}

impl ArmTopics {
    /// Arm `k`'s publishers: its state, jaw, pose, the twin's truth and the tracker's view.
    fn declare(node: &RosNode, layout: &RobotLayout, k: usize) -> Result<Self, HilError> {
        Ok(Self {
            measured_js: node.publisher(&layout.arm_topic(k, arm::MEASURED_JS))?,
            measured_cp: node.publisher(&layout.arm_topic(k, arm::MEASURED_CP))?,
            operating_state: node.publisher(&layout.arm_topic(k, arm::OPERATING_STATE))?,
            jaw: node.publisher(&layout.arm_topic(k, arm::JAW_MEASURED_JS))?,
            truth: node.publisher(&layout.truth_topic(k))?,
            tracker_pose: node.publisher(&layout.arm_topic(k, arm::TRACKER_POSE))?,
            tracker_covariance: node
                .publisher(&layout.arm_topic(k, arm::TRACKER_POSE_COVARIANCE))?,
        })
    }
}

/// What the robot hears for arm `k`, forwarded undecoded into the serve loop's inbox: its
/// state command and its motion commands (with their sender).
fn arm_subscriptions(
    node: &RosNode,
    layout: &RobotLayout,
    k: usize,
    tx: &Sender<Inbound>,
) -> Result<Vec<RosSubscription>, HilError> {
    let state_tx = tx.clone();
    let mut subscriptions = vec![node.subscribe::<StringStamped>(
        &layout.arm_topic(k, arm::STATE_COMMAND),
        move |payload| {
            let _ = state_tx.send(Inbound::StateCommand(k, payload));
        },
    )?];
    for (leaf, command) in [
        (arm::SERVO_JP, Command::ServoJp),
        (arm::SERVO_JV, Command::ServoJv),
        (arm::JAW_SERVO_JP, Command::JawServoJp),
    ] {
        let tx = tx.clone();
        subscriptions.push(node.subscribe_with_sender::<JointState>(
            &layout.arm_topic(k, leaf),
            move |payload, gid| {
                let _ = tx.send(Inbound::Command(k, command, payload, gid));
            },
        )?);
    }
    Ok(subscriptions)
}

/// What the robot hears for itself: the reset and the region requests.
fn robot_subscriptions(
    node: &RosNode,
    layout: &RobotLayout,
    tx: &Sender<Inbound>,
) -> Result<Vec<RosSubscription>, HilError> {
    let (reset_tx, region_tx) = (tx.clone(), tx.clone());
    Ok(vec![
        node.subscribe::<StringStamped>(&layout.reset_topic(), move |payload| {
            let _ = reset_tx.send(Inbound::Reset(payload));
        })?,
        node.subscribe::<RegionRequest>(layout.region_request_topic(), move |payload| {
            let _ = region_tx.send(Inbound::Region(payload));
        })?,
    ])
}

impl RobotServer {
    /// Open the robot's node on `endpoints` and declare every topic of `layout`.
    pub fn new(
        endpoints: &Endpoints,
        layout: RobotLayout,
        config: ServerConfig,
    ) -> Result<Self, HilError> {
        let session = open_session_as(endpoints, config.mode, config.tls.as_ref())?;
        let node = RosNode::new(session, config.domain, layout.robot_node())?;
        let (tx, inbox) = channel();
        // Declared in this order (each arm's publishers, then its subscriptions), which fixes
        // the entities' ids.
        let (mut arms, mut subscriptions) = (Vec::new(), Vec::new());
        for k in 0..layout.arms().len() {
            arms.push(ArmTopics::declare(&node, &layout, k)?);
            subscriptions.extend(arm_subscriptions(&node, &layout, k, &tx)?);
        }
        subscriptions.extend(robot_subscriptions(&node, &layout, &tx)?);
        let image = |lens: usize| -> Result<ImagePublisher, HilError> {
            let topic = layout.image_topic(lens);
            Ok(if layout.image_compressed(lens) {
                ImagePublisher::Compressed(
                    node.publisher(topic)?,
                    Compression::Jpeg(config.jpeg_quality),
                )
            } else {
                ImagePublisher::Raw(node.publisher(topic)?, config.encoding)
            })
        };
        let images = [image(0)?, image(1)?];
        let infos = [
            node.publisher(layout.info_topic(0))?,
            node.publisher(layout.info_topic(1))?,
        ];
        let task_state = node.publisher(&layout.task_topic())?;
        let reset_done = node.publisher(&layout.reset_done_topic())?;
        let no_frame = node.publisher(&layout.no_frame_topic())?;
        let senders = allow::Senders::default();
        let senders_watch = if config.allow.is_empty() {
            None
        } else {
            Some(senders.watch(node.session(), config.domain)?)
        };
        let ready = !config.crtk_enable;
        let crtk = vec![
            CrtkState {
                enabled: ready,
                homed: ready,
            };
            layout.arms().len()
        ];
        Ok(Self {
            node,
            layout,
            config,
            arms,
            task_state,
            reset_done,
            no_frame,
            images,
            infos,
            inbox,
            drops: DropLog::new(),
            _subscriptions: subscriptions,
            mode: OperatingMode::Paused,
            pending_region: None,
            report: ServeReport::default(),
            refusals_logged: 0,
            crtk,
            senders,
            _senders_watch: senders_watch,
        })
    }

    /// The layout served.
    pub fn layout(&self) -> &RobotLayout {
        &self.layout
    }

    /// The Zenoh session id (for logs).
    pub fn zid(&self) -> String {
        self.node.session().zid().to_string()
    }

    /// Counts so far.
    pub fn report(&self) -> ServeReport {
        let frame_bytes = (0..2)
            .map(|lens| self.infos[lens].bytes_sent() + self.images[lens].bytes_sent())
            .sum();
        ServeReport {
            dropped: self.drops.dropped(),
            frame_bytes,
            ..self.report.clone()
        }
    }

    /// Serve `robot` until `stop` is set (then `DISABLED`) or the robot fails (then `FAULT`,
    /// and the error).
    pub fn run(
        &mut self,
        robot: &mut dyn RobotProcess,
        stop: &AtomicBool,
    ) -> Result<ServeReport, HilError> {
        if robot.arm_count() != self.layout.arms().len() {
            return Err(HilError::Config(format!(
                "the robot has {} arms, the layout {}",
                robot.arm_count(),
                self.layout.arms().len()
            )));
        }
        let calibration = robot.camera().rig().rectified();
        let result = if self.config.free_running {
            self.serve_free(robot, &calibration, stop)
        } else {
            self.serve(robot, &calibration, stop)
        };
        let end = if result.is_ok() {
            OperatingMode::Disabled
        } else {
            OperatingMode::Fault
        };
        self.hold_all(robot);
        self.mode = end;
        let stamp = robot.stamp();
        for k in 0..self.arms.len() {
            let _ = self.publish_operating_state(k, stamp);
        }
        result.map(|()| self.report())
    }

    fn watchdog_hold(
        &mut self,
        robot: &mut dyn RobotProcess,
        stamp: Timestamp,
    ) -> Result<(), HilError> {
        self.hold_all(robot);
        self.report.holds += 1;
        eprintln!(
            "robot: no command for {} ms — holding every arm (PAUSED)",
            self.config.watchdog.as_millis()
        );
        self.set_mode(OperatingMode::Paused, stamp)
    }

    fn hold_all(&mut self, robot: &mut dyn RobotProcess) {
        for k in 0..robot.arm_count() {
            let _ = robot.arm(k).servo_jv(&ConfigurationRate::default());
        }
    }

    fn set_mode(&mut self, mode: OperatingMode, stamp: Timestamp) -> Result<(), HilError> {
        if mode != self.mode {
            self.mode = mode;
            for k in 0..self.arms.len() {
                self.publish_operating_state(k, stamp)?;
            }
        }
        Ok(())
    }

    /// The next message, or `None` at the deadline; one already waiting is taken even when
    /// the deadline has passed.
    fn next_inbound(&self, deadline: Instant, stop: &AtomicBool) -> Option<Inbound> {
        if let Ok(m) = self.inbox.try_recv() {
            return Some(m);
        }
        loop {
            let now = Instant::now();
            if now >= deadline || stop.load(Ordering::Relaxed) {
                return None;
            }
            let slice = (deadline - now).min(Duration::from_millis(20));
            match self.inbox.recv_timeout(slice) {
                Ok(m) => return Some(m),
                Err(RecvTimeoutError::Timeout) => continue,
                Err(RecvTimeoutError::Disconnected) => return None,
            }
        }
    }
}
