//! A CRTK arm's bring-up over the transport: commands only once enabled and homed, a refusal
//! that names the state an arm reached, and a rig whose homing restarts on every `home`.

use super::*;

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
