//! Two arms under one endoscope (`scenarios/scenarios/two-arm-cube-closed.toml`, fast form):
//! one control cycle tracks both markers in every frame, each arm's controller converges on
//! its own cube under 120 g, and no frame gives one arm the other's marker.

use ctwin_scenarios::runner::run;
use ctwin_scenarios::scenario::load_scenario;
use ctwin_scenarios::stats::{following_error, vision_error};

#[test]
fn both_arms_converge_and_no_frame_swaps_their_markers() {
    let path = ctwin_tests::workspace_root().join("scenarios/scenarios/two-arm-cube-closed.toml");
    let scenario = load_scenario(&path).unwrap();
    assert_eq!(scenario.arms.len(), 2);
    let spec = scenario.loop_spec(true, None);
    let record = run(&spec).unwrap();
    let settle = scenario.settle_frames();
    for arm in &record.arms {
        let (p, r) = following_error(&arm.samples[settle..]);
        let (vp, vr) = vision_error(&arm.samples);
        let seen = arm.samples.iter().filter(|s| s.vision.is_some()).count();
        eprintln!(
            "{}: ε_P {:.3} ± {:.3} mm, ε_R {:.2} ± {:.2}°, vision {:.3} mm / {:.2}° in {seen}/{} frames",
            arm.name,
            p[0] * 1e3,
            p[1] * 1e3,
            r[0].to_degrees(),
            r[1].to_degrees(),
            vp[0] * 1e3,
            vr[0].to_degrees(),
            arm.samples.len()
        );
        // Converged: the sag of 120 g (≈ 20 mm open loop) is corrected to the closed loop's
        // lag behind the moving target.
        assert!(p[0] < 1.5e-3, "{}: {}", arm.name, p[0]);
        assert!(
            seen * 10 > arm.samples.len() * 9,
            "{}: vision in {seen} frames",
            arm.name
        );
    }
    // Every vision pose is this arm's own tip, never the other's: the two tips stay more
    // than 40 mm apart, and each arm's vision stays within 10 mm of its own (the tracker's
    // rare outliers reach 2–4 mm; a swapped identity would be off by the whole distance).
    let world = |k: usize, p: &ctwin_geometry::Pose| spec.arms[k].params.world_t_tc * *p;
    for (k, arm) in record.arms.iter().enumerate() {
        let other = &record.arms[1 - k];
        for (s, o) in arm.samples.iter().zip(&other.samples) {
            let apart =
                (world(k, &s.truth).translation - world(1 - k, &o.truth).translation).norm();
            assert!(
                apart > 0.04,
                "the tips come {apart} m close at {:.3} s",
                s.time
            );
            if let Some(v) = &s.vision {
                let own = (world(k, v).translation - world(k, &s.truth).translation).norm();
                let theirs = (world(k, v).translation - world(1 - k, &o.truth).translation).norm();
                assert!(
                    own < 0.01 && own < theirs,
                    "{} at {:.3} s: vision {own} m from its own tip, {theirs} m from the other's",
                    arm.name,
                    s.time
                );
            }
        }
    }
    let [left, right] = [&record.arms[0], &record.arms[1]];
    assert_eq!((left.name.as_str(), right.name.as_str()), ("left", "right"));
    assert_eq!(record.counters.stale_frames, 0);
}
