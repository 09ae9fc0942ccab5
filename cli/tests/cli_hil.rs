//! The identical control cycle over Zenoh, two processes on loopback (peer mode, multicast
//! scouting off, explicit endpoints): `ctwin serve` is the robot, `ctwin run --robot` the
//! controller. The fast `cube-120g-closed` gives the in-process run's ε_P; killing the robot
//! mid-run ends the controller with 3, its message and a readable MCAP; killing the
//! controller holds the robot within 150 ms.

#[path = "cli_hil/camera_clock.rs"]
mod camera_clock;
mod common;
use common::*;
use ctwin_hil::keys::NodeName;
use ctwin_hil::layout::{RobotLayout, arm};
use ctwin_hil::msgs::{OperatingState, RosMessage};
use ctwin_hil::node::{Endpoints, RosNode, open_session};
use ctwin_scenarios::runner::robot::TruthSource;
use ctwin_scenarios::summary::{RobotSummary, RunSummary};
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{Receiver, channel};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// One robot at a time: the timing checks must not share two cores with a second renderer.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

fn scenario() -> String {
    format!(
        "{}/../scenarios/scenarios/cube-120g-closed.toml",
        env!("CARGO_MANIFEST_DIR")
    )
}

fn free_endpoint() -> String {
    ctwin_hil::node::free_loopback_endpoint().unwrap()
}

fn out_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ctwin-hil-{name}-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A child process whose stderr lines arrive with the instant they were read.
struct Watched {
    child: Child,
    lines: Receiver<(Instant, String)>,
    seen: Vec<String>,
}

impl Watched {
    fn spawn(args: &[&str]) -> Self {
        let mut child = Command::new(env!("CARGO_BIN_EXE_ctwin"))
            .args(args)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("ctwin starts");
        let stderr = child.stderr.take().unwrap();
        let (tx, lines) = channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                let _ = tx.send((Instant::now(), line));
            }
        });
        Self {
            child,
            lines,
            seen: Vec::new(),
        }
    }

    /// Wait for a stderr line containing `text`; when it was read.
    fn wait_for(&mut self, text: &str, timeout: Duration) -> Instant {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                Ok((at, line)) => {
                    let hit = line.contains(text);
                    self.seen.push(line);
                    if hit {
                        return at;
                    }
                }
                Err(_) => panic!("no \"{text}\" within {timeout:?}; stderr: {:#?}", self.seen),
            }
        }
    }

    /// Every stderr line read so far (for a failure's message).
    fn drained(&mut self) -> Vec<String> {
        while let Ok((_, line)) = self.lines.try_recv() {
            self.seen.push(line);
        }
        self.seen.clone()
    }

    fn kill(&mut self) -> Instant {
        let at = Instant::now();
        self.child.kill().unwrap();
        self.child.wait().unwrap();
        at
    }

    fn wait_exit(&mut self, timeout: Duration) -> Option<i32> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                return status.code();
            }
            assert!(Instant::now() < deadline, "did not exit within {timeout:?}");
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

impl Drop for Watched {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn serve(endpoint: &str) -> Watched {
    let mut server = Watched::spawn(&[
        "serve",
        "--scenario",
        &scenario(),
        "--fast",
        "--listen",
        endpoint,
    ]);
    server.wait_for("serving the twin", Duration::from_secs(60));
    server
}

/// The twin playing a lab's rig (`scenarios/robots/twin-as-rig.toml`: CRTK enable/home,
/// servo_jp, its own joint names, rgb8 on two free cameras' topics stamped 3 ms apart).
fn rig_config() -> String {
    format!(
        "{}/../scenarios/robots/twin-as-rig.toml",
        env!("CARGO_MANIFEST_DIR")
    )
}

/// The rig file with `from` replaced by `to`, written beside the outputs.
fn rig_config_with(from: &str, to: &str, out: &Path) -> PathBuf {
    let text = std::fs::read_to_string(rig_config()).unwrap();
    assert!(text.contains(from), "{from}");
    let path = out.join("robot.toml");
    std::fs::write(&path, text.replace(from, to)).unwrap();
    path
}

fn serve_rig(endpoint: &str) -> Watched {
    let mut server = Watched::spawn(&[
        "serve",
        "--scenario",
        &scenario(),
        "--fast",
        "--listen",
        endpoint,
        "--robot-config",
        &rig_config(),
    ]);
    server.wait_for("serving the twin", Duration::from_secs(60));
    server
}

fn run_rig(endpoint: &str, config: &str, out: &Path) -> Watched {
    Watched::spawn(&[
        "run",
        "--scenario",
        &scenario(),
        "--fast",
        "--robot",
        endpoint,
        "--robot-config",
        config,
        "--out",
        out.to_str().unwrap(),
    ])
}

fn run_robot(endpoint: &str, out: &Path) -> Watched {
    Watched::spawn(&[
        "run",
        "--scenario",
        &scenario(),
        "--fast",
        "--robot",
        endpoint,
        "--out",
        out.to_str().unwrap(),
    ])
}

fn summary(out: &Path) -> RunSummary {
    RunSummary::read(&out.join("cube-120g-closed/summary.json")).unwrap()
}

fn mean_position_error_mm(v: &RunSummary) -> f64 {
    v.arms[0].following_error.position_mm.mean
}

/// The transport's figures of a run on a robot.
fn robot(v: &RunSummary) -> &RobotSummary {
    v.robot.as_ref().expect("a run on a robot")
}

/// Messages on `topic` in a recording (it opens and its summary reads).
fn mcap_messages(path: &Path, topic: &str) -> usize {
    let bytes = std::fs::read(path).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == topic)
        .count()
}

#[test]
fn the_fast_cube_over_zenoh_gives_the_in_process_following_error() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    // The in-process run beside the one over Zenoh (the lock-step makes the latter's result
    // independent of how fast either goes).
    let local = out_dir("local");
    let mut in_process = Watched::spawn(&[
        "run",
        "--scenario",
        &scenario(),
        "--fast",
        "--out",
        local.to_str().unwrap(),
    ]);
    let endpoint = free_endpoint();
    let mut server = serve(&endpoint);
    let remote = out_dir("remote");
    let mut client = run_robot(&endpoint, &remote);
    assert_eq!(
        client.wait_exit(Duration::from_secs(600)),
        Some(0),
        "{:#?}",
        client.seen
    );
    server.kill();
    assert_eq!(
        in_process.wait_exit(Duration::from_secs(600)),
        Some(0),
        "{:#?}",
        in_process.seen
    );
    let (r, l) = (summary(&remote), summary(&local));
    let (er, el) = (mean_position_error_mm(&r), mean_position_error_mm(&l));
    eprintln!(
        "ε_P over Zenoh {er:.4} mm, in process {el:.4} mm; {:.1} against {:.1} frames per wall second; {:.0} bytes per frame",
        r.frames_per_wall_second,
        l.frames_per_wall_second,
        robot(&r).frame_bytes_per_frame
    );
    assert!((er - el).abs() <= 0.1 * el, "{er} against {el}");
    assert_eq!(r.frames, l.frames);
    assert_eq!(robot(&r).truth_source, TruthSource::Twin);
    assert_eq!(robot(&r).dropped, 0);
    assert!(robot(&r).lost.is_none());
    // The lock-step: every frame's commanded rate is the in-process run's, bit for bit.
    let rates = |dir: &Path| -> Vec<serde_json::Value> {
        let bytes = std::fs::read(dir.join("cube-120g-closed/run.mcap")).unwrap();
        mcap::MessageStream::new(&bytes)
            .unwrap()
            .map(|m| m.unwrap())
            .filter(|m| m.channel.topic == "/arm/control/cycle")
            .map(|m| serde_json::from_slice::<serde_json::Value>(&m.data).unwrap()["rate"].clone())
            .collect()
    };
    let (rr, rl) = (rates(&remote), rates(&local));
    assert_eq!(rr.len(), r.frames);
    assert_eq!(rr, rl);

    // The same cube on the twin playing a lab's rig (one robot-connection file for both
    // sides): enabled and homed over state_command, commanded with servo_jp under the rig's
    // joint names, rgb8 lenses stamped 3 ms apart and paired within 10 ms.
    let endpoint = free_endpoint();
    let mut rig = serve_rig(&endpoint);
    let lab = out_dir("lab-rig");
    let mut client = run_rig(&endpoint, &rig_config(), &lab);
    assert_eq!(
        client.wait_exit(Duration::from_secs(600)),
        Some(0),
        "{:#?}",
        client.seen
    );
    rig.kill();
    let v = summary(&lab);
    let e = mean_position_error_mm(&v);
    eprintln!(
        "lab rig: ε_P {e:.4} mm against {el:.4} in process; {:.0} bytes per frame",
        robot(&v).frame_bytes_per_frame
    );
    assert!((e - el).abs() <= 0.25 * el, "{e} against {el}");
    assert_eq!(v.frames, l.frames);
    assert_eq!(robot(&v).frames_refused, 0);
    // Three bytes a pixel against mono8's one (the camera info is the same on both).
    let (rgb, mono) = (
        robot(&v).frame_bytes_per_frame,
        robot(&r).frame_bytes_per_frame,
    );
    assert!(rgb > 2.5 * mono && rgb < 3.1 * mono, "{rgb} against {mono}");

    // And free-running through a Zenoh router configured as rmw_zenohd's default, both
    // processes its clients: the camera at 30 Hz, nothing in lock-step, the path by the
    // robot's clock.
    let router_endpoint = free_endpoint();
    let _router = ctwin_hil::node::open_router(&router_endpoint, None).unwrap();
    let free_config = format!(
        "{}/../scenarios/robots/twin-as-free-rig.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    let mut free_rig = Watched::spawn(&[
        "serve",
        "--scenario",
        &scenario(),
        "--fast",
        "--robot-config",
        &free_config,
        "--connect",
        &router_endpoint,
    ]);
    free_rig.wait_for("serving the twin", Duration::from_secs(60));
    let free = out_dir("free-rig");
    let mut client = run_rig(&router_endpoint, &free_config, &free);
    let exit = client.wait_exit(Duration::from_secs(600));
    assert_eq!(exit, Some(0), "{:#?}", client.drained());
    free_rig.kill();
    let v = summary(&free);
    let e = mean_position_error_mm(&v);
    let frames = robot(&v).frames as f64;
    let path_s = l.frames as f64 / 60.0;
    eprintln!(
        "free-running through a router: ε_P {e:.4} mm against {el:.4} in process; {frames} frames over the {path_s:.1} s path ({:.1} Hz), {} dropped",
        frames / path_s,
        robot(&v).frames_dropped
    );
    // Free-running, the controller keeps its own 60 Hz period between the 30 Hz frames and
    // judges each against the joints at its stamp with the latency it measured (issue 48), so
    // it may follow closer than the lock-step run (0.57–0.69 mm against 0.83 measured), not
    // further: the transport must cost no more than a quarter of the in-process error.
    assert!(e <= 1.25 * el, "{e} against {el}");
    assert!(robot(&v).free_running);
    // Paced by the robot's 30 Hz camera, not by the path's 60 Hz as in lock-step. How close
    // to 30 Hz it keeps up is the machine's speed (24.98 Hz on a busy CI run, 28.6 on a quiet
    // one), reported above, not asserted: the following error above is what must hold.
    assert!(
        frames / path_s <= 30.0 * 1.05,
        "{frames} frames in {path_s} s"
    );
    assert!(frames < l.frames as f64, "{frames} frames: lock-step?");
}

#[test]
fn a_rigs_joint_names_must_match_and_an_arm_not_enabled_takes_no_command() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let endpoint = free_endpoint();
    let mut rig = serve_rig(&endpoint);
    // ctwin's own joint names for a robot that has others: refused in one line, exit 3.
    let out = out_dir("names");
    let config = rig_config_with(
        "joint_names = [\"outer_roll\", \"insertion\", \"bend_1\", \"bend_plane_1\", \"bend_2\", \"bend_plane_2\"]",
        "",
        &out,
    );
    let mut names = run_rig(&endpoint, config.to_str().unwrap(), &out);
    assert_eq!(names.wait_exit(Duration::from_secs(60)), Some(3));
    names.wait_for(
        "does not fit the robot's joint names",
        Duration::from_secs(5),
    );
    // A controller that does not enable the arm: the arm says DISABLED, and the run stops
    // before its first command with that reason and exit 3.
    let out = out_dir("disabled");
    let config = rig_config_with("enable = true", "enable = false", &out);
    let mut disabled = run_rig(&endpoint, config.to_str().unwrap(), &out);
    assert_eq!(
        disabled.wait_exit(Duration::from_secs(120)),
        Some(3),
        "{:#?}",
        disabled.seen
    );
    let v = summary(&out);
    let why = robot(&v).lost.clone().unwrap_or_default();
    assert!(why.contains("DISABLED"), "{v:?}");
    rig.child.kill().unwrap();
}

#[test]
fn killing_the_robot_mid_run_exits_3_with_its_message_and_a_readable_mcap() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let endpoint = free_endpoint();
    let mut server = serve(&endpoint);
    let out = out_dir("lost");
    let mut client = run_robot(&endpoint, &out);
    // Let it run a while: the server's watchdog line would come only if the client stalled.
    std::thread::sleep(Duration::from_secs(4));
    let killed = server.kill();
    let reported = client.wait_for("robot lost at frame", Duration::from_secs(5));
    let after = reported.saturating_duration_since(killed);
    eprintln!("robot loss reported {after:?} after the kill");
    assert!(after < Duration::from_millis(500), "{after:?}");
    assert_eq!(client.wait_exit(Duration::from_secs(60)), Some(3));
    let v = summary(&out);
    let why = robot(&v).lost.clone().unwrap_or_default();
    assert!(!why.is_empty(), "{v:?}");
    let frames = v.frames as u64;
    assert!(mean_position_error_mm(&v).is_finite());
    let cycles = mcap_messages(&out.join("cube-120g-closed/run.mcap"), "/arm/control/cycle");
    assert!(
        cycles > 30 && (cycles as u64) < frames,
        "{cycles} of {frames}"
    );
}

#[test]
fn killing_the_controller_holds_the_robot_within_150_ms() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let endpoint = free_endpoint();
    let mut server = serve(&endpoint);
    // A third node watches the robot's operating state.
    let layout = RobotLayout::new("ctwin", vec!["arm".into()]).unwrap();
    let watcher = RosNode::new(
        open_session(&Endpoints {
            listen: vec![],
            connect: vec![endpoint.clone()],
        })
        .unwrap(),
        0,
        NodeName {
            namespace: "/".into(),
            name: "watcher".into(),
        },
    )
    .unwrap();
    let states: Arc<Mutex<Vec<(Instant, String)>>> = Arc::default();
    let sink = states.clone();
    let _sub = watcher
        .subscribe::<OperatingState>(&layout.arm_topic(0, arm::OPERATING_STATE), move |p| {
            if let Ok(m) = OperatingState::decode(&p) {
                sink.lock().unwrap().push((Instant::now(), m.state));
            }
        })
        .unwrap();
    let out = out_dir("hold");
    let mut client = run_robot(&endpoint, &out);
    let enabled = Instant::now();
    while !states.lock().unwrap().iter().any(|(_, s)| s == "ENABLED") {
        assert!(enabled.elapsed() < Duration::from_secs(60), "never ENABLED");
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(Duration::from_secs(2));
    let killed = client.kill();
    let deadline = killed + Duration::from_secs(2);
    let held = loop {
        if let Some((at, _)) = states
            .lock()
            .unwrap()
            .iter()
            .find(|(at, s)| *at >= killed && s == "PAUSED")
        {
            break *at;
        }
        assert!(Instant::now() < deadline, "never PAUSED after the kill");
        std::thread::sleep(Duration::from_millis(1));
    };
    let after = held - killed;
    eprintln!("robot held {after:?} after the controller was killed");
    assert!(after < Duration::from_millis(150), "{after:?}");
    server.wait_for("holding every arm", Duration::from_secs(2));
    // A clean stop on SIGINT: DISABLED.
    let pid = server.child.id().to_string();
    let stopped = Command::new("kill").args(["-INT", &pid]).status().unwrap();
    assert!(stopped.success());
    server.wait_for("robot DISABLED", Duration::from_secs(5));
    assert_eq!(server.wait_exit(Duration::from_secs(5)), Some(0));
    assert!(states.lock().unwrap().iter().any(|(_, s)| s == "DISABLED"));
}

#[test]
fn no_robot_is_a_clear_error_within_two_seconds_and_exit_3() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let started = Instant::now();
    let out = ctwin(&[
        "run",
        "--scenario",
        &scenario(),
        "--fast",
        "--robot",
        &free_endpoint(),
        "--out",
        out_dir("none").to_str().unwrap(),
    ]);
    let took = started.elapsed();
    assert_eq!(out.status.code(), Some(3));
    let err = stderr_lines(&out).join("\n");
    assert!(err.contains("no robot found on tcp/127.0.0.1:"), "{err}");
    assert!(took < Duration::from_secs(2), "{took:?}");
}

#[test]
fn a_frozen_robot_is_lost_within_half_a_second() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let endpoint = free_endpoint();
    let mut server = serve(&endpoint);
    let out = out_dir("frozen");
    let mut client = run_robot(&endpoint, &out);
    std::thread::sleep(Duration::from_secs(3));
    // SIGSTOP: the process stays, its link goes silent.
    let pid = server.child.id().to_string();
    let frozen = Instant::now();
    assert!(
        Command::new("kill")
            .args(["-STOP", &pid])
            .status()
            .unwrap()
            .success()
    );
    let reported = client.wait_for("robot lost at frame", Duration::from_secs(5));
    let after = reported.saturating_duration_since(frozen);
    eprintln!(
        "frozen robot reported lost {after:?} after SIGSTOP: {:#?}",
        client.seen
    );
    assert!(after < Duration::from_millis(500), "{after:?}");
    assert_eq!(client.wait_exit(Duration::from_secs(60)), Some(3));
    let _ = Command::new("kill").args(["-CONT", &pid]).status();
    server.kill();
}
