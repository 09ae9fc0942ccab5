//! The transport end to end over loopback, in one process: a robot server on a thread (ideal
//! arms, a camera that paints a known pattern into the regions asked for) and the client
//! drivers, through a real Zenoh session on an explicit TCP endpoint.

use ctwin_controller::DriverError;
use ctwin_controller::driver::{ManipulatorDriver, StereoFrameSource, Timestamp};
use ctwin_controller::kinematics::{Configuration, ConfigurationRate, JointLimits};
use ctwin_geometry::Pose;
use ctwin_geometry::camera::StereoRig;
use ctwin_geometry::grey::Rect;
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

fn session_to(endpoint: &str, listen: bool) -> zenoh::Session {
    let (listen, connect) = if listen {
        (vec![endpoint.to_string()], vec![])
    } else {
        (vec![], vec![endpoint.to_string()])
    };
    open_session(&Endpoints { listen, connect }).unwrap()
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

#[path = "loopback/bring_up.rs"]
mod bring_up;
#[path = "loopback/malformed.rs"]
mod malformed;
