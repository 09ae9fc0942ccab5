//! `ctwin markers`: the catalog, textures and printable sheets.

use super::common::*;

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
    // The first ids and the last: every id of the catalog has its strip.
    let last = ctwin_assets::Catalog::committed().unwrap().counts.markers - 1;
    let ids = format!("0,1,2,{last}");
    let out = ctwin(&[
        "markers",
        "sheet",
        "--ids",
        &ids,
        "--out",
        svg.to_str().unwrap(),
    ]);
    assert!(out.status.success());
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.contains("mm\" height=") && text.contains("10 mm") && text.contains("id 2"));
    assert!(
        text.contains(&format!("id {last}<")),
        "no strip of marker {last}"
    );
    let past = (last + 1).to_string();
    let out = ctwin(&[
        "markers",
        "sheet",
        "--ids",
        &past,
        "--out",
        svg.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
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
