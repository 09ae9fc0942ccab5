//! A camera on its own clock over Zenoh (`[camera] rate_hz`, `latency_ms`): lock-step, the
//! served twin answers the periods without a frame and the run is the in-process one; running
//! free, its frames come late on the robot's clock and the cycle keeps its own period.

use super::*;

fn clocked() -> String {
    format!(
        "{}/../scenarios/scenarios/cube-120g-camera-10hz.toml",
        env!("CARGO_MANIFEST_DIR")
    )
}

/// `/arm/control/cycle`'s commanded rates of a run's MCAP (of the cycles that commanded the
/// arm: the in-process recording also keeps the states of those before the first frame).
fn rates(dir: &Path) -> Vec<serde_json::Value> {
    let bytes = std::fs::read(dir.join("cube-120g-camera-10hz/run.mcap")).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == "/arm/control/cycle")
        .map(|m| serde_json::from_slice::<serde_json::Value>(&m.data).unwrap())
        .filter(|v| v["commanded"] != false)
        .map(|v| v["rate"].clone())
        .collect()
}

fn clocked_summary(out: &Path) -> RunSummary {
    RunSummary::read(&out.join("cube-120g-camera-10hz/summary.json")).unwrap()
}

#[test]
fn a_camera_on_its_own_clock_over_zenoh_is_the_in_process_run_and_runs_free() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let local = out_dir("clock-local");
    let mut in_process = Watched::spawn(&[
        "run",
        "--scenario",
        &clocked(),
        "--fast",
        "--out",
        local.to_str().unwrap(),
    ]);
    assert_eq!(
        in_process.wait_exit(Duration::from_secs(600)),
        Some(0),
        "{:#?}",
        in_process.drained()
    );
    // Lock-step: five periods in six have no frame, and say so; the commands are the
    // in-process run's, bit for bit.
    let endpoint = free_endpoint();
    let mut server = Watched::spawn(&[
        "serve",
        "--scenario",
        &clocked(),
        "--fast",
        "--listen",
        &endpoint,
    ]);
    server.wait_for("serving the twin", Duration::from_secs(60));
    let remote = out_dir("clock-remote");
    let mut client = Watched::spawn(&[
        "run",
        "--scenario",
        &clocked(),
        "--fast",
        "--robot",
        &endpoint,
        "--out",
        remote.to_str().unwrap(),
    ]);
    assert_eq!(
        client.wait_exit(Duration::from_secs(600)),
        Some(0),
        "{:#?}",
        client.drained()
    );
    let _ = Command::new("kill")
        .args(["-INT", &server.child.id().to_string()])
        .status();
    let report = server.wait_for("robot DISABLED", Duration::from_secs(30));
    let _ = report;
    let line = server
        .seen
        .iter()
        .find(|l| l.contains("periods without a frame"))
        .cloned()
        .unwrap();
    let count = |what: &str| -> u64 {
        let at = line.find(what).unwrap();
        line[..at]
            .rsplit(|c: char| !c.is_ascii_digit())
            .find(|w| !w.is_empty())
            .unwrap()
            .parse()
            .unwrap()
    };
    let (periods, frames, without) = (
        count(" periods,"),
        count(" frames ("),
        count(" periods without a frame"),
    );
    eprintln!("lock-step: {periods} periods, {frames} frames, {without} without a frame");
    assert_eq!(frames + without, periods, "{line}");
    assert!(frames * 5 < periods && frames * 7 > periods, "{line}");
    let (r, l) = (clocked_summary(&remote), clocked_summary(&local));
    assert_eq!(r.frames, l.frames);
    assert_eq!(r.camera_timing, l.camera_timing);
    assert!(r.converged);
    let (rr, rl) = (rates(&remote), rates(&local));
    assert_eq!(rr.len(), rl.len());
    assert_eq!(rr, rl);

    // Free-running (states at 200 Hz, the camera on its clock, nothing waiting for the
    // controller): the run ends, and says honestly whether it converged; the camera it
    // measured is the scenario's, plus the render and the wire.
    let free = out_dir("clock-free");
    let file = free.join("free.toml");
    // Lost only after 2 s without a frame (the default 500 ms is five of this camera's
    // periods; the served twin's first whole frames take longer on a busy machine).
    std::fs::write(
        &file,
        "[transport]\nlost_after_ms = 2000\n[camera]\nlock_step = false\n[arm]\nstate_rate_hz = 200\n",
    )
    .unwrap();
    let endpoint = free_endpoint();
    let mut server = Watched::spawn(&[
        "serve",
        "--scenario",
        &clocked(),
        "--fast",
        "--robot-config",
        file.to_str().unwrap(),
        "--listen",
        &endpoint,
    ]);
    server.wait_for("serving the twin", Duration::from_secs(60));
    let mut client = Watched::spawn(&[
        "run",
        "--scenario",
        &clocked(),
        "--fast",
        "--robot",
        &endpoint,
        "--robot-config",
        file.to_str().unwrap(),
        "--out",
        free.to_str().unwrap(),
    ]);
    let exit = client.wait_exit(Duration::from_secs(600));
    server.kill();
    let v = clocked_summary(&free);
    eprintln!(
        "free-running: exit {exit:?}, ε_P {:.3} mm, camera {:?}",
        mean_position_error_mm(&v),
        v.camera_timing
    );
    assert!(
        matches!(exit, Some(0 | 4)),
        "exit {exit:?}: {:#?}\nthe robot: {:#?}",
        client.drained(),
        server.drained()
    );
    assert_eq!(exit == Some(0), v.converged);
    assert!(robot(&v).free_running);
    let timing = v.camera_timing.expect("a clocked camera's timing");
    let (rate, latency) = (timing.rate_hz, timing.latency_ms);
    assert!((rate - 10.0).abs() < 0.5, "{rate} Hz");
    assert!(latency >= 150.0, "{latency} ms");
}

#[test]
fn a_camera_rate_given_twice_or_a_robot_side_tracker_on_a_clocked_camera_is_refused() {
    let out = std::env::temp_dir().join(format!("ctwin-hil-twice-{}.toml", std::process::id()));
    std::fs::write(&out, "[camera]\nlock_step = false\nrate_hz = 30\n").unwrap();
    let twice = ctwin(&[
        "serve",
        "--scenario",
        &clocked(),
        "--fast",
        "--robot-config",
        out.to_str().unwrap(),
    ]);
    assert_eq!(twice.status.code(), Some(2));
    let said = stderr_lines(&twice).join("\n");
    assert!(
        said.contains("rate_hz = 10.000") && said.contains("rate_hz = 30"),
        "{said}"
    );
    let tracker = ctwin(&["serve", "--scenario", &clocked(), "--fast", "--tracker"]);
    assert_eq!(tracker.status.code(), Some(2));
    let said = stderr_lines(&tracker).join("\n");
    assert!(
        said.contains("--tracker") && said.contains("own clock"),
        "{said}"
    );
}
