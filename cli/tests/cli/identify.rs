//! `ctwin identify` as a user calls it: a short recorded motion identifies and writes a plant
//! file that a scenario runs with; recordings that cannot identify anything (not MCAP, no
//! motion, the marker never seen, a single cycle) are one-line errors with exit code 2.

use super::common::*;
use std::path::{Path, PathBuf};

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ctwin-identify-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Record scenario text `body` (named `name`) into `dir`; the MCAP's path.
fn record(dir: &Path, name: &str, body: &str) -> PathBuf {
    let scenario = dir.join(format!("{name}.toml"));
    std::fs::write(&scenario, format!("name = \"{name}\"\n{body}")).unwrap();
    let run = ctwin(&[
        "run",
        "--scenario",
        scenario.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(run.status.success(), "{:?}", stderr_lines(&run));
    dir.join(name).join("run.mcap")
}

const CAMERA: &str = "[camera]\nposition_mm = [-35.0, -15.0, 120.0]\nlook_at_mm = [25.0, -15.0, 120.0]\n\
                      down = [0.0, 1.0, 0.0]\n[render]\nsupersampling = 1\n[output]\nimages_every = 0\nplots = false\n";

#[test]
fn a_recorded_motion_identifies_into_a_plant_file_that_a_scenario_runs() {
    let dir = temp_dir("motion");
    let mcap = record(
        &dir,
        "sweep",
        &format!(
            "frame_rate_hz = 30\n[manipulator]\nload_g = 60.0\n[control]\nmode = \"open\"\n\
             [path]\nkind = \"waypoints\"\nspeed_mm_s = 15.0\n\
             [[path.waypoints]]\nposition_mm = [25.0, -18.0, 120.0]\n\
             [[path.waypoints]]\nposition_mm = [15.0, -25.0, 105.0]\nrpy_deg = [20.0, 0.0, 30.0]\n\
             [[path.waypoints]]\nposition_mm = [35.0, -10.0, 135.0]\nrpy_deg = [-10.0, 10.0, -30.0]\n{CAMERA}"
        ),
    );
    let plant = dir.join("plant.toml");
    let out = ctwin(&[
        "identify",
        "--mcap",
        mcap.to_str().unwrap(),
        "--out",
        plant.to_str().unwrap(),
    ]);
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    eprintln!("{text}");
    assert!(out.status.success(), "{:?}", stderr_lines(&out));
    assert!(text.contains("registration ll_T_tc"), "{text}");
    assert!(text.contains("θ gain segment 1"), "{text}");
    // A scenario runs the identified twin with the identified registration.
    let scenario = dir.join("identified.toml");
    let camera = CAMERA.replace(
        "down = [0.0, 1.0, 0.0]\n",
        "down = [0.0, 1.0, 0.0]\nregistration = \"plant.toml\"\n",
    );
    std::fs::write(
        &scenario,
        format!(
            "name = \"identified\"\n[manipulator]\nload_g = 60.0\nplant = \"plant.toml\"\n\
             [control]\nmode = \"closed\"\n[path]\nkind = \"hold\"\nposition_mm = [25.0, -18.0, 120.0]\n\
             duration_s = 0.5\n{camera}"
        ),
    )
    .unwrap();
    let run = ctwin(&[
        "run",
        "--scenario",
        scenario.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(run.status.success(), "{:?}", stderr_lines(&run));
    // JSON form.
    let out = ctwin(&["identify", "--mcap", mcap.to_str().unwrap(), "--json"]);
    assert!(out.status.success(), "{:?}", stderr_lines(&out));
    let v = json_of(&out);
    assert_eq!(v["parameters"].as_array().unwrap().len(), 18);
    assert!(v["residual_rms_m"].as_f64().unwrap() < 1e-3, "{v}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn recordings_that_cannot_identify_anything_are_one_line_errors() {
    let dir = temp_dir("bad");
    let expect_error = |mcap: &Path, needle: &str| {
        let out = ctwin(&["identify", "--mcap", mcap.to_str().unwrap()]);
        let lines = stderr_lines(&out);
        assert_eq!(out.status.code(), Some(2), "{lines:?}");
        assert_eq!(lines.len(), 1, "{lines:?}");
        assert!(lines[0].contains(needle), "{lines:?}");
        assert!(!lines[0].contains("NaN"), "{lines:?}");
    };
    // Not a recording at all.
    let text = dir.join("notes.mcap");
    std::fs::write(&text, "not an mcap").unwrap();
    expect_error(&text, "not an MCAP file");
    expect_error(&dir.join("missing.mcap"), "missing.mcap");
    // A held pose: the marker seen throughout, nothing moved.
    let hold = record(
        &dir,
        "still",
        &format!(
            "frame_rate_hz = 30\n[manipulator]\nload_g = 20.0\n[control]\nmode = \"open\"\n\
             [path]\nkind = \"hold\"\nposition_mm = [25.0, -18.0, 120.0]\nduration_s = 1.0\n{CAMERA}"
        ),
    );
    expect_error(&hold, "no motion");
    // One cycle: one pose.
    let one = record(
        &dir,
        "one",
        &format!(
            "frame_rate_hz = 30\n[manipulator]\nload_g = 20.0\n[control]\nmode = \"open\"\n\
             [path]\nkind = \"hold\"\nposition_mm = [25.0, -18.0, 120.0]\nduration_s = 0.02\n{CAMERA}"
        ),
    );
    expect_error(&one, "vision in 1 of 1 cycles");
    // The camera looks away: the marker is never seen.
    let blind = record(
        &dir,
        "blind",
        &format!(
            "frame_rate_hz = 30\n[manipulator]\nload_g = 20.0\n[control]\nmode = \"open\"\n\
             [path]\nkind = \"hold\"\nposition_mm = [25.0, -18.0, 120.0]\nduration_s = 0.3\n{}",
            CAMERA.replace(
                "look_at_mm = [25.0, -15.0, 120.0]",
                "look_at_mm = [-35.0, -15.0, 300.0]"
            )
        ),
    );
    expect_error(&blind, "vision in 0 of");
    let _ = std::fs::remove_dir_all(&dir);
}
