//! The task world on its own: grasps hold, miss, slip and let go; a free needle falls.

use super::tissue::TissueEvent;
use super::*;
use ctwin_geometry::Pose;
use nalgebra::{Point3, Rotation3, Vector3};

const DT: f64 = 1.0 / 60.0;

/// A jaw's opening: shut on the wire (the jaw's holding stop, 2°) or wide open (60°).
fn opening(closed: bool) -> f64 {
    if closed { 0.035 } else { 60f64.to_radians() }
}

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
                    opening: opening(closed),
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
    // The jaw opens and draws back 3 mm along its axis, its blades clear of the wire: the
    // needle falls free (an open jaw left around it would catch it on a blade).
    let back = Pose::new(
        jaw.rotation,
        jaw.translation + jaw.rotation * Vector3::z() * -3e-3,
    );
    let events = step_n(&mut w, &back, false, 12);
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
                opening: opening(true),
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
                closed: true,
                opening: opening(true),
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

#[test]
fn a_needle_turned_about_its_centre_punctures_the_grape_and_comes_out_on_its_own_track() {
    // The grape at the origin (11 mm radius); the needle upright in the x–z plane, its centre
    // 3 mm above the grape's top, tip to the left and level with the centre; a jaw holding it
    // near the tail turns it about its centre by 170° in 2 s, as the insertion phase does.
    let spec = TaskSpec::default();
    let n = spec.needle;
    let centre = Vector3::new(0.0, 0.0, 14e-3);
    let world_t_nd0 = Pose::new(
        Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
        centre,
    );
    let mut w = TaskWorld::new(spec, &world_t_nd0, 1).unwrap();
    let grip = 0.35;
    let nd_t_jaw = Pose::new(Rotation3::identity(), n.point(grip).coords);
    let turned = |theta: f64| {
        world_t_nd0 * Pose::from_rotation(Rotation3::from_axis_angle(&Vector3::z_axis(), theta))
    };
    let mut events = Vec::new();
    let steps = 120;
    let mut peak: f64 = 0.0;
    for k in 0..=steps {
        let theta = 170f64.to_radians() * k as f64 / steps as f64;
        let jaw = turned(theta) * nd_t_jaw;
        events.extend(
            w.step(
                DT,
                &[JawInput {
                    world_t_jaw: jaw,
                    closed: true,
                    opening: opening(true),
                }],
            )
            .unwrap(),
        );
        if let Some(f) = w.grasp_wrench(0) {
            peak = peak.max(f.force.norm());
        }
    }
    eprintln!(
        "{events:?}\npeak grasp force {peak:.3} N, tear {:.4} mm, tissue peak {:.3} N",
        w.tissue().tear() * 1e3,
        w.tissue().peak_force()
    );
    assert!(matches!(events[0], TaskEvent::Grasped { .. }));
    let punctured = events
        .iter()
        .position(|e| matches!(e, TaskEvent::Tissue(TissueEvent::Punctured { .. })));
    let exited = events
        .iter()
        .position(|e| matches!(e, TaskEvent::Tissue(TissueEvent::Exited { .. })));
    assert!(punctured.is_some() && exited > punctured, "{events:?}");
    // Both points on the grape's surface, either side of the needle's plane's top.
    let at = |i: usize| match events[i] {
        TaskEvent::Tissue(TissueEvent::Punctured { at, .. } | TissueEvent::Exited { at }) => {
            Vector3::from(at)
        }
        _ => unreachable!(),
    };
    let (entry, exit) = (at(punctured.unwrap()), at(exited.unwrap()));
    assert!((entry.norm() - 11e-3).abs() < 1e-6 && (exit.norm() - 11e-3).abs() < 1e-6);
    assert!(entry.x < 0.0 && exit.x > 0.0, "{entry:?} {exit:?}");
    // Driven along its own arc the needle barely tears the tissue, and the jaw feels the
    // skin's resistance (the puncture force) and the drag, not more than a newton.
    assert!(
        w.tissue().tear() < 0.1e-3,
        "tear {} mm",
        w.tissue().tear() * 1e3
    );
    assert!(peak > 0.25 && peak < 1.0, "peak {peak} N");
    assert!(!events.contains(&TaskEvent::Dropped));
}

#[test]
fn two_jaws_that_disagree_hold_the_needle_with_the_grasp_stiffness_and_the_stand_lets_go() {
    let spec = TaskSpec {
        phantom: PhantomSpec {
            centre: [0.0, 0.0, -0.5],
            radius: 11e-3,
        },
        ..TaskSpec::default()
    };
    let world_t_nd = Pose::new(
        Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
        Vector3::new(0.0, 0.0, 0.05),
    );
    let mut w = TaskWorld::new(spec, &world_t_nd, 2).unwrap().with_stand();
    let on_wire = |a: f64| {
        Pose::new(
            world_t_nd.rotation,
            world_t_nd.transform_point(&spec.needle.point(a)).coords,
        )
    };
    let (jaw1, mut jaw2) = (on_wire(0.4), on_wire(2.7));
    let input = |j1: &Pose, c1: bool, j2: &Pose, c2: bool| {
        [
            JawInput {
                world_t_jaw: *j1,
                closed: c1,
                opening: opening(c1),
            },
            JawInput {
                world_t_jaw: *j2,
                closed: c2,
                opening: opening(c2),
            },
        ]
    };
    // In its stand the needle does not fall.
    for _ in 0..30 {
        assert!(
            w.step(DT, &input(&jaw1, false, &jaw2, false))
                .unwrap()
                .is_empty()
        );
    }
    assert!(w.in_stand());
    assert!((w.needle_pose().translation - world_t_nd.translation).norm() < 1e-6);
    // Jaw 1 takes it out of the stand; jaw 2 grasps too, then moves 1 mm along x.
    let events = w.step(DT, &input(&jaw1, true, &jaw2, false)).unwrap();
    assert!(
        matches!(events[..], [TaskEvent::Grasped { jaw: 0, .. }]),
        "{events:?}"
    );
    assert!(!w.in_stand());
    w.step(DT, &input(&jaw1, true, &jaw2, true)).unwrap();
    let delta = 1e-3;
    jaw2.translation.x += delta;
    for _ in 0..30 {
        let events = w.step(DT, &input(&jaw1, true, &jaw2, true)).unwrap();
        assert!(events.is_empty(), "{events:?}");
    }
    let f2 = w.grasp_wrench(1).unwrap().force;
    let k = spec.grasp.stiffness;
    // The compliant grasp pulls jaw 2 back towards the needle with k δ (its weight rests on
    // the firm grasp of jaw 1); jaw 1 feels the same pull the other way.
    assert!((f2.x + k * delta).abs() < 0.05 * k * delta, "{f2:?}");
    let f1 = w.grasp_wrench(0).unwrap().force;
    assert!((f1.x - k * delta).abs() < 0.05 * k * delta, "{f1:?}");
    // The needle stayed with the firm jaw.
    assert!((w.needle_pose().translation - world_t_nd.translation).norm() < 1e-5);
    // Jaw 1 lets go: jaw 2 holds the needle where it is now, without snapping it over.
    let before = w.needle_pose();
    let events = w.step(DT, &input(&jaw1, false, &jaw2, true)).unwrap();
    assert_eq!(events, vec![TaskEvent::Released { jaw: 0 }]);
    for _ in 0..10 {
        w.step(DT, &input(&jaw1, false, &jaw2, true)).unwrap();
    }
    assert!((w.needle_pose().translation - before.translation).norm() < 2e-5);
    let f2 = w.grasp_wrench(1).unwrap().force;
    let weight = spec.needle.mass() * 9.81;
    assert!(
        (f2.z + weight).abs() < 0.05 * weight && f2.x.abs() < 0.05 * weight,
        "{f2:?}"
    );
}

#[test]
fn a_jaw_found_shut_on_a_thin_wire_stops_at_the_wires_opening_not_at_zero() {
    // The jaw moves 3° a frame: a 0.3 mm wire (which holds the blades at 3.4° at the grasp
    // point) is first found clamped at 0°. The grasp stops the jaws where the wire holds them,
    // so their encoder reads a held wire, not a jaw shut on nothing.
    for wire in [0.3e-3, 0.4e-3, 0.5e-3] {
        let mut spec = TaskSpec::default();
        spec.needle.wire_diameter = wire;
        let (mut w, jaw) = hanging_world(spec);
        let events = w
            .step(
                DT,
                &[JawInput {
                    world_t_jaw: jaw,
                    closed: true,
                    opening: 0.0,
                }],
            )
            .unwrap();
        assert!(
            matches!(events[0], TaskEvent::Grasped { jaw: 0, .. }),
            "{wire}: {events:?}"
        );
        let expected = 2.0 * (0.5 * wire / spec.jaw.hinge_behind).asin();
        let held = w.held_opening(0).unwrap();
        assert!(
            (held - expected).abs() < 1e-3,
            "{wire}: held at {held} rad, expected {expected}"
        );
        assert!(held > 0.05, "{wire}: {held}");
    }
}

#[test]
fn a_jaw_closing_beside_a_thin_wire_sweeps_it_to_its_mid_plane_and_holds_it() {
    // A 0.3 mm wire 1 mm to the jaw's +y side (the blades close in the jaw's y–z plane):
    // closing 3° a step, the +y blade meets it, and at 0° the still wire of the penalty
    // contacts lies past that blade's mid-plane. The blade has carried it over: a grasp, the
    // needle moved onto the jaws' mid-plane. 5 mm aside, beyond the open blades, it is a miss.
    for (aside, grasps) in [(1.0e-3, true), (5.0e-3, false)] {
        let mut spec = TaskSpec::default();
        spec.needle.wire_diameter = 0.3e-3;
        let (w, on_wire) = hanging_world(spec);
        let mut w = w.with_stand();
        let jaw = on_wire * Pose::from_translation(Vector3::new(0.0, -aside, 0.0));
        let mut events = Vec::new();
        for step in 0..=20 {
            let opening = (60.0 - 3.0 * step as f64).max(0.0).to_radians();
            events.extend(
                w.step(
                    DT,
                    &[JawInput {
                        world_t_jaw: jaw,
                        closed: true,
                        opening,
                    }],
                )
                .unwrap(),
            );
        }
        let grasped = events
            .iter()
            .any(|e| matches!(e, TaskEvent::Grasped { jaw: 0, .. }));
        assert_eq!(grasped, grasps, "{aside} m aside: {events:?}");
        if grasps {
            // The wire's grasped point now lies on the jaw's mid-plane (its y = 0).
            let nd_t_jaw = w.needle_pose().inverse() * jaw;
            let (at, _) = spec.needle.nearest(&Point3::from(nd_t_jaw.translation));
            let jaw_p_wire = nd_t_jaw.inverse().transform_point(&spec.needle.point(at));
            assert!(jaw_p_wire.y.abs() < 0.05e-3, "{jaw_p_wire:?}");
        } else {
            assert!(
                events
                    .iter()
                    .any(|e| matches!(e, TaskEvent::Missed { jaw: 0, .. })),
                "{events:?}"
            );
        }
    }
}
