//! Scenario files: parsing, named errors, paths, and the shipped files.

use super::*;
use crate::spec::{ImageEncoding, default_tc_t_ll};
use ctwin_geometry::camera::load_rig;
use nalgebra::Vector3;
use std::path::Path;

/// The first arm's targets.
fn targets(s: &Scenario, fast: bool) -> Vec<Pose> {
    s.arms[0].targets(s.dt, s.duration, fast)
}

pub(super) const GOOD: &str = r#"
name = "t"
[manipulator]
load_g = 120.0
[control]
mode = "closed"
[path]
kind = "cube"
size_mm = [20.0, 40.0, 40.0]
centre_mm = [25.0, 0.0, 95.0]
speed_mm_s = 10.0
"#;

#[test]
fn a_cube_scenario_parses_and_walks_the_edges_at_its_speed() {
    let s = parse_scenario(GOOD, Path::new("good.toml")).unwrap();
    assert_eq!(s.dt, 1.0 / 60.0);
    assert!(s.arms[0].closed_loop && s.arms[0].has_mismatch());
    let t = targets(&s, false);
    // The settling hold, then the tour's length at 10 mm/s.
    let length: f64 = t
        .windows(2)
        .map(|w| (w[1].translation - w[0].translation).norm())
        .sum();
    assert!((length - 0.52).abs() < 1e-3, "{length}");
    let max_step = t
        .windows(2)
        .map(|w| (w[1].translation - w[0].translation).norm())
        .fold(0.0, f64::max);
    assert!(max_step <= 0.01 / 60.0 + 1e-12);
    // Orientation: identity on the near face, 45° on the far one.
    let near = t
        .iter()
        .find(|p| (p.translation.x - 0.015).abs() < 1e-9)
        .unwrap();
    let far = t
        .iter()
        .find(|p| (p.translation.x - 0.035).abs() < 1e-9)
        .unwrap();
    assert!(near.rotation.angle() < 1e-9);
    assert!((far.rotation.angle() - std::f64::consts::FRAC_PI_4).abs() < 1e-9);
    assert!(targets(&s, true).len() < t.len() / 2);
}

#[test]
fn bad_fields_name_file_line_and_field() {
    for (from, to, field, line) in [
        ("mode = \"closed\"", "mode = \"half\"", "control.mode", 6),
        ("load_g = 120.0", "load_g = -3.0", "manipulator.load_g", 4),
        (
            "speed_mm_s = 10.0",
            "speed_mm_s = 0.0",
            "path.speed_mm_s",
            11,
        ),
        ("kind = \"cube\"", "kind = \"circle\"", "path.kind", 8),
        (
            "mode = \"closed\"",
            "mode = \"closed\"\nfeed_forward = 2.0",
            "control.feed_forward",
            7,
        ),
        (
            "mode = \"closed\"",
            "mode = \"closed\"\nlaw = \"fuzzy\"",
            "control.law",
            7,
        ),
    ] {
        let text = GOOD.replacen(from, to, 1);
        let e = parse_scenario(&text, Path::new("bad.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("bad.toml:") && e.contains(field), "{e}");
        assert!(e.contains(&format!(":{line}:")), "{e}");
    }
    let e = parse_scenario(
        &GOOD.replace("[control]", "[control]\ngain = 3"),
        Path::new("x.toml"),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("x.toml:"), "{e}");
    // An unknown law or marker source lists what there is.
    let e = parse_scenario(
        &GOOD.replace("mode = \"closed\"", "mode = \"closed\"\nlaw = \"fuzzy\""),
        Path::new("x.toml"),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("known: paper_pd, tracking"), "{e}");
    let e = parse_scenario(
        &format!("{GOOD}\n[tracker]\nsource = \"other\"\n"),
        Path::new("x.toml"),
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("tracker.source") && e.contains("known: ctwin"),
        "{e}"
    );
}

#[test]
fn waypoints_move_at_their_speed_turn_at_the_angular_speed_and_hold() {
    let text = r#"
name = "w"
[manipulator]
load_g = 20.0
[control]
mode = "open"
[path]
kind = "waypoints"
speed_mm_s = 10.0
angular_speed_deg_s = 45.0
[[path.waypoints]]
position_mm = [20.0, 0.0, 100.0]
[[path.waypoints]]
position_mm = [30.0, 0.0, 100.0]
hold_s = 0.5
[[path.waypoints]]
position_mm = [30.0, 0.0, 100.0]
rpy_deg = [90.0, 0.0, 0.0]
speed_mm_s = 2.0
"#;
    let s = parse_scenario(text, Path::new("w.toml")).unwrap();
    assert!(!s.arms[0].closed_loop);
    let t = targets(&s, false);
    let settle = s.settle_frames();
    assert_eq!(settle, 120);
    // 10 mm at 10 mm/s (60 frames), a 0.5 s hold (30), a 90° turn at 45°/s (120).
    assert_eq!(t.len(), settle + 60 + 30 + 120);
    assert!((t[settle + 29].translation.x - 0.025).abs() < 1e-9);
    assert!(t[settle + 60 + 29].rotation.angle() < 1e-12);
    let mid = &t[settle + 90 + 59];
    assert!((mid.rotation.angle() - std::f64::consts::FRAC_PI_4).abs() < 1e-9);
    assert!((t.last().unwrap().rotation.angle() - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
    // A duration cuts the path, or holds its end.
    let cut = parse_scenario(
        &text.replace("name = \"w\"", "name = \"w\"\nduration_s = 1.0"),
        Path::new("w.toml"),
    )
    .unwrap();
    assert_eq!(targets(&cut, false).len(), 60);
    let long = parse_scenario(
        &text.replace("name = \"w\"", "name = \"w\"\nduration_s = 10.0"),
        Path::new("w.toml"),
    )
    .unwrap();
    let lt = targets(&long, false);
    assert_eq!(lt.len(), 600);
    assert_eq!(lt[599], *t.last().unwrap());
    // A leg without a speed where the path has none is refused.
    let e = parse_scenario(
        &text.replace("speed_mm_s = 10.0\n", ""),
        Path::new("w.toml"),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("path.waypoints[1].speed_mm_s"), "{e}");
}

#[test]
fn the_camera_marker_mounting_and_outputs_come_from_the_file() {
    // No [camera]: the documented default registration.
    let s = parse_scenario(GOOD, Path::new("good.toml")).unwrap();
    assert_eq!(s.tc_t_ll(0).unwrap(), default_tc_t_ll());
    assert_eq!(s.arms[0].marker_id, 3);
    assert_eq!(s.output, OutputOptions::default());
    assert_eq!(s.arms[0].params, ArmParameters::default());
    let ll = default_tc_t_ll();
    // The lens looks along +x_tc, image-down along +y_tc, 60 mm from the cube's centre.
    assert!((ll.rotation * Vector3::z() - Vector3::x()).norm() < 1e-12);
    assert!((ll.rotation * Vector3::y() - Vector3::y()).norm() < 1e-12);
    assert!((ll.translation - Vector3::new(-0.035, 0.0, 0.1)).norm() < 1e-12);

    let rig = concat!(env!("CARGO_MANIFEST_DIR"), "/../geometry/rigs/default.toml");
    let text = GOOD.replace(
        "[control]",
        &format!(
            "[camera]\nrig = \"{rig}\"\nposition_mm = [25.0, -60.0, 100.0]\nlook_at_mm = [25.0, 0.0, 100.0]\ndown = [0.0, 0.0, 1.0]\n[control]"
        ),
    ) + "[output]\nimages_every = 0\nplots = false\nimage_format = \"png\"\nregions_every = 1\nimage_scale = 0.25\n\
           [[operation_transition]]\nstart_s = 1.0\nend_s = 2.0\n\
           [[operation_transition]]\nstart_s = 3.0\nend_s = 3.5\n";
    let text = text.replace("load_g = 120.0", "load_g = 120.0\nmarker_id = 7\nmismatch = false\nmounting_rpy_deg = [0.0, 0.0, 0.0]\n[manipulator.geometry]\nsegment1_length_mm = 45.0");
    let s = parse_scenario(&text, Path::new("c.toml")).unwrap();
    assert_eq!(s.arms[0].marker_id, 7);
    assert_eq!(
        s.arms[0]
            .operation_transitions
            .iter()
            .map(|w| s.frames_of(*w))
            .collect::<Vec<_>>(),
        vec![60..120, 180..210]
    );
    assert_eq!(s.arms[0].params.mismatch, Mismatch::none());
    assert!((s.arms[0].params.geometry.segment1_length - 0.045).abs() < 1e-15);
    assert!(s.arms[0].params.world_t_tc.rotation.angle() < 1e-12);
    assert_eq!(s.rig, load_rig(Path::new(rig)).unwrap());
    assert_eq!(s.tracker_rig, s.rig);
    assert!((s.tc_t_ll(0).unwrap().rotation * Vector3::z() - Vector3::y()).norm() < 1e-12);
    assert_eq!(
        s.output,
        OutputOptions {
            mcap: true,
            images: ImageOptions {
                every: 0,
                format: ImageEncoding::Png,
                scale: 0.25,
                regions_every: 1,
            },
            plots: false
        }
    );

    for (from, to, field) in [
        ("marker_id = 7", "marker_id = 9999", "manipulator.marker_id"),
        (
            "images_every = 0",
            "images_every = -1",
            "output.images_every",
        ),
        (
            "image_format = \"png\"",
            "image_format = \"gif\"",
            "output.image_format",
        ),
        (
            "image_scale = 0.25",
            "image_scale = 2.0",
            "output.image_scale",
        ),
        (
            "regions_every = 1",
            "regions_every = -2",
            "output.regions_every",
        ),
        (rig, "no-such-rig.toml", "camera.rig"),
        (
            "look_at_mm = [25.0, 0.0, 100.0]",
            "look_at_mm = [25.0, -60.0, 100.0]",
            "camera.look_at_mm",
        ),
        (
            "segment1_length_mm = 45.0",
            "segment1_length_mm = -1.0",
            "manipulator.geometry.segment1_length_mm",
        ),
    ] {
        let bad = text.replacen(from, to, 1);
        let e = parse_scenario(&bad, Path::new("c.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("c.toml:") && e.contains(field), "{e}");
    }
}

#[test]
fn every_shipped_cube_lies_inside_the_workspace_with_room_to_correct() {
    use ctwin_controller::kinematics::{Configuration, IkOptions, IkStatus, solve_ik};
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    let mut checked = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let Ok(s) = load_scenario(&path) else {
            continue; // the suite file
        };
        for arm in s
            .arms
            .iter()
            .filter(|a| matches!(a.path, PathKind::Cube { .. }))
        {
            let g = arm.params.geometry;
            let mut q = Configuration::default_start();
            let (mut theta, mut feed) = (0.0f64, [f64::INFINITY, f64::NEG_INFINITY]);
            for t in arm.targets(s.dt, s.duration, false).iter().step_by(6) {
                let r = solve_ik(&g, t, &q, &IkOptions::default()).unwrap();
                assert_eq!(r.status, IkStatus::Converged, "{}", path.display());
                let v = r.configuration.as_vector();
                theta = theta.max(v[2].abs()).max(v[4].abs());
                feed = [feed[0].min(v[1]), feed[1].max(v[1])];
                q = r.configuration;
            }
            // Margins for the loop to bend and feed against the load: 20° of bending, 10 mm
            // of feed on both sides.
            let at = format!("{}, arm {}", path.display(), arm.name);
            assert!(
                theta < g.limits.theta_max - 20f64.to_radians(),
                "{at}: θ {theta}"
            );
            assert!(
                feed[0] > g.limits.feed[0] + 0.01 && feed[1] < g.limits.feed[1] - 0.01,
                "{at}: feed {feed:?}"
            );
            checked += 1;
        }
    }
    assert!(checked >= 8, "{checked} cube paths");
}

const SUTURE: &str = include_str!("../../scenarios/suture-grape.toml");

#[test]
fn the_suture_table_plans_both_arms_and_its_bad_keys_name_file_line_and_field() {
    let s = parse_scenario(SUTURE, Path::new("suture.toml")).unwrap();
    let spec = s.suture.as_ref().expect("a suture");
    assert!(spec.switch);
    assert_eq!(spec.physics.phantom.centre, [-0.14, 0.0, -0.02]);
    assert!((spec.plan.needle.radius - 6e-3).abs() < 1e-12);
    // Each arm waits at a hold target in its own trocar frame, 15 mm above its first grasp.
    let task = ctwin_controller::task::SutureTask::new(spec.plan).unwrap();
    for (k, arm) in s.arms.iter().enumerate() {
        let PathKind::Hold { target, .. } = arm.path else {
            panic!("arm {k}: {:?}", arm.path);
        };
        let world = arm.params.world_t_tc * target;
        let home = spec.world_t_ph() * spec.home(&task, k);
        assert!((world.translation - home.translation).norm() < 1e-12);
    }
    for (from, to, field, needle) in [
        (
            "phantom_centre_mm = [-140.0, 0.0, -20.0]",
            "phantom_centre_mm = [-140.0, 0.0, nan]",
            "suture.phantom_centre_mm",
            "phantom_centre_mm",
        ),
        (
            "switch = true",
            "switch = true\nslip_force_n = -1.0",
            "suture.slip_force_n",
            "slip_force_n",
        ),
        (
            "switch = true",
            "switch = true\nexit_mm = [0.0, 40.0, 10.0]",
            "suture.exit_mm",
            "exit_mm",
        ),
        (
            "switch = true",
            "switch = true\ngrasp_at_deg = [170.0, 20.0]",
            "suture.grasp_at_deg",
            "grasp_at_deg",
        ),
        (
            "switch = true",
            "switch = true\nneedle_colour = \"gold\"",
            "needle_colour",
            "needle_colour",
        ),
        (
            "mode = \"closed\"\n\n[[arm]]",
            "mode = \"closed\"\n[arm.path]\nkind = \"hold\"\n\n[[arm]]",
            "arm[0].path",
            "name = \"left\"",
        ),
    ] {
        let text = SUTURE.replacen(from, to, 1);
        assert_ne!(text, SUTURE, "{from}");
        let e = parse_scenario(&text, Path::new("suture.toml"))
            .unwrap_err()
            .to_string();
        let line = text
            .lines()
            .position(|l| l.contains(needle))
            .map(|i| i + 1)
            .unwrap();
        assert!(
            e.starts_with(&format!("suture.toml:{line}: ")) && e.contains(field),
            "{field}: {e}"
        );
    }
    // A suture needs two arms.
    let one = SUTURE[..SUTURE.rfind("[[arm]]").unwrap()].to_string();
    let e = parse_scenario(&one, Path::new("suture.toml"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("suture: a suture needs exactly two [[arm]]"),
        "{e}"
    );
}

#[test]
fn a_plant_file_sets_the_plant_and_the_believed_registration() {
    let dir = std::env::temp_dir().join(format!("ctwin-plant-scenario-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        dir.join("plant.toml"),
        "[plant]\nbending_stiffness_n_m2 = [0.05, 0.04]\ntheta_gain = [0.9, 0.99]\n\
         stem_bending_n_m_rad = 9.0\n[registration]\nposition_mm = [1.0, 2.0, 60.0]\n\
         rpy_deg = [0.0, 0.0, 90.0]\n",
    )
    .unwrap();
    let text = GOOD
        .replace("load_g = 120.0", "load_g = 120.0\nplant = \"plant.toml\"")
        .replace(
            "[control]",
            "[camera]\nregistration = \"plant.toml\"\n[control]",
        );
    let s = parse_scenario(&text, &dir.join("s.toml")).unwrap();
    let p = &s.arms[0].params;
    assert_eq!(p.bending_stiffness, [0.05, 0.04]);
    assert_eq!(p.torsional_stiffness, [0.05 * 0.8, 0.04 * 0.8]);
    assert_eq!(p.mismatch.theta_gain, [0.9, 0.99]);
    assert_eq!(p.mismatch.stem_compliance.unwrap().bending, 9.0);
    // Unnamed values stay the default plant's.
    let d = ArmParameters::default();
    assert_eq!(p.mismatch.delta_offset, d.mismatch.delta_offset);
    assert_eq!(p.mismatch.registration, d.mismatch.registration);
    // The controller believes the file's registration, tc_T_ll = ll_T_tc⁻¹.
    let believed = s.tc_t_ll(0).unwrap();
    let ll_t_tc = crate::units::pose_from_mm_rpy_deg([1.0, 2.0, 60.0], [0.0, 0.0, 90.0]);
    assert!((believed * ll_t_tc).translation.norm() < 1e-12);
    assert_eq!(s.loop_spec(true, None).registration(0), Some(believed));
    // Errors name the scenario's field and the plant file's.
    let missing = GOOD.replace("load_g = 120.0", "load_g = 120.0\nplant = \"none.toml\"");
    let e = parse_scenario(&missing, &dir.join("s.toml"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("s.toml:5") && e.contains("manipulator.plant") && e.contains("none.toml"),
        "{e}"
    );
    std::fs::write(dir.join("bad.toml"), "[plant]\ntheta_gain = [0.1, 1.0]\n").unwrap();
    let bad = GOOD.replace("load_g = 120.0", "load_g = 120.0\nplant = \"bad.toml\"");
    let e = parse_scenario(&bad, &dir.join("s.toml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("bad.toml:2") && e.contains("theta_gain"), "{e}");
    let off = GOOD.replace(
        "load_g = 120.0",
        "load_g = 120.0\nmismatch = false\nplant = \"plant.toml\"",
    );
    let e = parse_scenario(&off, &dir.join("s.toml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("mismatch = true"), "{e}");
    std::fs::write(dir.join("only.toml"), "[plant]\ntheta_gain = [0.9, 1.0]\n").unwrap();
    let no_reg = GOOD.replace(
        "[control]",
        "[camera]\nregistration = \"only.toml\"\n[control]",
    );
    let e = parse_scenario(&no_reg, &dir.join("s.toml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("no [registration]"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn every_shipped_scenario_parses_and_every_suite_names_shipped_scenarios() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    let mut scenarios = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let text = std::fs::read_to_string(&path).unwrap();
        let table: toml::Table = toml::from_str(&text).unwrap();
        if let Some(runs) = table.get("runs").and_then(|r| r.as_array()) {
            for r in runs {
                let name = r.as_str().unwrap();
                assert!(dir.join(name).is_file(), "{}: {name}", path.display());
            }
        } else {
            load_scenario(&path).unwrap_or_else(|e| panic!("{e}"));
            scenarios += 1;
        }
    }
    assert!(scenarios >= 25, "{scenarios}");
}
