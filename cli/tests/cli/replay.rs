//! `ctwin replay`: a run recorded with the tracker's regions every frame re-runs through the identical
//! tracker and controller to the same vision poses and commands; files that cannot be
//! replayed are one-line errors with exit code 2.

use super::common::*;
use ctwin_scenarios::summary::RunSummary;

/// Record the hold below under `law` (the scenario's own when `None`), replay it, and check
/// that every frame's vision pose, mode and command come out the same. Returns the run's
/// folder, the scenario file and the run's summary.
fn record_and_replay(
    tag: &str,
    law: Option<&str>,
) -> (std::path::PathBuf, std::path::PathBuf, RunSummary) {
    let dir = std::env::temp_dir().join(format!("ctwin-replay-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scenario = dir.join("hold.toml");
    // A hold under 120 g with a hex key over the marker for a while: closed loop, the
    // prediction while blind, the kinematics-predicted regions, and back.
    std::fs::write(
        &scenario,
        "name = \"hold\"\nseed = 3\n[manipulator]\nload_g = 120.0\n[control]\nmode = \"closed\"\n\
         [path]\nkind = \"hold\"\nposition_mm = [16.7, 0.0, 117.5]\nduration_s = 1.5\n\
         [occlusion]\nstart_s = 0.6\nend_s = 0.9\n\
         [render]\nsupersampling = 1\n[output]\nregions_every = 1\nplots = false\n",
    )
    .unwrap();
    let mut args = vec![
        "run",
        "--scenario",
        scenario.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ];
    if let Some(law) = law {
        args.extend(["--law", law]);
    }
    let run = ctwin(&args);
    assert!(run.status.success(), "{:?}", stderr_lines(&run));
    let mcap = dir.join("hold/run.mcap");
    let out = ctwin(&["replay", "--mcap", mcap.to_str().unwrap(), "--json"]);
    assert!(out.status.success(), "{:?}", stderr_lines(&out));
    let v = json_of(&out);
    eprintln!("{v:#}");
    assert_eq!(v["frames"], 90);
    assert_eq!(v["frames_with_images"], 90);
    let arm = &v["arms"][0];
    assert_eq!(arm["name"], "arm");
    assert_eq!(arm["frames_compared"], 90);
    assert_eq!(arm["vision_presence_differs"], 0);
    assert_eq!(arm["mode_differs"], 0);
    let num = |a: &str, b: &str| arm[a][b].as_f64().unwrap();
    assert!(num("vision_position_mm", "max") <= 1e-9, "{arm}");
    assert!(num("vision_orientation_deg", "max") <= 1e-9, "{arm}");
    assert!(num("rate", "max") <= 1e-12, "{arm}");
    // The key hid the marker for a while: the replay went through blind frames too.
    let summary = RunSummary::read(&dir.join("hold/summary.json")).unwrap();
    assert!(summary.arms[0].modes.predicted_frames > 10);
    (dir, scenario, summary)
}

#[test]
fn a_tracking_run_replays_bit_for_bit() {
    let (dir, _, summary) = record_and_replay("tracking", Some("tracking"));
    assert_eq!(summary.law.as_deref(), Some("tracking"));
    assert_eq!(summary.arms[0].law, "tracking");
    assert_eq!(summary.single_arm.unwrap().controller.law, "tracking");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_run_recorded_every_frame_replays_to_the_same_poses_and_commands() {
    let (dir, scenario, summary) = record_and_replay("paper", None);
    assert_eq!(summary.law.as_deref(), Some("paper_pd"));
    let mcap = dir.join("hold/run.mcap");

    // What cannot be replayed: one line, exit 2.
    let bytes = std::fs::read(&mcap).unwrap();
    std::fs::write(dir.join("text.mcap"), "not a recording").unwrap();
    std::fs::write(dir.join("cut.mcap"), &bytes[..bytes.len() / 3]).unwrap();
    let no_images = dir.join("noimg.toml");
    std::fs::write(
        &no_images,
        std::fs::read_to_string(&scenario)
            .unwrap()
            .replace("name = \"hold\"", "name = \"noimg\"")
            .replace("regions_every = 1", "regions_every = 0")
            .replace("duration_s = 1.5", "duration_s = 0.2"),
    )
    .unwrap();
    let run = ctwin(&[
        "run",
        "--scenario",
        no_images.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(run.status.success());
    for (file, says) in [
        ("text.mcap", "not an MCAP file"),
        ("cut.mcap", "truncated"),
        ("noimg/run.mcap", "no tracker regions"),
        ("missing.mcap", "missing.mcap"),
    ] {
        let out = ctwin(&["replay", "--mcap", dir.join(file).to_str().unwrap()]);
        assert_eq!(out.status.code(), Some(2), "{file}");
        let lines = stderr_lines(&out);
        assert_eq!(lines.len(), 1, "{file}: {lines:?}");
        assert!(lines[0].contains(says), "{file}: {lines:?}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_recording_through_a_camera_on_its_own_clock_replays_its_frames_at_their_cycles_and_stamps() {
    let dir = std::env::temp_dir().join(format!("ctwin-replay-clock-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scenario = dir.join("hold.toml");
    // The hold above through a 15 Hz camera 100 ms late: a frame in about one cycle of four.
    std::fs::write(
        &scenario,
        "name = \"hold\"\nseed = 3\n[manipulator]\nload_g = 120.0\n\
         [camera]\nrate_hz = 15.0\nlatency_ms = 100.0\nlatency_jitter_ms = 5.0\n\
         [control]\nmode = \"closed\"\n\
         [path]\nkind = \"hold\"\nposition_mm = [16.7, 0.0, 117.5]\nduration_s = 1.5\n\
         [occlusion]\nstart_s = 0.6\nend_s = 0.9\n\
         [render]\nsupersampling = 1\n[output]\nregions_every = 1\nplots = false\n",
    )
    .unwrap();
    let run = ctwin(&[
        "run",
        "--scenario",
        scenario.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ]);
    // The hex key hides the marker for a third of this short hold: whether it converged is
    // not what this checks.
    assert!(
        matches!(run.status.code(), Some(0 | 4)),
        "{:?}",
        stderr_lines(&run)
    );
    let summary = RunSummary::read(&dir.join("hold/summary.json")).unwrap();
    let arm = &summary.arms[0];
    let tracked = arm.vision_error.frames_with_vision + arm.tracker_losses.frames;
    let mcap = dir.join("hold/run.mcap");
    let out = ctwin(&["replay", "--mcap", mcap.to_str().unwrap(), "--json"]);
    assert!(out.status.success(), "{:?}", stderr_lines(&out));
    let v = json_of(&out);
    eprintln!("{v:#}");
    // Images only of the cycles that read a frame, each replayed in its cycle at its
    // mid-exposure stamp, with the states of the cycles before the first frame to judge it
    // by: the same vision poses, modes and commands as the run.
    assert_eq!(v["frames_with_images"].as_u64().unwrap() as usize, tracked);
    assert!(
        tracked as u64 * 6 < v["frames"].as_u64().unwrap() * 2,
        "{v}"
    );
    let arm = &v["arms"][0];
    assert_eq!(arm["vision_presence_differs"], 0);
    assert_eq!(arm["mode_differs"], 0);
    let num = |a: &str, b: &str| arm[a][b].as_f64().unwrap();
    assert!(num("vision_position_mm", "max") <= 1e-9, "{arm}");
    assert!(num("rate", "max") <= 1e-12, "{arm}");
}
