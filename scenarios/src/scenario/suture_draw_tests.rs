//! A suture campaign's draws: the grape, the needle and the grasps read from `[randomize]`,
//! drawn within their ranges, the plan rebuilt on them (the entry and exit on the new grape,
//! each arm waiting at its new home), and the keys refused where they mean nothing.

use super::*;
use crate::campaign::draw::draw;
use std::path::Path;

fn campaign_file() -> (String, std::path::PathBuf) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/suture-grape-campaign.toml");
    (std::fs::read_to_string(&path).unwrap(), path)
}

#[test]
fn the_suture_campaign_draws_its_grape_needle_and_grasps_within_the_files_ranges() {
    let (text, path) = campaign_file();
    let s = parse_scenario(&text, &path).unwrap();
    let r = s.randomize.clone().unwrap();
    let su = r.suture.unwrap();
    assert_eq!(su.phantom_offset, Some(3e-3));
    assert_eq!(su.needle_wire, Some([0.3e-3, 0.5e-3]));
    // "catalog": every marker of it.
    assert_eq!(r.marker_ids.as_ref().map(Vec::len), Some(4088));
    let base = s.suture.clone().unwrap();
    for run in 0..20 {
        let (d, drawn) = draw(&s, &r, run).unwrap();
        let got = drawn.suture.unwrap();
        let sp = d.suture.as_ref().unwrap();
        assert!((9.0..=12.0).contains(&got.phantom_radius_mm));
        assert!((sp.physics.phantom.radius * 1e3 - got.phantom_radius_mm).abs() < 1e-9);
        for (k, off) in got.phantom_offset_mm.iter().enumerate() {
            assert!(off.abs() <= 3.0);
            let moved = (sp.physics.phantom.centre[k] - base.physics.phantom.centre[k]) * 1e3;
            assert!((moved - off).abs() < 1e-9);
        }
        assert!((sp.plan.needle.radius - sp.physics.needle.radius).abs() < 1e-15);
        // The entry and exit on the drawn grape's surface.
        for p in [sp.plan.entry, sp.plan.exit] {
            let r = nalgebra::Vector3::from(p).norm();
            assert!((r - sp.physics.phantom.radius).abs() < 1e-12, "{p:?}");
        }
        for (k, off) in got.grasp_offset_deg.iter().enumerate() {
            assert!(off.abs() <= 5.0);
            let moved = (sp.plan.grasp_at[k] - base.plan.grasp_at[k]).to_degrees();
            assert!((moved - off).abs() < 1e-9);
        }
        // Each arm waits at the home of the drawn plan.
        let task = ctwin_controller::task::SutureTask::new(sp.plan).unwrap();
        for (k, arm) in d.arms.iter().enumerate() {
            let PathKind::Hold { target, .. } = arm.path else {
                panic!("a suture arm holds")
            };
            let home = arm.params.world_t_tc.inverse() * sp.world_t_ph() * sp.home(&task, k);
            assert!((target.translation - home.translation).norm() < 1e-12);
        }
    }
}

#[test]
fn suture_draws_without_a_suture_and_unknown_marker_sets_are_refused_by_name() {
    let (text, path) = campaign_file();
    let bad = text.replace("marker_ids = \"catalog\"", "marker_ids = \"all\"");
    let e = parse_scenario(&bad, &path).unwrap_err().to_string();
    assert!(
        e.contains("randomize.marker_ids") && e.contains("catalog"),
        "{e}"
    );
    let no_suture = format!(
        "{}\n[randomize]\nsuture_grasp_deg = 5.0\n",
        super::tests::GOOD
    );
    let e = parse_scenario(&no_suture, Path::new("t.toml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("no [suture]"), "{e}");
    let bad = text.replace(
        "suture_needle_wire_mm = [0.3, 0.5]",
        "suture_needle_wire_mm = [0.5, 0.3]",
    );
    let e = parse_scenario(&bad, &path).unwrap_err().to_string();
    assert!(e.contains("randomize.suture_needle_wire_mm"), "{e}");
}
