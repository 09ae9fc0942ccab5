//! The loop on a real camera's clock: a 10 Hz camera whose frames arrive 150 ms (+ jitter)
//! after exposure, beside a 60 Hz control loop. Every frame is judged against the joints at
//! its stamp, so none is rejected for its age, the loop stays closed between frames, and the
//! tip follows the fast cube under 120 g.

use ctwin_scenarios::record::convergence;
use ctwin_scenarios::runner::run;
use ctwin_scenarios::scenario::load_scenario;
use ctwin_scenarios::stats::following_error;

#[test]
fn a_10_hz_camera_150_ms_late_closes_the_loop_on_the_fast_cube() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios/scenarios/cube-120g-camera-10hz.toml");
    let scenario = load_scenario(&path).unwrap();
    let clock = scenario
        .camera_clock
        .expect("the file gives the camera's clock");
    assert!((clock.period - 0.1).abs() < 1e-12 && (clock.latency - 0.15).abs() < 1e-12);
    let record = run(&scenario.loop_spec(true, None)).unwrap();
    let arm = &record.arms[0];
    let settle = scenario.settle_frames();
    let (p, r) = following_error(&arm.samples[settle..]);
    let c = convergence(arm, true);
    let timing = record.camera_timing.unwrap();
    eprintln!(
        "10 Hz, 150 ms: ε_P {:.3} ± {:.3} mm, ε_R {:.3} ± {:.3}°; {} of {} frames rejected, {} switches; measured {:.1} Hz, {:.0} ms (+{:.0})",
        p[0] * 1e3,
        p[1] * 1e3,
        r[0].to_degrees(),
        r[1].to_degrees(),
        c.rejected,
        c.frames_with_marker,
        c.switches,
        timing.rate_hz(),
        timing.latency * 1e3,
        timing.jitter * 1e3
    );
    assert!(c.converged, "{c:?}");
    assert_eq!(c.rejected, 0, "a late frame is judged at its stamp");
    // The camera as measured is the camera as declared, its arrivals seen at the first
    // control period after them (a 60 Hz loop reads a frame up to 16.7 ms after it came).
    assert!((timing.period - 0.1).abs() < 2e-3, "{timing:?}");
    assert!(
        timing.latency >= 0.15 && timing.latency <= 0.16 + 1.0 / 60.0 + 1e-6,
        "{timing:?}"
    );
    // The frames before the first joint state are not waited on; the loop closes on the rest.
    assert!(record.counters.frames > 50, "{:?}", record.counters);
    // Under the lock-step camera the same law follows to 0.12 mm / 0.30°; six times fewer
    // frames, each 150 ms old, cost some of that, not the loop.
    assert!(p[0] < 0.8e-3, "ε_P {} mm", p[0] * 1e3);
    assert!(r[0] < 1.0f64.to_radians(), "ε_R {}°", r[0].to_degrees());
}
