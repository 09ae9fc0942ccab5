//! The task world on its own: grasps hold, miss, slip and let go; a free needle falls.

use super::*;
use ctwin_controller::Pose;
use nalgebra::{Rotation3, Vector3};

const DT: f64 = 1.0 / 60.0;

/// A world with the grape far below, the needle's centre at 50 mm height, its arc upright in the
/// x–z plane, and one jaw on its wire at the top of the arc.
fn hanging_world(spec: TaskSpec) -> (TaskWorld, Pose) {
    let spec = TaskSpec {
        phantom: PhantomSpec {
            centre: [0.0, 0.0, -0.5],
            radius: 11e-3,
        },
        ..spec
    };
    // {nd}'s x–y plane upright: rotate about x by 90°.
    let world_t_nd = Pose::new(
        Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
        Vector3::new(0.0, 0.0, 0.05),
    );
    let world = TaskWorld::new(spec, &world_t_nd, 1).unwrap();
    // The top of the arc: angle π/2 in {nd}, which the rotation takes to +z.
    let at = world_t_nd * Pose::translation_z(0.0);
    let p = world_t_nd.transform_point(&spec.needle.point(std::f64::consts::FRAC_PI_2));
    let jaw = Pose::new(at.rotation, p.coords);
    (world, jaw)
}

fn step_n(w: &mut TaskWorld, jaw: &Pose, closed: bool, n: usize) -> Vec<TaskEvent> {
    let mut events = Vec::new();
    for _ in 0..n {
        events.extend(
            w.step(
                DT,
                &[JawInput {
                    world_t_jaw: *jaw,
                    closed,
                }],
            )
            .unwrap(),
        );
    }
    events
}

#[test]
fn a_held_needle_hangs_from_the_jaw_with_its_weight_on_it() {
    let (mut w, jaw) = hanging_world(TaskSpec::default());
    let events = step_n(&mut w, &jaw, true, 60);
    assert!(
        matches!(events[0], TaskEvent::Grasped { jaw: 0, at } if (at - std::f64::consts::FRAC_PI_2).abs() < 1e-3),
        "{events:?}"
    );
    assert_eq!(events.len(), 1, "{events:?}");
    let mass = TaskSpec::default().needle.mass();
    let wrench = w.grasp_wrench(0).unwrap();
    // The jaw carries the needle's weight, pulled down.
    eprintln!("held: {wrench:?}, weight {} N", mass * 9.81);
    assert!(
        (wrench.force - Vector3::new(0.0, 0.0, -mass * 9.81)).norm() < 0.05 * mass * 9.81,
        "{:?}",
        wrench.force
    );
    // It sags by about its weight over the grasp's stiffness (0.09 µm), nowhere near a drop.
    let sag = 0.05 - w.needle_pose().translation.z;
    assert!(sag.abs() < 5e-6, "sag {sag}");
}

#[test]
fn a_needle_let_go_in_mid_air_falls_and_is_reported_dropped() {
    let (mut w, jaw) = hanging_world(TaskSpec::default());
    step_n(&mut w, &jaw, true, 10);
    let z0 = w.needle_pose().translation.z;
    let events = step_n(&mut w, &jaw, false, 12);
    assert_eq!(
        events,
        vec![TaskEvent::Released { jaw: 0 }, TaskEvent::Dropped]
    );
    let t = 12.0 * DT;
    let fall = z0 - w.needle_pose().translation.z;
    let free = 0.5 * 9.81 * t * t;
    assert!(
        (fall - free).abs() < 0.03 * free,
        "fell {fall} m, free fall {free} m"
    );
}

#[test]
fn a_jaw_closing_beyond_its_reach_misses_and_an_overloaded_grasp_slips() {
    let (mut w, jaw) = hanging_world(TaskSpec::default());
    let away = Pose::new(jaw.rotation, jaw.translation + Vector3::new(0.0, 3e-3, 0.0));
    let events = step_n(&mut w, &away, true, 1);
    assert!(
        matches!(events[..], [TaskEvent::Missed { jaw: 0, distance }] if (distance - 3e-3).abs() < 1e-4),
        "{events:?}"
    );
    // A slip limit under the needle's weight: it slips at once and falls.
    let weak = TaskSpec {
        grasp: GraspSpec {
            slip_force: 1e-4,
            ..GraspSpec::default()
        },
        ..TaskSpec::default()
    };
    let (mut w, jaw) = hanging_world(weak);
    let events = step_n(&mut w, &jaw, true, 3);
    assert!(matches!(events[0], TaskEvent::Grasped { .. }), "{events:?}");
    assert!(
        matches!(events[1], TaskEvent::Slipped { jaw: 0, .. }),
        "{events:?}"
    );
    assert_eq!(events[2], TaskEvent::Dropped, "{events:?}");
    assert!(!w.held());
}

#[test]
fn a_moving_jaw_carries_the_needle_and_bad_inputs_are_errors() {
    let (mut w, jaw) = hanging_world(TaskSpec::default());
    step_n(&mut w, &jaw, true, 5);
    let nd0 = w.needle_pose();
    // 5 mm along y in half a second.
    for k in 1..=30 {
        let to = Pose::new(
            jaw.rotation,
            jaw.translation + Vector3::new(0.0, 5e-3 * k as f64 / 30.0, 0.0),
        );
        w.step(
            DT,
            &[JawInput {
                world_t_jaw: to,
                closed: true,
            }],
        )
        .unwrap();
    }
    step_n(
        &mut w,
        &Pose::new(jaw.rotation, jaw.translation + Vector3::new(0.0, 5e-3, 0.0)),
        true,
        10,
    );
    let moved = w.needle_pose().translation - nd0.translation;
    assert!(
        (moved - Vector3::new(0.0, 5e-3, 0.0)).norm() < 1e-5,
        "{moved:?}"
    );
    assert!(w.step(f64::NAN, &[]).is_err());
    assert!(w.step(DT, &[]).is_err());
    let mut bad = jaw;
    bad.translation.x = f64::INFINITY;
    assert!(
        w.step(
            DT,
            &[JawInput {
                world_t_jaw: bad,
                closed: true
            }]
        )
        .is_err()
    );
    let bad_spec = TaskSpec {
        substeps: 0,
        ..TaskSpec::default()
    };
    assert!(TaskWorld::new(bad_spec, &Pose::identity(), 1).is_err());
}
