//! The tracker in a clear view never blinks: the fast cube closed loop under 120 g
//! (`scenarios/scenarios/cube-120g-closed.toml`, the README's demo) reports the marker in
//! every frame but at most one in a thousand, and no vision pose is more than 0.3 mm off.

use ctwin_scenarios::runner::run;
use ctwin_scenarios::scenario::load_scenario;
use ctwin_scenarios::stats::{vision_error, vision_error_max};

#[test]
fn the_fast_cube_closed_loop_sees_the_marker_in_every_frame_within_a_third_of_a_millimetre() {
    let path = ctwin_tests::workspace_root().join("scenarios/scenarios/cube-120g-closed.toml");
    let scenario = load_scenario(&path).unwrap();
    let record = run(&scenario.loop_spec(true, None)).unwrap();
    let samples = &record.arms[0].samples;
    let blind = samples.iter().filter(|s| s.vision.is_none()).count();
    let (vp, vr) = vision_error(samples);
    let [max_p, max_r] = vision_error_max(samples);
    eprintln!(
        "{} frames: {blind} without the marker; vision {:.3} ± {:.3} mm (max {:.3}), {:.3} ± {:.3}° (max {:.2})",
        samples.len(),
        vp[0] * 1e3,
        vp[1] * 1e3,
        max_p * 1e3,
        vr[0].to_degrees(),
        vr[1].to_degrees(),
        max_r.to_degrees()
    );
    assert!(samples.len() > 1000);
    assert!(
        blind * 1000 <= samples.len(),
        "{blind} of {} frames without the marker",
        samples.len()
    );
    assert!(max_p <= 0.3e-3, "largest vision error {} mm", max_p * 1e3);
}
