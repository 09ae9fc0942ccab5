//! `ctwin rod` and `ctwin sim-arm`: the documented keys, and errors that name file, line and
//! field.

use super::common::*;

fn example(name: &str) -> String {
    format!("{}/../examples/{name}", env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn rod_prints_the_documented_json_keys() {
    let out = ctwin(&["rod", &example("rod-quarter-arc.toml"), "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v = json_of(&out);
    for key in [
        "tip_position",
        "tip_rotation",
        "base_force",
        "base_moment",
        "iterations",
        "residual",
        "centerline",
    ] {
        assert!(!v[key].is_null(), "missing {key}");
    }
    // The clamp carries the whole weight: wire (6450 kg/m³ · π (0.5 mm)² · 50 mm) + 10 g.
    let weight = (6450.0 * std::f64::consts::PI * 0.25e-6 * 0.05 + 0.01) * 9.81;
    assert!((v["base_force"][2].as_f64().unwrap() + weight).abs() < 1e-9);
    assert_eq!(v["tip_rotation"].as_array().unwrap().len(), 3);
    let text = ctwin(&["rod", &example("rod-quarter-arc.toml")]);
    assert!(String::from_utf8_lossy(&text.stdout).contains("tip position (m)"));
}

#[test]
fn rod_spec_errors_name_file_line_and_field() {
    let dir = std::env::temp_dir().join(format!("ctwin-rod-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bad.toml");
    let good = std::fs::read_to_string(example("rod-quarter-arc.toml")).unwrap();
    std::fs::write(
        &path,
        good.replacen("radius = 0.0005", "radius = -0.0005", 1),
    )
    .unwrap();
    let out = ctwin(&["rod", path.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("bad.toml:4:") && stderr.contains("radius"),
        "{stderr}"
    );
    assert_eq!(stderr.trim_end().lines().count(), 1);
    let missing = ctwin(&["rod", "/nonexistent/rod.toml"]);
    assert_eq!(missing.status.code(), Some(2));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn an_absurd_finite_curvature_is_refused_in_one_line_with_exit_2() {
    let dir = std::env::temp_dir().join(format!("ctwin-rod-absurd-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("absurd.toml");
    let good = std::fs::read_to_string(example("rod-quarter-arc.toml")).unwrap();
    std::fs::write(
        &path,
        good.replacen("u = [0.0, 31.4159, 0.0]", "u = [1e300, 1e300, 1e300]", 1),
    )
    .unwrap();
    let out = ctwin(&["rod", path.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("integration steps"), "{stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn sim_arm_sags_under_load_and_matches_the_model_without() {
    let run = |load: &str, mismatch: &str| {
        let out = ctwin(&[
            "sim-arm",
            "--config",
            "0,40,45,0,60,180",
            "--load-g",
            load,
            "--mismatch",
            mismatch,
            "--json",
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        json_of(&out)["position_difference_mm"].as_f64().unwrap()
    };
    let loaded = run("120", "on");
    let unloaded = run("0", "off");
    assert!(loaded > 10.0 && loaded < 25.0, "{loaded}");
    // Own weight only (≈ 12 g of arm): under a few mm.
    assert!(unloaded < 2.0, "{unloaded}");
    let bad = ctwin(&["sim-arm", "--config", "0,400,0,0,0,0"]);
    assert_eq!(bad.status.code(), Some(2));
    let bad = ctwin(&["sim-arm", "--config", "0,40,0,0,0,0", "--load-g", "-5"]);
    assert_eq!(bad.status.code(), Some(2));
}
