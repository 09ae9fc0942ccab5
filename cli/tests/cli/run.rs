//! `ctwin run`: summaries, plots and MCAP recordings a reader opens (also after a kill), and
//! malformed scenarios refused with file, line and field.

use super::common::*;
use ctwin_scenarios::summary::RunSummary;
use std::process::Command;

#[test]
fn run_rejects_a_malformed_scenario_with_file_line_and_field() {
    let root = env!("CARGO_MANIFEST_DIR");
    let good = std::fs::read_to_string(format!(
        "{root}/../scenarios/scenarios/cube-120g-closed.toml"
    ))
    .unwrap();
    let dir = std::env::temp_dir().join(format!("ctwin-run-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.toml");
    std::fs::write(
        &bad,
        good.replace("mode = \"closed\"", "mode = \"sometimes\""),
    )
    .unwrap();
    let out = ctwin(&[
        "run",
        "--scenario",
        bad.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    let line = good.lines().position(|l| l.starts_with("mode =")).unwrap() + 1;
    assert!(
        stderr.contains(&format!("bad.toml:{line}:")) && stderr.contains("control.mode"),
        "{stderr}"
    );
    let out = ctwin(&[
        "run",
        "--scenario",
        dir.join("missing.toml").to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn run_writes_a_summary_and_an_mcap_the_reader_opens() {
    let dir = std::env::temp_dir().join(format!("ctwin-run-mcap-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scenario = dir.join("hold.toml");
    std::fs::write(
        &scenario,
        "name = \"hold\"\nseed = 2\n[manipulator]\nload_g = 20.0\n[control]\nmode = \"closed\"\n\
         [path]\nkind = \"hold\"\nposition_mm = [16.7, 0.0, 117.5]\nduration_s = 1.0\n\
         [output]\nimages_every = 20\n",
    )
    .unwrap();
    let out = ctwin(&[
        "run",
        "--scenario",
        scenario.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary = RunSummary::read(&dir.join("hold/summary.json")).unwrap();
    let frames = summary.frames;
    assert_eq!(frames, 60);
    let arm = summary.single_arm.as_ref().expect("the single-arm form");
    assert!(arm.following_error.position_mm.mean.is_finite());
    // The largest vision errors, and a reason for every frame without vision.
    let vision = &arm.vision_error;
    for (key, stats) in [
        ("position_mm", vision.position_mm),
        ("orientation_deg", vision.orientation_deg),
    ] {
        assert!(
            stats.max >= stats.mean && stats.max.is_finite(),
            "{key}: {vision:?}"
        );
    }
    let seen = vision.frames_with_vision;
    let losses = &arm.tracker_losses;
    assert_eq!(losses.frames, frames - seen, "{losses:?}");
    assert_eq!(losses.per_frame.len(), frames - seen);
    let by_reason: usize = losses.by_reason.values().sum();
    assert_eq!(by_reason, frames - seen);
    // The single-arm form's top level is its arm's own figures.
    assert_eq!(summary.arms[0].tracker_losses, *losses);
    let bytes = std::fs::read(dir.join("hold/run.mcap")).unwrap();
    let mut counts: std::collections::BTreeMap<String, (String, u64)> = Default::default();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let schema = m
            .channel
            .schema
            .as_ref()
            .map_or(String::new(), |s| s.name.clone());
        counts
            .entry(m.channel.topic.clone())
            .or_insert((schema, 0))
            .1 += 1;
    }
    let count = |t: &str| counts.get(t).map_or(0, |c| c.1 as usize);
    let schema = |t: &str| counts.get(t).map_or(String::new(), |c| c.0.clone());
    assert_eq!(count("/tf"), frames, "{counts:?}");
    assert_eq!(count("/arm/tip/target"), frames);
    assert_eq!(count("/arm/tip/true"), frames);
    assert_eq!(count("/arm/control/state"), frames);
    assert!(count("/arm/tip/vision") > frames / 2);
    assert_eq!(count("/scene"), frames);
    assert_eq!(count("/ll/image"), frames.div_ceil(20));
    assert_eq!(count("/ll/region"), 0, "no tracker regions unless asked");
    assert_eq!(count("/rl/calibration"), frames.div_ceil(20));
    assert!(
        count("/arm/control/mode_switch") >= 1,
        "the start is a switch into closed loop"
    );
    assert_eq!(schema("/tf"), "foxglove.FrameTransforms");
    assert_eq!(schema("/ll/image"), "foxglove.CompressedImage");
    assert_eq!(schema("/ll/calibration"), "foxglove.CameraCalibration");
    assert_eq!(schema("/arm/tip/true"), "foxglove.PoseInFrame");
    assert_eq!(schema("/scene"), "foxglove.SceneUpdate");
    // The replay's records: the setup once, every frame and every cycle.
    assert_eq!(count("/ctwin/setup"), 1);
    assert_eq!(count("/camera/frame"), frames);
    assert_eq!(count("/arm/control/cycle"), frames);
    // Every frame of docs/design.md §2 is in the transform tree (protobuf keeps strings verbatim).
    let first_tf = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(Result::unwrap)
        .find(|m| m.channel.topic == "/tf")
        .unwrap();
    for frame in [
        "world", "tc", "tc_true", "1b", "1e", "2b", "2e", "tip", "wm", "ll", "rl",
    ] {
        let name = frame.as_bytes();
        assert!(
            first_tf.data.windows(name.len()).any(|w| w == name),
            "frame {frame} missing from /tf"
        );
    }
    // The recorded images are whole views of both lenses, JPEG at half the camera's size.
    use foxglove::Decode;
    for topic in ["/ll/image", "/rl/image"] {
        let m = mcap::MessageStream::new(&bytes)
            .unwrap()
            .map(Result::unwrap)
            .find(|m| m.channel.topic == topic)
            .unwrap();
        let msg = foxglove::schemas::CompressedImage::decode(&m.data[..]).unwrap();
        assert_eq!(msg.format, "jpeg");
        let img = image::load_from_memory(&msg.data).unwrap();
        assert_eq!((img.width(), img.height()), (960, 540), "{topic}");
        // A view, not a black frame with a patch: most of it is lit tissue.
        let grey = img.to_luma8();
        let lit = grey.pixels().filter(|p| p[0] > 40).count();
        assert!(lit * 2 > grey.len(), "{topic}: {lit} lit pixels");
    }
    // The plots are written and named in the summary.
    for plot in ["path.png", "errors.png"] {
        let img = image::open(dir.join("hold").join(plot)).unwrap();
        assert!(img.width() > 100 && img.height() > 100);
    }
    assert_eq!(summary.plots.len(), 2);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_run_killed_midway_leaves_an_mcap_the_reader_opens_up_to_its_last_chunk() {
    use std::time::{Duration, Instant};
    let dir = std::env::temp_dir().join(format!("ctwin-run-killed-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scenario = dir.join("long.toml");
    // A 60 s hold: far longer than the test waits.
    std::fs::write(
        &scenario,
        "name = \"long\"\n[manipulator]\nload_g = 20.0\n[control]\nmode = \"closed\"\n\
         [path]\nkind = \"hold\"\nposition_mm = [16.7, 0.0, 117.5]\nduration_s = 60.0\n\
         [output]\nimages_every = 0\n",
    )
    .unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_ctwin"))
        .args(["run", "--scenario", scenario.to_str().unwrap(), "--out"])
        .arg(&dir)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let file = dir.join("long/run.mcap");
    // Wait until the recorder has flushed at least two seconds of run (it finishes a chunk
    // every second); the deadline only guards against a hang.
    let deadline = Instant::now() + Duration::from_secs(600);
    let mut flushed = 0;
    let mut last_len = 0;
    while flushed < 2 {
        assert!(Instant::now() < deadline, "no chunk was written");
        assert!(child.try_wait().unwrap().is_none(), "the run ended early");
        std::thread::sleep(Duration::from_millis(100));
        let len = std::fs::metadata(&file).map_or(0, |m| m.len());
        if len > last_len && len > 1000 {
            flushed += 1;
            last_len = len;
        }
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let bytes = std::fs::read(&file).unwrap();
    // The file has no end: the strict reader reports it…
    assert!(
        mcap::MessageStream::new(&bytes)
            .unwrap()
            .any(|m| m.is_err()),
        "the killed file should lack its summary and end magic"
    );
    // …and a lenient one reads every message of the chunks written before the kill.
    let options = mcap::read::Options::IgnoreEndMagic.into();
    let mut frames = 0;
    let mut topics = std::collections::BTreeSet::new();
    for m in mcap::MessageStream::new_with_options(&bytes, options).unwrap() {
        let Ok(m) = m else { break };
        if m.channel.topic == "/tf" {
            frames += 1;
        }
        topics.insert(m.channel.topic.clone());
    }
    eprintln!(
        "killed run: {} bytes, {frames} frames readable",
        bytes.len()
    );
    assert!(frames >= 60, "at least the first flushed second: {frames}");
    for t in ["/tf", "/scene", "/arm/tip/true", "/arm/control/state"] {
        assert!(topics.contains(t), "{t} missing: {topics:?}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_loop_forced_past_what_its_delay_allows_ends_not_converged() {
    // The paper's law as published, its gains forced to three times what a 10 Hz camera
    // 200 ms late allows: the run must not end as a success.
    let root = env!("CARGO_MANIFEST_DIR");
    let scenario = format!("{root}/../scenarios/scenarios/hold-camera-10hz-oscillating.toml");
    let dir = std::env::temp_dir().join(format!("ctwin-run-osc-{}", std::process::id()));
    let out = ctwin(&[
        "run",
        "--scenario",
        &scenario,
        "--fast",
        "--out",
        dir.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(4), "{stdout}");
    assert!(stdout.contains("NOT CONVERGED"), "{stdout}");
    let summary = RunSummary::read(&dir.join("hold-camera-10hz-oscillating/summary.json")).unwrap();
    assert!(!summary.converged);
    let c = &summary.arms[0].convergence;
    assert!(c.rejected >= 5, "{c:?}");
    assert!(c.switches >= 10, "{c:?}");
    assert_eq!(summary.camera_timing.map(|t| t.rate_hz.round()), Some(10.0));
    // The same rig with the delay compensated and the gains derived converges (exit 0).
    let text = std::fs::read_to_string(&scenario)
        .unwrap()
        .replace("delay_compensation = false", "delay_compensation = true")
        .replace("gains = \"fixed\"", "gains = \"derived\"");
    let fixed = dir.join("compensated.toml");
    std::fs::write(&fixed, text).unwrap();
    let out = ctwin(&[
        "run",
        "--scenario",
        fixed.to_str().unwrap(),
        "--fast",
        "--out",
        dir.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{stdout}");
    std::fs::remove_dir_all(&dir).ok();
}
