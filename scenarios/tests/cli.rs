//! The `ctwin` binary as a user calls it: JSON on stdout, one-line errors and exit code 2 for
//! bad input.

use std::process::{Command, Output};

fn ctwin(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ctwin"))
        .args(args)
        .output()
        .expect("ctwin runs")
}

fn json_of(out: &Output) -> serde_json::Value {
    serde_json::from_slice(&out.stdout).expect("stdout is JSON")
}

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

#[test]
fn markers_commands_generate_texture_and_sheet() {
    let catalog = format!("{}/../assets/markers.json", env!("CARGO_MANIFEST_DIR"));
    let check = ctwin(&["markers", "generate", "--check", "--out", &catalog]);
    assert!(
        check.status.success(),
        "{}",
        String::from_utf8_lossy(&check.stderr)
    );
    assert!(String::from_utf8_lossy(&check.stdout).contains("paper: 69 cycled"));
    let dir = std::env::temp_dir().join(format!("ctwin-markers-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let png = dir.join("tex.png");
    let out = ctwin(&[
        "markers",
        "texture",
        "--id",
        "3",
        "--px-per-mm",
        "20",
        "--out",
        png.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let map: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("tex.json")).unwrap()).unwrap();
    for key in [
        "circumference_mm",
        "height_mm",
        "px_per_mm",
        "column0_angle_rad",
        "u_direction",
        "v0_z_mm",
        "v_direction",
        "corners",
        "pattern_centres",
    ] {
        assert!(!map[key].is_null(), "tex.json lacks {key}");
    }
    assert_eq!(map["corners"].as_array().unwrap().len(), 24);
    assert_eq!(map["pattern_centres"].as_array().unwrap().len(), 6);
    assert!(std::fs::metadata(&png).unwrap().len() > 100);
    let svg = dir.join("sheet.svg");
    let out = ctwin(&[
        "markers",
        "sheet",
        "--ids",
        "0,1,2",
        "--out",
        svg.to_str().unwrap(),
    ]);
    assert!(out.status.success());
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.contains("mm\" height=") && text.contains("10 mm") && text.contains("id 2"));
    for bad in [
        vec![
            "markers",
            "texture",
            "--id",
            "999999",
            "--out",
            png.to_str().unwrap(),
        ],
        vec![
            "markers",
            "texture",
            "--id",
            "1",
            "--px-per-mm",
            "0",
            "--out",
            png.to_str().unwrap(),
        ],
        vec![
            "markers",
            "sheet",
            "--ids",
            "1,x",
            "--out",
            svg.to_str().unwrap(),
        ],
    ] {
        let out = ctwin(&bad);
        assert_eq!(out.status.code(), Some(2), "{bad:?}");
        assert_eq!(
            String::from_utf8_lossy(&out.stderr)
                .trim_end()
                .lines()
                .count(),
            1
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn render_writes_images_and_truth_for_the_example_scene() {
    let scene = format!(
        "{}/../render/scenes/example.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    let dir = std::env::temp_dir().join(format!("ctwin-render-{}", std::process::id()));
    let out = ctwin(&["render", "--scene", &scene, "--out", dir.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for f in ["left.png", "right.png", "truth.json"] {
        assert!(dir.join(f).exists(), "missing {f}");
    }
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("truth.json")).unwrap()).unwrap();
    let marker = &truth["left"]["markers"][0];
    assert_eq!(marker["id"], 3);
    let z = marker["ll_T_wm"]["position_mm"][2].as_f64().unwrap();
    assert!((z - 62.0).abs() < 1.0, "{z}");
    let visible = marker["corners"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|c| c["visible"] == true)
        .count();
    assert!(visible >= 8, "{visible}");
    // A bad scene names its line and field.
    let bad = dir.join("bad.toml");
    std::fs::write(
        &bad,
        std::fs::read_to_string(&scene).unwrap().replacen(
            "supersampling = 2",
            "supersampling = 9",
            1,
        ),
    )
    .unwrap();
    let out = ctwin(&[
        "render",
        "--scene",
        bad.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("render.supersampling") && stderr.contains("bad.toml:"),
        "{stderr}"
    );
    std::fs::write(
        &bad,
        std::fs::read_to_string(&scene).unwrap().replacen(
            "supersampling = 2",
            "supersampling = 2\nmsaa_samples = 2",
            1,
        ),
    )
    .unwrap();
    let out = ctwin(&[
        "render",
        "--scene",
        bad.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("render.msaa_samples") && stderr.contains("bad.toml:13"),
        "{stderr}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn track_finds_the_marker_that_render_drew() {
    let root = env!("CARGO_MANIFEST_DIR");
    let scene = format!("{root}/../render/scenes/example.toml");
    let rig = format!("{root}/../controller/rigs/default.toml");
    let dir = std::env::temp_dir().join(format!("ctwin-track-{}", std::process::id()));
    let out = ctwin(&["render", "--scene", &scene, "--out", dir.to_str().unwrap()]);
    assert!(out.status.success());
    let (left, right) = (dir.join("left.png"), dir.join("right.png"));
    let out = ctwin(&[
        "track",
        "--left",
        left.to_str().unwrap(),
        "--right",
        right.to_str().unwrap(),
        "--rig",
        &rig,
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v = json_of(&out);
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("truth.json")).unwrap()).unwrap();
    let expected = &truth["left"]["markers"][0]["ll_T_wm"]["position_mm"];
    let markers = v["markers"].as_array().unwrap();
    assert_eq!(markers.len(), 15, "the default set");
    for m in markers {
        if m["id"] == 3 {
            assert_eq!(m["status"], "tracked");
            for k in 0..3 {
                let d = m["position_mm"][k].as_f64().unwrap() - expected[k].as_f64().unwrap();
                assert!(d.abs() < 0.2, "axis {k}: {d} mm");
            }
            assert_eq!(m["rotation"].as_array().unwrap().len(), 3);
            assert!(m["rms_px"][0].as_f64().unwrap() < 0.6);
        } else {
            assert_eq!(m["status"], "lost", "{m}");
            assert!(m["position_mm"].is_null());
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn track_takes_any_image_without_panicking() {
    let root = env!("CARGO_MANIFEST_DIR");
    let rig = format!("{root}/../controller/rigs/default.toml");
    let dir = std::env::temp_dir().join(format!("ctwin-track-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = |name: &str| dir.join(name).to_str().unwrap().to_string();
    let (w, h) = (1920u32, 1080u32);
    image::RgbImage::from_pixel(w, h, image::Rgb([0, 0, 0]))
        .save(path("black.png"))
        .unwrap();
    image::RgbImage::from_pixel(w, h, image::Rgb([255, 255, 255]))
        .save(path("white.png"))
        .unwrap();
    image::GrayImage::from_pixel(w, h, image::Luma([128]))
        .save(path("grey.png"))
        .unwrap();
    let mut state = 12345u32;
    let noise = image::RgbImage::from_fn(w, h, |_, _| {
        state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
        let v = (state >> 24) as u8;
        image::Rgb([v, v, v])
    });
    noise.save(path("noise.png")).unwrap();
    noise.save(path("noise.jpg")).unwrap();
    image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_pixel(w, h, image::Luma([30000]))
        .save(path("grey16.png"))
        .unwrap();
    image::RgbImage::new(640, 480)
        .save(path("small.png"))
        .unwrap();
    std::fs::write(path("text.png"), "not an image").unwrap();
    let track = |l: &str, r: &str| {
        ctwin(&[
            "track",
            "--left",
            &path(l),
            "--right",
            &path(r),
            "--rig",
            &rig,
            "--json",
        ])
    };
    for (l, r) in [
        ("black.png", "black.png"),
        ("white.png", "white.png"),
        ("grey.png", "grey16.png"),
        ("noise.png", "noise.jpg"),
    ] {
        let out = track(l, r);
        assert!(
            out.status.success(),
            "{l} {r}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v = json_of(&out);
        assert!(
            v["markers"]
                .as_array()
                .unwrap()
                .iter()
                .all(|m| m["status"] == "lost"),
            "{l} {r}: {v}"
        );
    }
    for (l, r, says) in [
        ("small.png", "small.png", "640×480"),
        ("text.png", "black.png", "text.png"),
        ("missing.png", "black.png", "missing.png"),
    ] {
        let out = track(l, r);
        assert_eq!(out.status.code(), Some(2), "{l}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        let lines: Vec<&str> = stderr
            .lines()
            .filter(|l| !l.contains("XDG_RUNTIME_DIR"))
            .collect();
        assert_eq!(lines.len(), 1, "{stderr}");
        assert!(lines[0].contains(says), "{stderr}");
    }
    let out = ctwin(&[
        "track",
        "--left",
        &path("black.png"),
        "--right",
        &path("black.png"),
        "--rig",
        &rig,
        "--markers",
        "3,3",
    ]);
    assert_eq!(out.status.code(), Some(2));
    // Regression: a catalog whose counts disagree with its lists used to panic (index out
    // of bounds in assets/src/catalog.rs); it is now one line naming the field, exit 2.
    let committed = std::fs::read_to_string(format!("{root}/../assets/markers.json")).unwrap();
    let bad = committed.replacen("\"groups\": 56", "\"groups\": 560", 1);
    assert_ne!(bad, committed);
    std::fs::write(path("bad-catalog.json"), bad).unwrap();
    let out = ctwin(&[
        "track",
        "--left",
        &path("black.png"),
        "--right",
        &path("black.png"),
        "--rig",
        &rig,
        "--catalog",
        &path("bad-catalog.json"),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    let lines: Vec<&str> = stderr
        .lines()
        .filter(|l| !l.contains("XDG_RUNTIME_DIR"))
        .collect();
    assert_eq!(lines.len(), 1, "{stderr}");
    assert!(lines[0].contains("counts.groups"), "{stderr}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn run_rejects_a_malformed_scenario_with_file_line_and_field() {
    let root = env!("CARGO_MANIFEST_DIR");
    let good = std::fs::read_to_string(format!("{root}/scenarios/cube-120g-closed.toml")).unwrap();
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
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("hold/summary.json")).unwrap())
            .unwrap();
    let frames = summary["frames"].as_u64().unwrap();
    assert_eq!(frames, 60);
    assert!(
        summary["following_error"]["position_mm"]["mean"]
            .as_f64()
            .unwrap()
            .is_finite()
    );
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
    let count = |t: &str| counts.get(t).map_or(0, |c| c.1);
    let schema = |t: &str| counts.get(t).map_or(String::new(), |c| c.0.clone());
    assert_eq!(count("/tf"), frames, "{counts:?}");
    assert_eq!(count("/tip/target"), frames);
    assert_eq!(count("/tip/true"), frames);
    assert_eq!(count("/control/state"), frames);
    assert!(count("/tip/vision") > frames / 2);
    assert_eq!(count("/scene"), frames);
    assert_eq!(count("/ll/image"), frames.div_ceil(20));
    assert_eq!(count("/rl/calibration"), frames.div_ceil(20));
    assert!(
        count("/control/mode_switch") >= 1,
        "the start is a switch into closed loop"
    );
    assert_eq!(schema("/tf"), "foxglove.FrameTransforms");
    assert_eq!(schema("/ll/image"), "foxglove.CompressedImage");
    assert_eq!(schema("/ll/calibration"), "foxglove.CameraCalibration");
    assert_eq!(schema("/tip/true"), "foxglove.PoseInFrame");
    assert_eq!(schema("/scene"), "foxglove.SceneUpdate");
    // Every frame of DESIGN.md §2 is in the transform tree (protobuf keeps strings verbatim).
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
    // The plots are written and named in the summary.
    for plot in ["path.png", "errors.png"] {
        let img = image::open(dir.join("hold").join(plot)).unwrap();
        assert!(img.width() > 100 && img.height() > 100);
    }
    assert_eq!(summary["plots"].as_array().unwrap().len(), 2);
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
    for t in ["/tf", "/scene", "/tip/true", "/control/state"] {
        assert!(topics.contains(t), "{t} missing: {topics:?}");
    }
    std::fs::remove_dir_all(&dir).ok();
}
