//! `ctwin fk`, `ik` and `rig` as a user calls them: JSON on stdout, one-line errors and exit
//! code 2 for bad input.

use super::common::*;
use std::process::Output;

#[test]
fn fk_prints_every_frame_in_mm() {
    let out = ctwin(&["fk", "--config", "0,20,0,0,0,0"]);
    assert!(out.status.success());
    let v = json_of(&out);
    // Straight: tip at 20 + 40 + 10 + 25 + 15 = 110 mm along z.
    let z = v["tip"]["position_mm"][2].as_f64().unwrap();
    assert!((z - 110.0).abs() < 1e-9, "{z}");
    for frame in ["tc", "1b", "1e", "2b", "2e", "tip"] {
        assert!(
            v["frames"][frame]["position_mm"].is_array(),
            "missing {frame}"
        );
    }
    assert_eq!(v["centerline_mm"]["segment1"].as_array().unwrap().len(), 11);
}

#[test]
fn ik_reaches_what_fk_gives() {
    // Take a tip pose from fk and ask ik for it.
    let fk = json_of(&ctwin(&["fk", "--config", "-20,35,50,30,70,-100"]));
    let p = &fk["tip"]["position_mm"];
    let r = &fk["tip"]["rpy_deg"];
    let list = |a: &serde_json::Value| {
        (0..3)
            .map(|i| a[i].as_f64().unwrap().to_string())
            .collect::<Vec<_>>()
            .join(",")
    };
    let out = ctwin(&["ik", "--target-mm", &list(p), "--target-rpy-deg", &list(r)]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v = json_of(&out);
    assert_eq!(v["converged"], true);
    assert!(v["position_error_mm"].as_f64().unwrap() < 1e-6);
    for i in 0..3 {
        let reached = v["tip"]["position_mm"][i].as_f64().unwrap();
        assert!((reached - p[i].as_f64().unwrap()).abs() < 1e-6);
    }
}

#[test]
fn ik_of_an_unreachable_target_says_so() {
    let out = ctwin(&["ik", "--target-mm", "0,0,400"]);
    assert_eq!(out.status.code(), Some(1));
    let v = json_of(&out);
    assert_eq!(v["converged"], false);
    assert_eq!(v["status"], "unreachable");
    let err = v["position_error_mm"].as_f64().unwrap();
    assert!((err - 210.0).abs() < 1e-3, "{err}");
    assert!(String::from_utf8_lossy(&out.stderr).contains("unreachable"));
}

#[test]
fn bad_input_is_one_line_and_exit_code_2() {
    let cases: &[&[&str]] = &[
        &["fk", "--config", "1,2,3"],
        &["fk", "--config", "1,2,3,4,5,x"],
        &["fk", "--config", "1,2,3,4,5,NaN"],
        &["fk", "--config", "1,2,3,4,5,inf"],
        &["fk"],
        &["ik", "--target-mm", "1,2"],
        &["ik", "--target-mm", "1,2,3", "--target-rpy-deg", "0,nan,0"],
        &["frobnicate"],
        &["rig", "--rig", "/nonexistent/rig.toml"],
        &[
            "rig",
            "--from-ros",
            "/nonexistent/l.yaml",
            "/nonexistent/r.yaml",
        ],
    ];
    for args in cases {
        let out = ctwin(args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(stderr.trim_end().lines().count(), 1, "{args:?}: {stderr}");
        assert!(stderr.starts_with("error:"), "{args:?}: {stderr}");
        assert!(out.stdout.is_empty(), "{args:?}");
    }
}

#[test]
fn negative_values_are_accepted() {
    let out = ctwin(&["fk", "--config", "-10,20,-30,0,45,-90"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn rig_prints_a_file_it_can_read_back() {
    let out = ctwin(&["rig"]);
    assert!(out.status.success());
    let dir = std::env::temp_dir().join(format!("ctwin-rig-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("rig.toml");
    std::fs::write(&path, &out.stdout).unwrap();
    let again = ctwin(&["rig", "--rig", path.to_str().unwrap()]);
    assert!(again.status.success());
    // Lenses print identically; the extrinsics go through a rotation matrix and back, so
    // compare them as numbers.
    let text = |o: &Output| String::from_utf8_lossy(&o.stdout).to_string();
    let (first, second) = (text(&out), text(&again));
    let split = |t: &str| t.split("[ll_T_rl]").map(str::to_string).collect::<Vec<_>>();
    assert_eq!(split(&first)[0], split(&second)[0]);
    let numbers = |t: &str| -> Vec<f64> {
        split(t)[1]
            .split(|c: char| !(c.is_ascii_digit() || c == '.' || c == '-' || c == 'e'))
            .filter_map(|w| w.parse().ok())
            .collect()
    };
    let (a, b) = (numbers(&first), numbers(&second));
    assert_eq!(a.len(), 6);
    for (x, y) in a.iter().zip(&b) {
        assert!((x - y).abs() < 1e-12, "{x} vs {y}");
    }
    let cal = json_of(&ctwin(&["rig", "--calibration"]));
    assert_eq!(cal["left"]["distortion_model"], "plumb_bob");
    assert_eq!(cal["right"]["P"].as_array().unwrap().len(), 12);
    // A broken file names its line and field.
    std::fs::write(
        &path,
        String::from_utf8_lossy(&out.stdout).replacen("width = 1920", "width = -3", 1),
    )
    .unwrap();
    let bad = ctwin(&["rig", "--rig", path.to_str().unwrap()]);
    assert_eq!(bad.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&bad.stderr);
    assert!(
        stderr.contains("rig.toml:5:") && stderr.contains("left.width"),
        "{stderr}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// A ROS `camera_calibration` pair, written in that format from the calibration messages
/// `ctwin rig --calibration` prints, imports to the default rig and agrees with it; another
/// lens model is refused by name.
#[test]
fn rig_imports_a_ros_calibration_pair() {
    let cal = json_of(&ctwin(&["rig", "--calibration"]));
    let dir = std::env::temp_dir().join(format!("ctwin-ros-rig-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let yaml = |lens: &serde_json::Value, model: &str| {
        let list = |key: &str| {
            lens[key]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        };
        format!(
            "image_width: {}\nimage_height: {}\ncamera_name: narrow_stereo\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [{}]\ndistortion_model: {model}\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [{}]\nrectification_matrix:\n  rows: 3\n  cols: 3\n  data: [{}]\nprojection_matrix:\n  rows: 3\n  cols: 4\n  data: [{}]\n",
            lens["width"],
            lens["height"],
            list("K"),
            list("D"),
            list("R"),
            list("P")
        )
    };
    let (l, r) = (dir.join("left.yaml"), dir.join("right.yaml"));
    std::fs::write(&l, yaml(&cal["left"], "plumb_bob")).unwrap();
    std::fs::write(&r, yaml(&cal["right"], "plumb_bob")).unwrap();
    let known = dir.join("known.toml");
    std::fs::write(&known, &ctwin(&["rig"]).stdout).unwrap();
    let out = dir.join("imported.toml");
    let args = [
        "rig",
        "--from-ros",
        l.to_str().unwrap(),
        r.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--rig",
        known.to_str().unwrap(),
    ];
    let imported = ctwin(&args);
    let stderr = String::from_utf8_lossy(&imported.stderr);
    assert!(imported.status.success(), "{stderr}");
    assert!(stderr.contains("agrees with"), "{stderr}");
    assert!(
        ctwin(&["rig", "--rig", out.to_str().unwrap()])
            .status
            .success()
    );
    std::fs::write(&r, yaml(&cal["right"], "equidistant")).unwrap();
    let refused = ctwin(&args);
    assert_eq!(refused.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&refused.stderr).contains("equidistant"));
    std::fs::remove_dir_all(&dir).ok();
}
