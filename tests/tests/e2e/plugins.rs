//! The control laws and the plug-in points on the twin (the fast cube, lavapipe in CI): ctwin's
//! `tracking` law within its goal, and a lab's own controller and tracker — the two examples of
//! `controller/examples/`, registered by name — running the identical cycle through the twin.

#[path = "../../../controller/examples/predictive_tracker/source.rs"]
#[allow(dead_code)]
mod predictive_tracker;
#[path = "../../../controller/examples/resolved_rate/law.rs"]
#[allow(dead_code)]
mod resolved_rate;

use ctwin_controller::control::Mode;
use ctwin_scenarios::runner::run;
use ctwin_scenarios::scenario::load_scenario;
use ctwin_scenarios::stats::{following_error, following_error_max};
use ctwin_tests::workspace_root;

fn fast_cube() -> ctwin_scenarios::scenario::Scenario {
    let path = workspace_root().join("scenarios/scenarios/cube-120g-closed.toml");
    load_scenario(&path).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn tracking_follows_the_fast_cube_with_no_orientation_hump() {
    let mut scenario = fast_cube();
    scenario.set_law("tracking").unwrap();
    let record = run(&scenario.loop_spec(true, None)).unwrap();
    let path = &record.samples()[scenario.settle_frames()..];
    let (p, r) = following_error(path);
    let [pmax, rmax] = following_error_max(path);
    eprintln!(
        "fast cube under tracking: ε_P {:.3} ± {:.3} mm (max {:.3}), ε_R {:.3} ± {:.3}° (max {:.2})",
        p[0] * 1e3,
        p[1] * 1e3,
        pmax * 1e3,
        r[0].to_degrees(),
        r[1].to_degrees(),
        rmax.to_degrees()
    );
    // The paper's law reaches 7.6° on this path (v/P behind the turns); the bound.
    assert!(rmax < 3f64.to_radians(), "{}", rmax.to_degrees());
    assert!(p[0] < 0.3e-3, "{}", p[0]);
}

#[test]
fn a_labs_controller_and_tracker_run_the_fast_cube_through_the_twin() {
    resolved_rate::register();
    predictive_tracker::register();
    let mut scenario = fast_cube();
    scenario.set_law(resolved_rate::NAME).unwrap();
    scenario.marker_source = Some(predictive_tracker::NAME.into());
    assert_eq!(scenario.law().as_deref(), Some(resolved_rate::NAME));
    let record = run(&scenario.loop_spec(true, None)).unwrap();
    let path = &record.samples()[scenario.settle_frames()..];
    let (p, r) = following_error(path);
    let closed = path.iter().filter(|s| s.mode == Mode::ClosedLoop).count();
    eprintln!(
        "fast cube under resolved_rate with the predictive tracker: ε_P {:.3} ± {:.3} mm, \
         ε_R {:.3} ± {:.3}°, {closed} of {} frames closed loop",
        p[0] * 1e3,
        p[1] * 1e3,
        r[0].to_degrees(),
        r[1].to_degrees(),
        path.len()
    );
    // A P law without feed-forward lags the 5 mm/s path by v/K (0.8 mm at K = 6/s), as the
    // paper's law does (0.83 mm here); open loop would keep the 120 g sag (≈ 12 mm).
    assert!(
        closed * 100 >= path.len() * 99,
        "{closed} of {}",
        path.len()
    );
    assert!(p[0] < 1.5e-3, "{}", p[0]);
    // The twin's samples carry the plug-ins' vision poses: the tracker was the predictive
    // one over ctwin's.
    let seen = path.iter().filter(|s| s.vision.is_some()).count();
    assert!(seen * 100 >= path.len() * 99);
}
