//! `ctwin render` and `ctwin track`: images and truth of a scene file, the tracker on them, and
//! any image (or catalog) a user may hand it without a panic.

use super::common::*;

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
    let refused = |with: &str, field: &str, line: u32| {
        let bad = dir.join("bad.toml");
        let text = std::fs::read_to_string(&scene).unwrap();
        std::fs::write(&bad, text.replacen("supersampling = 2", with, 1)).unwrap();
        let out = ctwin(&[
            "render",
            "--scene",
            bad.to_str().unwrap(),
            "--out",
            dir.to_str().unwrap(),
        ]);
        assert_eq!(out.status.code(), Some(2), "{with}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            stderr.contains(field) && stderr.contains(&format!("bad.toml:{line}:")),
            "{stderr}"
        );
    };
    refused("supersampling = 9", "render.supersampling", 12);
    refused(
        "supersampling = 2\nmsaa_samples = 2",
        "render.msaa_samples",
        13,
    );
    refused(
        "supersampling = 2\nmarker_anisotropy = 3",
        "render.marker_anisotropy",
        13,
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn track_finds_the_marker_that_render_drew() {
    let root = env!("CARGO_MANIFEST_DIR");
    let scene = format!("{root}/../render/scenes/example.toml");
    let rig = format!("{root}/../geometry/rigs/default.toml");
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
    let rig = format!("{root}/../geometry/rigs/default.toml");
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
