//! The camera's own clock and the controller's gains in a scenario file: read into the twin's
//! clock and each arm's declared timing, and every bad value named by file, line and field.

use super::tests::GOOD;
use super::*;
use ctwin_controller::control::GainMode;
use std::path::Path;

fn with_camera(keys: &str) -> String {
    format!("{GOOD}\n[camera]\n{keys}\n")
}

#[test]
fn the_camera_clock_keys_set_the_twins_clock_and_each_arms_declared_timing() {
    let s = parse_scenario(
        &with_camera(
            "rate_hz = 15.0\nlatency_ms = 100.0\nlatency_jitter_ms = 10.0\nexposure_ms = 20.0",
        ),
        Path::new("x.toml"),
    )
    .unwrap();
    let clock = s.camera_clock.unwrap();
    assert!((clock.period - 1.0 / 15.0).abs() < 1e-12);
    assert!((clock.latency - 0.1).abs() < 1e-12);
    assert!((clock.jitter - 0.01).abs() < 1e-12);
    assert!((clock.exposure - 0.02).abs() < 1e-12);
    let timing = s.arms[0].control.camera.unwrap();
    assert_eq!(
        (timing.period, timing.latency, timing.jitter),
        (clock.period, clock.latency, clock.jitter)
    );
    // Without the keys the camera is lock-step and nothing is declared.
    let plain = parse_scenario(GOOD, Path::new("x.toml")).unwrap();
    assert!(plain.camera_clock.is_none() && plain.arms[0].control.camera.is_none());
    // A rate alone: no latency, the rest defaults.
    let rate = parse_scenario(&with_camera("rate_hz = 30.0"), Path::new("x.toml")).unwrap();
    let c = rate.camera_clock.unwrap();
    assert_eq!((c.latency, c.jitter, c.exposure), (0.0, 0.0, 0.0));
}

#[test]
fn a_camera_clock_that_is_not_one_or_that_the_loop_cannot_hold_names_its_key() {
    for (keys, field, words) in [
        ("rate_hz = 0.0", "camera.rate_hz", "expected 0.1 to 1000 Hz"),
        (
            "latency_ms = -5.0",
            "camera.latency_ms",
            "expected 0 to 10000 ms",
        ),
        (
            "rate_hz = 30.0\nlatency_ms = 50.0\nexposure_ms = 40.0",
            "camera.exposure_ms",
            "longer than the 33.3 ms between frames",
        ),
        (
            "rate_hz = 10.0\nexposure_ms = 20.0",
            "camera.latency_ms",
            "at least half the 20.0 ms exposure",
        ),
        (
            "rate_hz = 1.0\nlatency_ms = 300.0",
            "camera.rate_hz",
            "1.0 Hz with 300 ms latency cannot be held",
        ),
        (
            "rate_hz = 10.0\nlatency_ms = 2500.0",
            "camera.rate_hz",
            "2000 ms of joint history",
        ),
    ] {
        let e = parse_scenario(&with_camera(keys), Path::new("bad.toml"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("bad.toml:") && e.contains(field) && e.contains(words),
            "{keys}: {e}"
        );
    }
}

#[test]
fn the_gain_keys_set_the_files_law_and_bad_ones_name_their_key() {
    let control = |keys: &str| {
        parse_scenario(
            &GOOD.replace("mode = \"closed\"", &format!("mode = \"closed\"\n{keys}")),
            Path::new("g.toml"),
        )
    };
    let paper = control("p_position_per_s = 4.0\np_orientation_per_s = 5.0\nd_position = 0.2\ngains = \"fixed\"\ndelay_compensation = false")
        .unwrap();
    let c = paper.arms[0].control;
    assert_eq!((c.p_v, c.p_w, c.d_v), (4.0, 5.0, 0.2));
    assert_eq!(c.gains, GainMode::Fixed);
    assert!(!c.delay_compensation);
    // Under `tracking` the same keys set the tracking law's own P.
    let tracking = control("law = \"tracking\"\np_position_per_s = 7.0").unwrap();
    let c = tracking.arms[0].control;
    assert_eq!((c.tracking.p_v, c.p_v), (7.0, 6.0));
    // The defaults: derived gains, compensation on.
    let plain = parse_scenario(GOOD, Path::new("g.toml")).unwrap().arms[0].control;
    assert_eq!(plain.gains, GainMode::Derived);
    assert!(plain.delay_compensation);
    for (keys, field, words) in [
        (
            "gains = \"auto\"",
            "control.gains",
            "expected \"derived\" or \"fixed\"",
        ),
        (
            "p_position_per_s = -1.0",
            "control.p_position_per_s",
            "expected 0 to 1000",
        ),
        (
            "gains = \"fixed\"\np_position_per_s = 90.0",
            "control.p_position_per_s",
            "P·dt must stay below 1",
        ),
    ] {
        let e = control(keys).unwrap_err().to_string();
        assert!(
            e.contains("g.toml:") && e.contains(field) && e.contains(words),
            "{keys}: {e}"
        );
    }
    // Derived, the same P is capped instead of refused.
    assert!(control("p_position_per_s = 90.0").is_ok());
}
