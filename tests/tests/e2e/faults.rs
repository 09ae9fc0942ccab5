//! Every injected fault of the shipped `faults-*.toml` scenarios on the twin (CI-sized: the
//! first 6 s of the fast cube): the commanded rates, their changes and the joints stay within
//! the limits on every cycle, nothing non-finite is commanded, the fault is counted, and the
//! loop keeps the tip near its path and comes back to closed loop.

use ctwin_scenarios::record::{FaultCounts, LoopRecord};
use ctwin_scenarios::runner::run;
use ctwin_scenarios::scenario::load_scenario;
use ctwin_scenarios::stats::following_error;
use ctwin_tests::workspace_root;

/// Frames of each run: 2 s settling, 4 s of the path (the freeze, the offset and the frozen
/// windows of the shipped files fall inside).
const FRAMES: usize = 360;

fn run_fault(name: &str, frames: usize) -> (LoopRecord, FaultCounts, usize) {
    let path = workspace_root().join(format!("scenarios/scenarios/faults-{name}.toml"));
    let scenario = load_scenario(&path).unwrap_or_else(|e| panic!("{e}"));
    let mut spec = scenario.loop_spec(true, None);
    for arm in &mut spec.arms {
        arm.targets.truncate(frames);
    }
    let record = run(&spec).unwrap_or_else(|e| panic!("{name}: {e:#}"));
    let faults = record
        .faults
        .clone()
        .expect("a faults scenario counts its faults");
    (record, faults, scenario.settle_frames())
}

/// Run `name` and check what every fault must hold; returns its counts.
fn holds(name: &str) -> FaultCounts {
    let (record, f, settle) = run_fault(name, FRAMES);
    eprintln!("{name}: {f:?}");
    assert_eq!(f.violations(), 0, "{name}: limit violations {f:?}");
    assert!(
        f.commands_checked as usize >= FRAMES * 9 / 10,
        "{name}: {f:?}"
    );
    assert_eq!(f.unrecovered, 0, "{name}: ended out of closed loop");
    let samples = &record.samples()[settle..];
    let (p, r) = following_error(samples);
    eprintln!(
        "{name}: ε_P {:.3} mm, ε_R {:.3}°",
        p[0] * 1e3,
        r[0].to_degrees()
    );
    assert!(p[0] < 1.5e-3, "{name}: mean ε_P {:.3} mm", p[0] * 1e3);
    assert!(
        samples.iter().all(|s| s.following_gap().0 < 5e-3),
        "{name}: the tip strayed more than 5 mm"
    );
    f
}

#[test]
fn dropped_frames_are_bridged() {
    let f = holds("drop");
    assert!(f.frames_dropped > 30 && f.cycles_without_frame >= f.frames_dropped);
}

#[test]
fn late_frames_are_used_or_bridged() {
    let f = holds("late");
    assert!(
        f.frames_late > 50 && f.frames_late_missed_cycle > 10,
        "{f:?}"
    );
}

#[test]
fn a_frozen_camera_is_recognised_and_ridden_out() {
    let f = holds("frozen");
    assert!(
        f.frames_frozen >= 59 && f.frozen_frames_detected > 30,
        "{f:?}"
    );
    assert!(f.recoveries >= 1, "{f:?}");
}

#[test]
fn frames_with_lost_rows_do_not_derail_the_loop() {
    let f = holds("rows");
    assert!(f.frames_rows_lost > 30, "{f:?}");
}

#[test]
fn saturated_frames_do_not_derail_the_loop() {
    let f = holds("flash");
    assert!(f.frames_flashed > 5, "{f:?}");
}

#[test]
fn encoder_noise_is_tolerated() {
    holds("encoder-noise");
}

#[test]
fn a_sudden_encoder_offset_is_absorbed_by_the_closed_loop() {
    let f = holds("encoder-offset");
    assert!(f.offset_reads > 100, "{f:?}");
}

#[test]
fn refused_commands_are_ridden_out() {
    let f = holds("servo-refused");
    assert!(f.servo_refused > 15, "{f:?}");
}

#[test]
fn measured_js_timeouts_are_held() {
    let f = holds("measured-timeout");
    assert!(f.measured_timeouts > 15, "{f:?}");
}

#[test]
fn registration_drift_is_followed() {
    let f = holds("drift");
    assert!(f.drift_final_mm > 0.25, "{f:?}");
}

#[test]
fn every_fault_at_once_holds_the_limits() {
    holds("all");
}

#[test]
fn faults_are_the_same_run_after_run() {
    let (a, fa, _) = run_fault("all", 150);
    let (b, fb, _) = run_fault("all", 150);
    assert_eq!(fa, fb);
    let rates = |r: &LoopRecord| -> Vec<[f64; 6]> { r.samples().iter().map(|s| s.rate).collect() };
    assert_eq!(rates(&a), rates(&b));
}
