use super::*;
use crate::layout::RobotLayout;
use ctwin_geometry::toml_location::FileError;
use std::path::Path;

fn parse(source: &str) -> Result<RobotConfig, FileError> {
    parse_robot_config(source, Path::new("rig.toml"))
}

#[test]
fn the_empty_file_is_ctwins_own_robot() {
    let c = RobotConfig::default();
    assert_eq!(c.transport.mode, TransportMode::Peer);
    assert_eq!(c.transport.domain, 0);
    assert_eq!(c.transport.lost_after, Duration::from_millis(500));
    assert!(c.transport.tls.is_none());
    assert_eq!(c.arms.len(), 1);
    assert_eq!(c.arms[0].namespace, "/ctwin");
    assert_eq!(c.arms[0].joint_names, JOINT_NAMES.map(String::from));
    assert_eq!(c.arms[0].command, CommandKind::ServoJv);
    assert!(!c.arms[0].enable);
    assert!(c.camera.lock_step);
    assert_eq!(c.camera.sync_slop, Duration::ZERO);
    assert_eq!(c.camera.calibration, CalibrationSource::Scenario);
    assert_eq!(c.camera.encoding, Encoding::Mono8);
    // The same topics as ctwin serve's own layout, for one arm and for two.
    let arm = vec!["arm".to_string()];
    assert_eq!(
        RobotLayout::configured(&c, &arm).unwrap(),
        RobotLayout::new("ctwin", arm).unwrap()
    );
    let two = vec!["left".to_string(), "right".to_string()];
    assert_eq!(
        RobotLayout::configured(&c, &two).unwrap(),
        RobotLayout::new("ctwin", two).unwrap()
    );
}

#[test]
fn the_issues_example_file_reads_as_written() {
    let c = parse(
        r#"
[transport]
mode = "client"
domain = 7

[arm]
namespace = "/PSM1"
joint_names = ["outer_yaw", "insertion", "bend1", "dir1", "bend2", "dir2"]
command = "servo_jp"
enable = true

[camera]
left_image = "/jhu_daVinci/left/image_raw/compressed"
right_image = "/jhu_daVinci/right/image_raw"
left_info = "/jhu_daVinci/left/camera_info"
right_info = "/jhu_daVinci/right/camera_info"
sync_slop_ms = 10.0
lock_step = false
calibration = "camera_info"
"#,
    )
    .unwrap();
    assert_eq!(c.transport.mode, TransportMode::Client);
    assert_eq!(c.transport.domain, 7);
    assert_eq!(c.arms[0].namespace, "/PSM1");
    assert_eq!(c.arms[0].joint_names[1], "insertion");
    assert_eq!(c.arms[0].command, CommandKind::ServoJp);
    assert!(c.arms[0].enable);
    assert!(c.camera.compressed(0) && !c.camera.compressed(1));
    assert_eq!(c.camera.sync_slop, Duration::from_millis(10));
    assert!(!c.camera.lock_step);
    assert_eq!(c.camera.calibration, CalibrationSource::CameraInfo);
    let l = RobotLayout::configured(&c, &["arm".to_string()]).unwrap();
    assert_eq!(l.arm_topic(0, "measured_js"), "/PSM1/measured_js");
    assert_eq!(l.image_topic(0), "/jhu_daVinci/left/image_raw/compressed");
    assert!(l.image_compressed(0));
    assert_eq!(l.joint_names(0)[0], "outer_yaw");
}

#[test]
fn named_arms_fit_the_scenarios_arms_by_name() {
    let c = parse(
        r#"
[[arm]]
name = "right"
namespace = "/PSM2"
[[arm]]
name = "left"
namespace = "/PSM1"
"#,
    )
    .unwrap();
    let arms = vec!["left".to_string(), "right".to_string()];
    let fitted = c.for_arms(&arms).unwrap();
    assert_eq!(fitted[0].namespace, "/PSM1");
    assert_eq!(fitted[1].namespace, "/PSM2");
    // The camera and the truth topics stay in ctwin's namespace.
    let l = RobotLayout::configured(&c, &arms).unwrap();
    assert_eq!(l.image_topic(0), "/ctwin/camera/left/image_raw");
    assert_eq!(l.truth_topic(1), "/ctwin/twin/right/truth_cp");
    let missing = c.for_arms(&["left".to_string(), "third".to_string()]);
    assert!(missing.unwrap_err().contains("\"third\""));
    let extra = c.for_arms(&["left".to_string()]);
    assert!(extra.unwrap_err().contains("\"right\""));
}

#[test]
fn one_foreign_arm_for_a_two_arm_scenario_is_refused() {
    let c = parse("[arm]\nnamespace = \"/PSM1\"\n").unwrap();
    let e = c
        .for_arms(&["left".to_string(), "right".to_string()])
        .unwrap_err();
    assert!(e.contains("[[arm]]"), "{e}");
}

/// Each bad value is refused at its line, naming its field.
#[test]
fn bad_values_name_the_line_and_the_field() {
    let cases: &[(&str, &str, usize)] = &[
        ("[transport]\nmode = \"router\"\n", "transport.mode", 2),
        ("[transport]\n\ndomain = 300\n", "transport.domain", 3),
        ("[transport]\ndomain = -1\n", "transport.domain", 2),
        (
            "[transport]\nlost_after_ms = 0.0\n",
            "transport.lost_after_ms",
            2,
        ),
        ("[transport]\ntls_ca = \"ca.pem\"\n", "transport.tls_ca", 2),
        ("[arm]\nnamespace = \"PSM1\"\n", "arm.namespace", 2),
        ("[arm]\nnamespace = \"/PSM 1\"\n", "arm.namespace", 2),
        (
            "[arm]\njoint_names = [\"a\", \"b\"]\n",
            "arm.joint_names",
            2,
        ),
        (
            "[arm]\njoint_names = [\"a\", \"b\", \"c\", \"d\", \"e\", \"a\"]\n",
            "arm.joint_names",
            2,
        ),
        ("[arm]\ncommand = \"servo_cp\"\n", "arm.command", 2),
        ("[arm]\nname = \"left\"\n", "arm.name", 2),
        ("[arm]\nstate_rate_hz = 0.0\n", "arm.state_rate_hz", 2),
        ("[camera]\nsync_slop_ms = -1.0\n", "camera.sync_slop_ms", 2),
        ("[camera]\nlatency_ms = 100.0\n", "camera.latency_ms", 2),
        (
            "[camera]\nrate_hz = 10\nlatency_ms = -1.0\n",
            "camera.latency_ms",
            3,
        ),
        ("[control]\ngains = \"auto\"\n", "control.gains", 2),
        (
            "[control]\np_position_per_s = -2.0\n",
            "control.p_position_per_s",
            2,
        ),
        (
            "[control]\nd_orientation = 1e9\n",
            "control.d_orientation",
            2,
        ),
        (
            "[camera]\ncalibration = \"yaml\"\n",
            "camera.calibration",
            2,
        ),
        (
            "[camera]\nencoding = \"bayer_rggb8\"\n",
            "camera.encoding",
            2,
        ),
        (
            "[camera]\nleft_image = \"left/image_raw\"\n",
            "camera.left_image",
            2,
        ),
        ("[camera]\nrate_hz = 0.0\n", "camera.rate_hz", 2),
        ("[robot]\nallow = [\"not-hex\"]\n", "robot.allow", 2),
        ("[transport]\nmod = \"peer\"\n", "transport.mod", 2),
    ];
    for (source, field, line) in cases {
        let e = parse(source).expect_err(source);
        assert_eq!(e.path, Path::new("rig.toml"), "{source}");
        assert_eq!(&e.field, field, "{source}: {e}");
        assert_eq!(e.line, *line, "{source}: {e}");
    }
}

#[test]
fn a_named_arm_list_needs_names_and_unique_ones() {
    assert_eq!(
        parse("[[arm]]\nnamespace = \"/PSM1\"\n").unwrap_err().field,
        "arm.name"
    );
    assert_eq!(
        parse("[[arm]]\nname = \"a\"\n[[arm]]\nname = \"a\"\n")
            .unwrap_err()
            .field,
        "arm.name"
    );
}

#[test]
fn tls_takes_all_three_files() {
    let c = parse("[transport]\ntls_ca = \"ca.pem\"\ntls_cert = \"c.pem\"\ntls_key = \"c.key\"\n")
        .unwrap();
    let tls = c.transport.tls.unwrap();
    assert_eq!(tls.ca, PathBuf::from("ca.pem"));
    assert_eq!(tls.key, PathBuf::from("c.key"));
}

#[test]
fn tls_files_are_found_beside_the_file_unless_absolute() {
    let source = "[transport]\ntls_ca = \"certs/ca.pem\"\ntls_cert = \"/etc/lab/me.pem\"\n\
                  tls_key = \"me.key\"\n";
    let c = parse_robot_config(source, Path::new("/lab/rigs/psm1.toml")).unwrap();
    let tls = c.transport.tls.unwrap();
    assert_eq!(tls.ca, PathBuf::from("/lab/rigs/certs/ca.pem"));
    assert_eq!(tls.cert, PathBuf::from("/etc/lab/me.pem"));
    assert_eq!(tls.key, PathBuf::from("/lab/rigs/me.key"));
}

#[test]
fn a_rigs_control_table_and_camera_timing_lie_over_the_scenarios_gains() {
    use ctwin_controller::control::{ControllerConfig, GainMode};
    let c = parse(
        "[camera]\nrate_hz = 12.5\nlatency_ms = 120\n[control]\ngains = \"fixed\"\np_position_per_s = 3.0\nd_orientation = 0.25\ndelay_compensation = false\n",
    )
    .unwrap();
    let timing = c.camera.declared_timing().unwrap();
    assert!((timing.period - 0.08).abs() < 1e-12 && (timing.latency - 0.12).abs() < 1e-12);
    let mut control = ControllerConfig {
        dt: 1.0 / 60.0,
        ..ControllerConfig::default()
    };
    let (p_orientation, d_position) = (control.configured_p()[1], control.d_v);
    c.control.apply(&mut control, Some(timing)).unwrap();
    assert_eq!(control.gains, GainMode::Fixed);
    assert!(!control.delay_compensation);
    assert_eq!(control.configured_p()[0], 3.0);
    // What the file does not give stays the scenario's.
    assert_eq!(control.configured_p()[1], p_orientation);
    assert_eq!(control.d_v, d_position);
    assert_eq!(control.d_w, 0.25);
    assert_eq!(control.camera, Some(timing));
    // An empty file changes nothing.
    let before = control;
    RobotConfig::default()
        .control
        .apply(&mut control, None)
        .unwrap();
    assert_eq!(control, before);
    // A declared camera the loop cannot hold is refused with its numbers.
    let slow = parse("[camera]\nrate_hz = 0.5\nlatency_ms = 1500\n").unwrap();
    let e = slow
        .control
        .apply(&mut control, slow.camera.declared_timing())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("0.5 Hz") && e.contains("1500 ms") && e.contains("vision timeout"),
        "{e}"
    );
}
