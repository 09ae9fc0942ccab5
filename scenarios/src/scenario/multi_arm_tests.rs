//! The `[[arm]]` form: each arm's plant, controller and path, the camera in `{world}`, and
//! bad arm tables named by file, line and field.

use super::*;
use nalgebra::Vector3;
use std::path::Path;

const TWO_ARMS: &str = r#"
name = "two"
[camera]
position_mm = [-147.5, -60.0, 20.0]
look_at_mm = [-147.5, 25.0, 20.0]
down = [0.0, 0.0, -1.0]
[occlusion]
arm = "right"
start_s = 1.0
end_s = 2.0
[[arm]]
name = "left"
[arm.manipulator]
load_g = 120.0
marker_id = 3
[arm.control]
mode = "closed"
[arm.path]
kind = "hold"
position_mm = [16.7, 0.0, 117.5]
duration_s = 1.0
[[arm.operation_transition]]
start_s = 0.2
end_s = 0.4
[[arm]]
name = "right"
[arm.manipulator]
load_g = 20.0
marker_id = 59
mounting_position_mm = [-295.0, 50.0, 0.0]
mounting_rpy_deg = [-90.0, 0.0, -90.0]
[arm.control]
mode = "open"
[arm.path]
kind = "hold"
position_mm = [16.7, 0.0, 117.5]
duration_s = 2.0
"#;

#[test]
fn arm_tables_give_each_arm_its_plant_controller_path_and_the_camera_in_world() {
    let s = parse_scenario(TWO_ARMS, Path::new("two.toml")).unwrap();
    assert!(s.multi_arm);
    assert_eq!(s.arms.len(), 2);
    let (l, r) = (&s.arms[0], &s.arms[1]);
    assert_eq!((l.name.as_str(), r.name.as_str()), ("left", "right"));
    assert_eq!((l.marker_id, r.marker_id), (3, 59));
    assert!((l.load_kg - 0.12).abs() < 1e-12 && (r.load_kg - 0.02).abs() < 1e-12);
    assert!(l.closed_loop && !r.closed_loop);
    assert_eq!(l.operation_transitions, vec![(0.2, 0.4)]);
    assert!(r.operation_transitions.is_empty());
    assert_eq!(s.occlusion.map(|o| o.arm), Some(1));
    // The camera is in {world}; each arm's registration follows from its own mounting.
    assert!((s.world_t_ll.translation - Vector3::new(-0.1475, -0.06, 0.02)).norm() < 1e-12);
    assert!((s.world_t_ll.rotation * Vector3::z() - Vector3::y()).norm() < 1e-12);
    for k in 0..2 {
        let expected = s.arms[k].params.world_t_tc.inverse() * s.world_t_ll;
        assert_eq!(s.tc_t_ll(k), Some(expected));
    }
    assert_ne!(s.tc_t_ll(0), s.tc_t_ll(1));
    // The run holds each arm to its own path, the shorter one holding its last target.
    let spec = s.loop_spec(false, None);
    assert_eq!(spec.frames(), 120);
    assert_eq!(spec.arms[0].targets.len(), 60);
    assert_eq!(spec.arms[0].operation_transitions, vec![12..24]);
    assert_eq!(
        spec.occlusion.as_ref().map(|o| (o.arm, o.frames.clone())),
        Some((1, 60..120))
    );
}

#[test]
fn bad_arm_tables_name_file_line_and_field() {
    let line_of = |text: &str, needle: &str, nth: usize| {
        text.lines()
            .enumerate()
            .filter(|(_, l)| l.contains(needle))
            .nth(nth)
            .map(|(i, _)| i + 1)
            .unwrap()
    };
    for (from, to, field, needle, nth) in [
        // A second arm of the same name, at its name.
        (
            "name = \"right\"",
            "name = \"left\"",
            "arm[1].name",
            "name = \"left\"",
            1,
        ),
        (
            "name = \"right\"",
            "name = \"r-1\"",
            "arm[1].name",
            "name = \"r-1\"",
            0,
        ),
        // The same marker on both arms, at the second.
        (
            "marker_id = 59",
            "marker_id = 3",
            "arm[1].manipulator.marker_id",
            "marker_id = 3",
            1,
        ),
        (
            "load_g = 20.0",
            "load_g = 900.0",
            "arm[1].manipulator.load_g",
            "load_g = 900.0",
            0,
        ),
        (
            "mode = \"open\"",
            "mode = \"shut\"",
            "arm[1].control.mode",
            "mode = \"shut\"",
            0,
        ),
        (
            "arm = \"right\"",
            "arm = \"middle\"",
            "occlusion.arm",
            "arm = \"middle\"",
            0,
        ),
        (
            "end_s = 0.4",
            "end_s = 0.1",
            "arm[0].operation_transition.end_s",
            "end_s = 0.1",
            0,
        ),
    ] {
        let text = TWO_ARMS.replacen(from, to, 1);
        let e = parse_scenario(&text, Path::new("two.toml"))
            .unwrap_err()
            .to_string();
        let line = line_of(&text, needle, nth);
        assert!(
            e.starts_with(&format!("two.toml:{line}: ")) && e.contains(field),
            "{field}: {e}"
        );
    }
    // Top-level arm tables beside [[arm]] are refused, and so is a camera placed in {tc}.
    let mixed = TWO_ARMS.replace("[occlusion]", "[control]\nmode = \"closed\"\n[occlusion]");
    let e = parse_scenario(&mixed, Path::new("two.toml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains(": arm: "), "{e}");
    let no_camera = TWO_ARMS.replace("look_at_mm = [-147.5, 25.0, 20.0]\n", "");
    let e = parse_scenario(&no_camera, Path::new("two.toml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("camera.position_mm"), "{e}");
    // Neither form: what is missing.
    let e = parse_scenario("name = \"x\"\n", Path::new("x.toml"))
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("x.toml:1: manipulator: missing"), "{e}");
}
