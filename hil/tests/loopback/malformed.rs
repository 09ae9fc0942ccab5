//! Hostile payloads over loopback: garbage on every robot key and every controller key is
//! dropped and counted, and both sides go on.

use super::*;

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
    // For each of the two arms its state's four topics and its truth; the two lenses' image
    // and info; the task state and the twin's no-frame notice.
    assert_eq!(to_controller.len(), 16);
    assert_eq!(
        client.dropped(),
        (to_controller.len() * garbage().len()) as u64
    );
    assert!(client.lost().is_none());
}
