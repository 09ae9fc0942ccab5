//! The transport end to end over loopback, in one process: a robot server on a thread (ideal
//! arms, a camera that paints a known pattern into the regions asked for) and the client
//! drivers, through a real Zenoh session on an explicit TCP endpoint.

use ctwin_controller::DriverError;
use ctwin_controller::Pose;
use ctwin_controller::camera::StereoRig;
use ctwin_controller::driver::{ManipulatorDriver, StereoFrameSource, Timestamp};
use ctwin_controller::kinematics::{Configuration, ConfigurationRate, JointLimits};
use ctwin_controller::tracker::grey::Rect;
use ctwin_hil::client::{ClientConfig, RobotClient};
use ctwin_hil::layout::{RobotLayout, arm};
use ctwin_hil::memory::{InMemoryRobot, pattern};
use ctwin_hil::msgs::{JointState, RegionRequest, RosMessage};
use ctwin_hil::node::{Endpoints, RosNode, open_session};
use ctwin_hil::server::{RobotServer, ServeReport, ServerConfig};
use ctwin_hil::{HilError, keys::NodeName};
use nalgebra::Vector6;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

const DT: f64 = 0.01;

fn free_endpoint() -> String {
    ctwin_hil::node::free_loopback_endpoint().unwrap()
}

fn small_rig() -> StereoRig {
    StereoRig::default_endoscope().scaled(0.1).unwrap()
}

struct Served {
    stop: Arc<AtomicBool>,
    handle: JoinHandle<Result<ServeReport, HilError>>,
}

impl Served {
    fn finish(self) -> ServeReport {
        self.stop.store(true, Ordering::Relaxed);
        self.handle.join().unwrap().unwrap()
    }
}

fn layout() -> RobotLayout {
    RobotLayout::new("test_robot", vec!["left".into(), "right".into()]).unwrap()
}

fn serve(endpoint: &str) -> Served {
    serve_with(endpoint, ServerConfig::default())
}

fn serve_with(endpoint: &str, config: ServerConfig) -> Served {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    let endpoint = endpoint.to_string();
    let (ready_tx, ready) = std::sync::mpsc::channel();
    let handle = std::thread::spawn(move || {
        let mut server = RobotServer::new(
            &Endpoints {
                listen: vec![endpoint],
                connect: vec![],
            },
            layout(),
            config,
        )?;
        let mut robot = InMemoryRobot::new(2, small_rig(), DT).unwrap();
        ready_tx.send(()).unwrap();
        server.run(&mut robot, &flag)
    });
    ready.recv_timeout(Duration::from_secs(10)).unwrap();
    Served { stop, handle }
}

fn connect(endpoint: &str) -> RobotClient {
    RobotClient::connect(endpoint, layout(), ClientConfig::default()).unwrap()
}

#[test]
fn the_lock_step_delivers_the_regions_asked_for_and_applies_every_command() {
    let endpoint = free_endpoint();
    let served = serve(&endpoint);
    let client = connect(&endpoint);
    let mut source = client.stereo_source(small_rig());
    let mut arms: Vec<_> = (0..2)
        .map(|k| client.manipulator(k, None).unwrap())
        .collect();
    let rate = ConfigurationRate(Vector6::new(0.5, 0.01, 0.0, 0.0, 0.0, 0.0));
    let region = Rect {
        x0: 20,
        y0: 10,
        x1: 60,
        y1: 40,
    };
    let mut first = None;
    for k in 0..20u64 {
        source.request_regions(&[region, region]);
        let frame = source.next_stereo_frame().unwrap().unwrap();
        assert_eq!(
            frame.stamp(),
            Timestamp((k as f64 * DT * 1e9).round() as u64)
        );
        assert_eq!(*frame.left().rect(), region);
        // The pixels are the camera's, exactly (8-bit values survive mono8).
        let stamp = frame.stamp();
        let expect: Vec<f32> = (10..40)
            .flat_map(|y| (20..60).map(move |x| pattern(x, y, stamp)))
            .collect();
        assert_eq!(frame.right().data(), &expect[..]);
        for a in &mut arms {
            let js = a.measured_js().unwrap();
            assert_eq!(js.stamp, frame.stamp());
            let start = *first.get_or_insert(js.position);
            // Each period integrated the last command exactly once.
            let expected = start.as_vector() + rate.0 * (k as f64 * DT);
            assert!(
                (js.position.as_vector() - expected).norm() < 1e-12,
                "period {k}"
            );
            a.servo_jv(&rate).unwrap();
        }
    }
    // The next frame comes only once the last commands were applied.
    source.request_regions(&[region, region]);
    source.next_stereo_frame().unwrap().unwrap();
    assert_eq!(client.operating_state(0).as_deref(), Some("ENABLED"));
    let last = Timestamp((19.0 * DT * 1e9_f64).round() as u64);
    assert_eq!(client.truth_at(1, last), Some(Pose::translation_z(0.02)));
    assert_eq!(client.dropped(), 0);
    let report = served.finish();
    assert!(report.frames >= 20);
    assert_eq!(report.refused, 0);
    assert_eq!(report.dropped, 0);
    assert!(report.commands >= 40);
}

#[test]
fn a_silent_controller_is_held_within_the_watchdog() {
    let endpoint = free_endpoint();
    let served = serve(&endpoint);
    let client = connect(&endpoint);
    let mut source = client.stereo_source(small_rig());
    let mut arms: Vec<_> = (0..2)
        .map(|k| client.manipulator(k, None).unwrap())
        .collect();
    let rate = ConfigurationRate(Vector6::new(0.5, 0.0, 0.0, 0.0, 0.0, 0.0));
    for _ in 0..5 {
        source.request_regions(&[Rect::square(50.0, 30.0, 20.0); 2]);
        source.next_stereo_frame().unwrap().unwrap();
        for a in &mut arms {
            a.measured_js().unwrap();
            a.servo_jv(&rate).unwrap();
        }
    }
    let silent = Instant::now();
    while client.operating_state(0).as_deref() != Some("PAUSED") {
        assert!(silent.elapsed() < Duration::from_secs(2), "never held");
        std::thread::sleep(Duration::from_millis(1));
    }
    let held_after = silent.elapsed();
    assert!(
        held_after < Duration::from_millis(150),
        "held after {held_after:?}"
    );
    // Held: the arm no longer moves.
    let a = arms[0].measured_js().unwrap().position;
    std::thread::sleep(Duration::from_millis(300));
    let b = client
        .manipulator(0, None)
        .unwrap()
        .measured_js()
        .unwrap()
        .position;
    assert!((a.as_vector() - b.as_vector()).norm() < 1e-12);
    assert!(served.finish().holds >= 1);
}

/// Payloads that are not messages of their key's type: empty, short, a bad header, a forged
/// length, a cut message.
fn garbage() -> Vec<Vec<u8>> {
    vec![
        vec![],
        vec![0, 1],
        vec![0, 1, 0, 0],
        vec![0, 1, 0, 0, 0xff, 0xff, 0xff, 0xff],
        vec![9, 9, 9, 9, 1, 2, 3],
        JointState::default().encode()[..10].to_vec(),
    ]
}

/// A publisher of raw payloads on `topic`, declared as the type the layout gives it.
fn raw_publisher(node: &RosNode, l: &RobotLayout, topic: &str) -> Box<dyn Fn(Vec<u8>)> {
    use ctwin_hil::msgs::{
        CameraInfo, CompressedImage, Image, OperatingState, PoseStamped, StringStamped,
    };
    let row = l.table().into_iter().find(|r| r.0 == topic).unwrap();
    macro_rules! raw {
        ($t:ty) => {{
            let p = node.publisher::<$t>(topic).unwrap();
            Box::new(move |b| p.send_payload(b).unwrap())
        }};
    }
    match row.1 {
        "sensor_msgs/msg/JointState" => raw!(JointState),
        "geometry_msgs/msg/PoseStamped" => raw!(PoseStamped),
        "crtk_msgs/msg/OperatingState" => raw!(OperatingState),
        "sensor_msgs/msg/Image" => raw!(Image),
        "sensor_msgs/msg/CameraInfo" => raw!(CameraInfo),
        "ctwin_msgs/msg/RegionRequest" => raw!(RegionRequest),
        "crtk_msgs/msg/StringStamped" => raw!(StringStamped),
        "sensor_msgs/msg/CompressedImage" => raw!(CompressedImage),
        "geometry_msgs/msg/PoseWithCovarianceStamped" => {
            raw!(ctwin_hil::msgs::PoseWithCovarianceStamped)
        }
        other => panic!("no publisher for {other}"),
    }
}

/// Every kind of garbage on every publisher, with time for the subscriptions to match before
/// and for the payloads to arrive after.
fn flood(publishers: &[Box<dyn Fn(Vec<u8>)>]) {
    std::thread::sleep(Duration::from_millis(300));
    for p in publishers {
        for g in garbage() {
            p(g);
        }
    }
    std::thread::sleep(Duration::from_millis(300));
}

fn session_to(endpoint: &str, listen: bool) -> zenoh::Session {
    let (listen, connect) = if listen {
        (vec![endpoint.to_string()], vec![])
    } else {
        (vec![], vec![endpoint.to_string()])
    };
    open_session(&Endpoints { listen, connect }).unwrap()
}

#[test]
fn malformed_payloads_on_every_robot_key_are_dropped_and_the_robot_goes_on() {
    let endpoint = free_endpoint();
    let served = serve(&endpoint);
    let client = connect(&endpoint);
    let rogue = RosNode::new(
        session_to(&endpoint, false),
        0,
        NodeName {
            namespace: "/".into(),
            name: "rogue".into(),
        },
    )
    .unwrap();
    let l = layout();
    let to_robot: Vec<String> = l
        .table()
        .into_iter()
        .filter(|r| r.3 == "controller")
        .map(|r| r.0)
        .collect();
    let publishers: Vec<_> = to_robot
        .iter()
        .map(|t| raw_publisher(&rogue, &l, t))
        .collect();
    flood(&publishers);
    // The robot still serves: a normal cycle goes through.
    let mut source = client.stereo_source(small_rig());
    let mut arms: Vec<_> = (0..2)
        .map(|k| client.manipulator(k, None).unwrap())
        .collect();
    for _ in 0..2 {
        source.request_regions(&[Rect::square(50.0, 30.0, 10.0); 2]);
        source.next_stereo_frame().unwrap().unwrap();
        for a in &mut arms {
            a.measured_js().unwrap();
            a.servo_jv(&ConfigurationRate::default()).unwrap();
        }
    }
    let report = served.finish();
    assert_eq!(to_robot.len(), 10);
    assert_eq!(report.dropped, (to_robot.len() * garbage().len()) as u64);
    assert_eq!(report.refused, 0);
}

#[test]
fn malformed_payloads_on_every_controller_key_are_dropped() {
    let endpoint = free_endpoint();
    let l = layout();
    // A rogue robot: its node token and valid states, so the controller connects, then
    // garbage on every key the controller reads.
    let rogue = Arc::new(RosNode::new(session_to(&endpoint, true), 0, l.robot_node()).unwrap());
    let states: Vec<_> = (0..2)
        .map(|k| {
            rogue
                .publisher::<JointState>(&l.arm_topic(k, arm::MEASURED_JS))
                .unwrap()
        })
        .collect();
    let stop = Arc::new(AtomicBool::new(false));
    let (flag, q) = (stop.clone(), Configuration::default_start());
    let heartbeat = std::thread::spawn(move || {
        while !flag.load(Ordering::Relaxed) {
            for s in &states {
                s.send(&ctwin_hil::convert::joint_state(
                    Timestamp(0),
                    Some(q.as_vector()),
                    None,
                ))
                .unwrap();
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    });
    let client = connect(&endpoint);
    let to_controller: Vec<String> = l
        .table()
        .into_iter()
        // ctwin's controller reads neither the robot-side tracker (it tracks for itself) nor
        // the answers to resets (it never asks for one).
        .filter(|r| {
            r.3 != "controller" && !r.0.contains("/tracker/") && !r.0.ends_with("/reset_done")
        })
        .map(|r| r.0)
        .collect();
    let publishers: Vec<_> = to_controller
        .iter()
        .map(|t| raw_publisher(&rogue, &l, t))
        .collect();
    flood(&publishers);
    stop.store(true, Ordering::Relaxed);
    heartbeat.join().unwrap();
    assert_eq!(to_controller.len(), 15);
    assert_eq!(
        client.dropped(),
        (to_controller.len() * garbage().len()) as u64
    );
    assert!(client.lost().is_none());
}

#[test]
fn commands_beyond_the_robots_limits_are_refused_and_counted() {
    let endpoint = free_endpoint();
    let served = serve(&endpoint);
    let client = connect(&endpoint);
    let mut source = client.stereo_source(small_rig());
    let mut arms: Vec<_> = (0..2)
        .map(|k| client.manipulator(k, None).unwrap())
        .collect();
    let too_fast = ConfigurationRate(Vector6::new(10.0, 0.0, 0.0, 0.0, 0.0, 0.0));
    let outside = Configuration::new(0.0, 0.5, 0.1, 0.0, 0.1, 0.0);
    for _ in 0..3 {
        source.request_regions(&[Rect::square(50.0, 30.0, 10.0); 2]);
        source.next_stereo_frame().unwrap().unwrap();
        let before = arms[0].measured_js().unwrap().position;
        arms[0].servo_jv(&too_fast).unwrap();
        arms[1].servo_jp(&outside).unwrap();
        source.request_regions(&[Rect::square(50.0, 30.0, 10.0); 2]);
        source.next_stereo_frame().unwrap().unwrap();
        // Refused: the arm held instead.
        assert_eq!(arms[0].measured_js().unwrap().position, before);
        arms[0].servo_jv(&ConfigurationRate::default()).unwrap();
        arms[1].servo_jv(&ConfigurationRate::default()).unwrap();
    }
    // The client refuses what it can check itself.
    let mut limited = client.manipulator(1, Some(JointLimits::default())).unwrap();
    assert!(matches!(
        limited.servo_jp(&outside),
        Err(DriverError::OutOfLimits(_))
    ));
    assert!(
        arms[0]
            .servo_jv(&ConfigurationRate(Vector6::repeat(f64::NAN)))
            .is_err()
    );
    let report = served.finish();
    assert_eq!(report.refused, 6);
}

#[test]
fn no_robot_is_a_clear_error_within_two_seconds() {
    let endpoint = free_endpoint();
    let started = Instant::now();
    let e = RobotClient::connect(&endpoint, layout(), ClientConfig::default())
        .err()
        .unwrap();
    assert!(
        started.elapsed() < Duration::from_secs(2),
        "{:?}",
        started.elapsed()
    );
    assert!(matches!(e, HilError::NoRobot { .. }), "{e}");
    assert!(e.to_string().contains(&endpoint));
}

#[test]
fn a_robot_that_goes_away_is_reported_within_half_a_second() {
    let endpoint = free_endpoint();
    let served = serve(&endpoint);
    let client = connect(&endpoint);
    let mut source = client.stereo_source(small_rig());
    let mut a = client.manipulator(0, None).unwrap();
    let mut b = client.manipulator(1, None).unwrap();
    for _ in 0..3 {
        source.request_regions(&[Rect::square(50.0, 30.0, 10.0); 2]);
        source.next_stereo_frame().unwrap().unwrap();
        for d in [&mut a, &mut b] {
            d.measured_js().unwrap();
            d.servo_jv(&ConfigurationRate::default()).unwrap();
        }
    }
    served.finish();
    let gone = Instant::now();
    source.request_regions(&[Rect::square(50.0, 30.0, 10.0); 2]);
    let e = source.next_stereo_frame().unwrap_err();
    assert!(
        gone.elapsed() < Duration::from_millis(500),
        "{:?}",
        gone.elapsed()
    );
    assert!(e.to_string().contains("robot lost"), "{e}");
    assert!(client.lost().is_some());
    // After that, nothing is commanded.
    assert!(a.servo_jv(&ConfigurationRate::default()).is_err());
}

#[test]
fn a_crtk_arm_takes_commands_only_once_enabled_and_homed() {
    let endpoint = free_endpoint();
    let served = serve_with(
        &endpoint,
        ServerConfig {
            crtk_enable: true,
            ..ServerConfig::default()
        },
    );
    let client = connect(&endpoint);
    let mut source = client.stereo_source(small_rig());
    let mut arms: Vec<_> = (0..2)
        .map(|k| client.manipulator(k, None).unwrap())
        .collect();
    let rate = ConfigurationRate(Vector6::new(0.5, 0.0, 0.0, 0.0, 0.0, 0.0));
    // Before enable: the arm says DISABLED and not homed.
    let deadline = Instant::now() + Duration::from_secs(2);
    while client.operating_state(0).as_deref() != Some("DISABLED") {
        assert!(Instant::now() < deadline, "{:?}", client.operating_state(0));
        std::thread::sleep(Duration::from_millis(10));
    }
    client.enable_and_home(0, Duration::from_secs(2)).unwrap();
    client.enable_and_home(1, Duration::from_secs(2)).unwrap();
    let mut last = Timestamp::default();
    for _ in 0..3 {
        source.request_regions(&[Rect::square(50.0, 30.0, 10.0); 2]);
        last = source.next_stereo_frame().unwrap().unwrap().stamp();
        for a in &mut arms {
            a.measured_js().unwrap();
            a.servo_jv(&rate).unwrap();
        }
    }
    // The robot moves on only once it has both arms' commands for the last frame: wait for
    // that, so that stopping it does not race them.
    client
        .wait_measured_after(0, last, Duration::from_secs(2))
        .unwrap();
    let report = served.finish();
    assert_eq!(report.refused, 0);
    assert_eq!(report.commands, 6);
}

#[test]
fn an_arm_that_never_enables_is_refused_naming_the_state_it_reached() {
    let endpoint = free_endpoint();
    let l = layout();
    // A robot that publishes its state but ignores state_command.
    let rogue = Arc::new(RosNode::new(session_to(&endpoint, true), 0, l.robot_node()).unwrap());
    let states: Vec<_> = (0..2)
        .map(|k| {
            (
                rogue
                    .publisher::<JointState>(&l.arm_topic(k, arm::MEASURED_JS))
                    .unwrap(),
                rogue
                    .publisher::<ctwin_hil::msgs::OperatingState>(
                        &l.arm_topic(k, arm::OPERATING_STATE),
                    )
                    .unwrap(),
            )
        })
        .collect();
    let stop = Arc::new(AtomicBool::new(false));
    let (flag, q) = (stop.clone(), Configuration::default_start());
    let heartbeat = std::thread::spawn(move || {
        while !flag.load(Ordering::Relaxed) {
            for (js, state) in &states {
                js.send(&ctwin_hil::convert::joint_state(
                    Timestamp(0),
                    Some(q.as_vector()),
                    None,
                ))
                .unwrap();
                state
                    .send(&ctwin_hil::msgs::OperatingState {
                        header: ctwin_hil::convert::header(Timestamp(0), ""),
                        state: "DISABLED".into(),
                        is_homed: false,
                        is_busy: false,
                    })
                    .unwrap();
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    });
    let client = connect(&endpoint);
    let started = Instant::now();
    let e = client
        .enable_and_home(0, Duration::from_millis(500))
        .unwrap_err();
    stop.store(true, Ordering::Relaxed);
    heartbeat.join().unwrap();
    let why = e.to_string();
    assert!(matches!(e, ctwin_hil::HilError::Refused(_)), "{why}");
    assert!(why.contains("did not enable"), "{why}");
    assert!(why.contains("DISABLED and not homed"), "{why}");
    assert!(started.elapsed() < Duration::from_secs(2));
}

/// A session with a chosen Zenoh id, connecting to `endpoint`.
fn session_with_id(endpoint: &str, zid: &str) -> zenoh::Session {
    use zenoh::Wait;
    let mut config = zenoh::Config::default();
    for (key, value) in [
        ("id", format!("\"{zid}\"")),
        ("mode", "\"peer\"".into()),
        ("scouting/multicast/enabled", "false".into()),
        ("connect/endpoints", format!("[\"{endpoint}\"]")),
    ] {
        config.insert_json5(key, &value).unwrap();
    }
    zenoh::open(config).wait().unwrap()
}

#[test]
fn only_the_allowed_controller_moves_the_arm() {
    let endpoint = free_endpoint();
    let allowed = "a11cef";
    let served = serve_with(
        &endpoint,
        ServerConfig {
            allow: vec![allowed.into()],
            ..ServerConfig::default()
        },
    );
    // A controller not on the list: its commands are refused, counted, not applied.
    let client = connect(&endpoint);
    let mut source = client.stereo_source(small_rig());
    let mut arm = client.manipulator(0, None).unwrap();
    let rate = ConfigurationRate(Vector6::new(0.5, 0.0, 0.0, 0.0, 0.0, 0.0));
    source.request_regions(&[Rect::square(50.0, 30.0, 10.0); 2]);
    source.next_stereo_frame().unwrap().unwrap();
    let before = arm.measured_js().unwrap();
    std::thread::sleep(Duration::from_millis(300));
    arm.servo_jv(&rate).unwrap();
    std::thread::sleep(Duration::from_millis(300));
    // The allowed one (the same kind of node, its session's id on the list).
    let trusted = RosNode::new(
        session_with_id(&endpoint, allowed),
        0,
        layout().controller_node(),
    )
    .unwrap();
    let l = layout();
    let jv = trusted
        .publisher::<JointState>(&l.arm_topic(0, arm::SERVO_JV))
        .unwrap();
    let jv_right = trusted
        .publisher::<JointState>(&l.arm_topic(1, arm::SERVO_JV))
        .unwrap();
    std::thread::sleep(Duration::from_millis(300));
    for p in [&jv, &jv_right] {
        p.send(&ctwin_hil::convert::joint_state(
            before.stamp,
            None,
            Some(&rate.0),
        ))
        .unwrap();
    }
    let after = client
        .wait_measured_after(0, before.stamp, Duration::from_secs(2))
        .unwrap();
    let report = served.finish();
    assert_eq!(report.unauthorized, 1, "{report:?}");
    assert_eq!(report.commands, 2, "{report:?}");
    // The arm moved at the trusted rate for one period, nothing more.
    let moved = after.position.as_vector()[0] - before.position.as_vector()[0];
    assert!((moved - 0.5 * DT).abs() < 1e-12, "{moved}");
}

#[test]
fn jpeg_frames_and_the_wires_calibration_reach_the_controller() {
    let endpoint = free_endpoint();
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    let served_endpoint = endpoint.clone();
    let compressed = layout().with_compressed_images();
    let served_layout = compressed.clone();
    let handle = std::thread::spawn(move || {
        let mut server = RobotServer::new(
            &Endpoints {
                listen: vec![served_endpoint],
                connect: vec![],
            },
            served_layout,
            ServerConfig::default(),
        )?;
        let mut robot = InMemoryRobot::new(2, small_rig(), DT).unwrap();
        server.run(&mut robot, &flag)
    });
    let client = RobotClient::connect(&endpoint, compressed, ClientConfig::default()).unwrap();
    let rig = client.camera_info_rig(Duration::from_secs(5)).unwrap();
    assert!(small_rig().disagreements(&rig).is_empty());
    let d = (rig.ll_t_rl.translation - small_rig().ll_t_rl.translation).norm();
    assert!(d < 1e-9, "{d}");
    let mut source = client.stereo_source(rig);
    let mut arms: Vec<_> = (0..2)
        .map(|k| client.manipulator(k, None).unwrap())
        .collect();
    // The calibration came with a whole frame; answer it, then ask for a region.
    let whole = source.next_stereo_frame().unwrap().unwrap();
    assert_eq!(whole.left().rect().width(), 192);
    for a in &mut arms {
        a.measured_js().unwrap();
        a.servo_jv(&ConfigurationRate::default()).unwrap();
    }
    let region = Rect {
        x0: 20,
        y0: 10,
        x1: 60,
        y1: 40,
    };
    source.request_regions(&[region, region]);
    let frame = source.next_stereo_frame().unwrap().unwrap();
    assert_eq!(*frame.left().rect(), region);
    let stamp = frame.stamp();
    let expect: Vec<f32> = (10..40)
        .flat_map(|y| (20..60).map(move |x| pattern(x, y, stamp)))
        .collect();
    // JPEG at quality 90: within its loss.
    let worst = frame
        .left()
        .data()
        .iter()
        .zip(&expect)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(worst < 0.1, "{worst}");
    stop.store(true, Ordering::Relaxed);
    handle.join().unwrap().unwrap();
}

#[test]
fn a_robot_that_is_not_a_twin_refuses_a_reset_in_words_and_goes_on() {
    use ctwin_hil::msgs::StringStamped;
    let endpoint = free_endpoint();
    let served = serve(&endpoint);
    let client = connect(&endpoint);
    let l = layout();
    let node = RosNode::new(
        session_to(&endpoint, false),
        0,
        NodeName {
            namespace: "/".into(),
            name: "resetter".into(),
        },
    )
    .unwrap();
    let (tx, answers) = std::sync::mpsc::channel();
    let _answers = node
        .subscribe::<StringStamped>(&l.reset_done_topic(), move |payload| {
            let _ = tx.send(StringStamped::decode(&payload).unwrap());
        })
        .unwrap();
    let reset = node.publisher::<StringStamped>(&l.reset_topic()).unwrap();
    std::thread::sleep(Duration::from_millis(200)); // the robot's subscription meets ours
    reset
        .send(&StringStamped {
            header: Default::default(),
            string: r#"{"seed": 3}"#.into(),
        })
        .unwrap();
    let answer = answers.recv_timeout(Duration::from_secs(5)).unwrap();
    assert!(
        answer.string.starts_with(r#"{"error":"#) && answer.string.contains("only a twin"),
        "{}",
        answer.string
    );
    // Still served, its clock where it was.
    let mut arms: Vec<_> = (0..2)
        .map(|k| client.manipulator(k, None).unwrap())
        .collect();
    let mut source = client.stereo_source(small_rig());
    source.request_regions(&[Rect::square(50.0, 30.0, 10.0); 2]);
    let frame = source.next_stereo_frame().unwrap().unwrap();
    assert_eq!(frame.stamp(), Timestamp(0));
    for a in &mut arms {
        a.servo_jv(&ConfigurationRate::default()).unwrap();
    }
    served.finish();
}

#[test]
fn a_rig_whose_homing_restarts_on_every_home_homes() {
    // A CRTK arm as a lab's rig plays it: `enable` takes 100 ms; each `home` (re)starts a
    // homing that takes 600 ms. A controller that repeats `home` faster than that never homes.
    let endpoint = free_endpoint();
    let l = layout();
    let rig = Arc::new(RosNode::new(session_to(&endpoint, true), 0, l.robot_node()).unwrap());
    #[derive(Default)]
    struct Rig {
        enabled_at: Option<Instant>,
        homing_since: Option<Instant>,
        enables: usize,
        homes: usize,
    }
    let state = Arc::new(std::sync::Mutex::new(Rig::default()));
    let s = state.clone();
    let _commands = rig
        .subscribe::<ctwin_hil::msgs::StringStamped>(
            &l.arm_topic(0, arm::STATE_COMMAND),
            move |payload| {
                let Ok(m) = ctwin_hil::msgs::StringStamped::decode(&payload) else {
                    return;
                };
                let mut s = s.lock().unwrap();
                match m.string.as_str() {
                    "enable" => {
                        s.enables += 1;
                        s.enabled_at.get_or_insert(Instant::now());
                    }
                    "home" => {
                        s.homes += 1;
                        s.homing_since = Some(Instant::now());
                    }
                    _ => {}
                }
            },
        )
        .unwrap();
    // Both arms of the layout publish (the client waits to discover every arm); arm 0 is
    // the one brought up.
    let publishers: Vec<_> = (0..2)
        .map(|k| {
            (
                rig.publisher::<JointState>(&l.arm_topic(k, arm::MEASURED_JS))
                    .unwrap(),
                rig.publisher::<ctwin_hil::msgs::OperatingState>(
                    &l.arm_topic(k, arm::OPERATING_STATE),
                )
                .unwrap(),
            )
        })
        .collect();
    let stop = Arc::new(AtomicBool::new(false));
    let (flag, q, s) = (stop.clone(), Configuration::default_start(), state.clone());
    let heartbeat = std::thread::spawn(move || {
        while !flag.load(Ordering::Relaxed) {
            let (enabled, homed) = {
                let s = s.lock().unwrap();
                let enabled = s
                    .enabled_at
                    .is_some_and(|t| t.elapsed() > Duration::from_millis(100));
                let homed = enabled
                    && s.homing_since
                        .is_some_and(|t| t.elapsed() > Duration::from_millis(600));
                (enabled, homed)
            };
            for (js, op) in &publishers {
                js.send(&ctwin_hil::convert::joint_state(
                    Timestamp(0),
                    Some(q.as_vector()),
                    None,
                ))
                .unwrap();
                op.send(&ctwin_hil::msgs::OperatingState {
                    header: ctwin_hil::convert::header(Timestamp(0), ""),
                    state: if enabled { "ENABLED" } else { "DISABLED" }.into(),
                    is_homed: homed,
                    is_busy: !homed,
                })
                .unwrap();
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    });
    let client = connect(&endpoint);
    let result = client.enable_and_home(0, Duration::from_secs(5));
    stop.store(true, Ordering::Relaxed);
    heartbeat.join().unwrap();
    result.unwrap();
    let s = state.lock().unwrap();
    // Each command went once: the arm answered within the first wait.
    assert_eq!((s.enables, s.homes), (1, 1));
}
