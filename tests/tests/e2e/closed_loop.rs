//! The closed loop on the twin (lavapipe in CI): under a 120 g tip load the vision-based loop
//! holds the tip many times closer to its target than open loop, and an occlusion makes the
//! controller bridge on the kinematic prediction and come back, with the error bounded.

use ctwin_controller::control::{Mode, ModeCause};
use ctwin_controller::kinematics::{Configuration, ManipulatorGeometry, forward_kinematics};
use ctwin_geometry::Pose;
use ctwin_render::RenderSettings;
use ctwin_scenarios::runner::run;
use ctwin_scenarios::spec::{ArmSpec, LoopSpec, Occlusion};
use ctwin_scenarios::stats::following_error;

fn target() -> Pose {
    let q = Configuration::new(0.0, 0.03, 0.4, 0.0, 0.4, std::f64::consts::PI);
    forward_kinematics(&ManipulatorGeometry::default(), &q).tc_t_tip
}

fn spec(closed_loop: bool, frames: usize) -> LoopSpec {
    LoopSpec {
        seed: 5,
        render: RenderSettings::default(),
        ..LoopSpec::single_arm(ArmSpec {
            load_kg: 0.12,
            closed_loop,
            targets: vec![target(); frames],
            ..ArmSpec::default()
        })
    }
}

#[test]
fn closed_loop_under_120_g_beats_open_loop_many_times() {
    let open = run(&spec(false, 60)).unwrap();
    let closed = run(&spec(true, 150)).unwrap();
    let (open_p, open_r) = following_error(&open.samples()[30..]);
    let (closed_p, closed_r) = following_error(&closed.samples()[90..]);
    let seen = closed
        .samples()
        .iter()
        .filter(|s| s.vision.is_some())
        .count();
    eprintln!(
        "hold under 120 g: open loop {:.2} mm / {:.2}°, closed loop {:.3} ± {:.3} mm / {:.3}° \
         (last second); vision in {seen}/150 frames; {:.0} ms per closed-loop frame",
        open_p[0] * 1e3,
        open_r[0].to_degrees(),
        closed_p[0] * 1e3,
        closed_p[1] * 1e3,
        closed_r[0].to_degrees(),
        closed.wall_per_frame * 1e3
    );
    // Open loop keeps the sag and the mismatch; closed loop removes most of it.
    assert!(open_p[0] > 5e-3, "{}", open_p[0]);
    assert!(
        closed_p[0] * 5.0 < open_p[0],
        "{} vs {}",
        closed_p[0],
        open_p[0]
    );
    assert!(closed_p[0] < 1e-3, "{}", closed_p[0]);
    assert!(closed_r[0] < open_r[0] / 3.0);
    assert_eq!(closed.samples().last().unwrap().mode, Mode::ClosedLoop);
    // The tracker's tip pose agrees with the truth.
    for s in closed.samples().iter().filter(|s| s.vision.is_some()) {
        let e = (s.vision.unwrap().translation - s.truth.translation).norm();
        assert!(e < 0.5e-3, "vision error {e} at {}", s.time);
    }
}

#[test]
fn an_occlusion_switches_to_prediction_and_back_with_the_error_bounded() {
    let mut s = spec(true, 150);
    s.occlusion = Some(Occlusion {
        arm: 0,
        frames: 80..110,
    });
    let rec = run(&s).unwrap();
    let during: Vec<_> = rec.samples()[80..110].iter().map(|x| x.mode).collect();
    eprintln!("modes during the occlusion: {during:?}");
    assert!(
        rec.samples()[80..110].iter().all(|x| x.vision.is_none()),
        "the key hides the marker"
    );
    assert!(during.iter().all(|m| *m == Mode::Predicted), "{during:?}");
    assert_eq!(rec.samples().last().unwrap().mode, Mode::ClosedLoop);
    let lost = rec
        .events()
        .iter()
        .filter(|e| e.cause == ModeCause::VisionLost)
        .count();
    assert!(lost >= 1);
    let (p, _) = following_error(&rec.samples()[80..110]);
    let worst = rec.samples()[80..150]
        .iter()
        .map(|x| (x.target.translation - x.truth.translation).norm())
        .fold(0.0, f64::max);
    eprintln!(
        "error during the occlusion {:.3} mm mean, worst after it began {:.3} mm",
        p[0] * 1e3,
        worst * 1e3
    );
    assert!(worst < 2e-3, "{worst}");
    // Blind, the tracker searches where the prediction puts the marker, not the whole frames
    // (a 1080p pair is 4.1 Mpx; one whole-image search every 30 blind frames is allowed).
    let whole = rec.samples()[80..110]
        .iter()
        .filter(|x| x.pixels > 2_000_000)
        .count();
    let largest_region = rec.samples()[80..110]
        .iter()
        .map(|x| x.pixels)
        .filter(|&p| p <= 2_000_000)
        .max()
        .unwrap();
    eprintln!("blind frames: {whole} whole-image renders, largest region {largest_region} px");
    assert!(whole <= 2, "{whole} whole-image renders while blind");
    assert!(largest_region < 1_000_000);
}

#[test]
fn an_operation_transition_opens_the_loop_and_closing_it_again_does_not_jerk() {
    use ctwin_controller::control::MotionLimits;
    let mut s = spec(true, 220);
    s.arms[0].operation_transitions = std::iter::once(60..100).collect();
    let rec = run(&s).unwrap();
    let modes: Vec<_> = rec.samples().iter().map(|x| x.mode).collect();
    assert!(
        modes[60..100].iter().all(|m| *m == Mode::OpenLoop),
        "{modes:?}"
    );
    assert!(
        modes[100..].iter().all(|m| *m != Mode::OpenLoop),
        "{modes:?}"
    );
    let opened = rec
        .events()
        .iter()
        .find(|e| e.to == Mode::OpenLoop)
        .expect("the transition is an event");
    assert_eq!(opened.cause, ModeCause::OperationTransition);
    assert!((opened.time - 1.0).abs() < 1e-9, "{}", opened.time);
    // Under 120 g the open-loop tip sags away; back in closed loop it returns, and no cycle
    // changes the command faster than the rate-change bound.
    let error =
        |x: &ctwin_scenarios::record::Sample| (x.target.translation - x.truth.translation).norm();
    let sagged = error(&rec.samples()[99]);
    let (back, _) = following_error(&rec.samples()[190..]);
    eprintln!(
        "operation transition: {:.2} mm at its end, {:.3} mm in the last half second",
        sagged * 1e3,
        back[0] * 1e3
    );
    assert!(sagged > 5e-3, "{sagged}");
    assert!(back[0] < 1e-3, "{}", back[0]);
    // The bound is per second of the time that passed between the cycles (the frames' stamps,
    // whole nanoseconds: 16 666 667 ns for a period of 1/60 s).
    let limits = MotionLimits::default();
    for w in rec.samples().windows(2) {
        let elapsed = w[1].time - w[0].time;
        assert!((elapsed - s.dt).abs() < 1e-9, "{elapsed}");
        for j in 0..6 {
            let change = (w[1].rate[j] - w[0].rate[j]).abs();
            assert!(
                change <= limits.max_rate_change[j] * elapsed * (1.0 + 1e-9),
                "joint {j} changed {change} at {}",
                w[1].time
            );
        }
    }
}

#[test]
fn a_target_outside_the_workspace_is_approached_within_the_limits() {
    use ctwin_controller::control::MotionLimits;
    // 80 mm to the side of the trocar axis: beyond any configuration's reach.
    let far = Pose::from_translation(nalgebra::Vector3::new(0.08, 0.0, 0.09));
    let mut s = spec(true, 90);
    // Start at a reachable target, then ask for the far one.
    s.arms[0].targets = [vec![target(); 10], vec![far; 80]].concat();
    let rec = run(&s).unwrap();
    let limits = MotionLimits::default();
    let geometry = ManipulatorGeometry::default();
    let bounds = geometry.limits.bounds();
    let mut closest = f64::INFINITY;
    for x in rec.samples() {
        // What the controller commanded stays within every limit.
        let rate = nalgebra::Vector6::from_row_slice(&x.rate);
        let twist = ctwin_controller::kinematics::jacobian(&geometry, &x.configuration) * rate;
        let v = (twist[0].powi(2) + twist[1].powi(2) + twist[2].powi(2)).sqrt();
        assert!(
            v <= limits.max_tip_speed * (1.0 + 1e-6),
            "commanded tip speed {v} at {}",
            x.time
        );
        for j in 0..6 {
            assert!(x.rate[j].abs() <= limits.max_rate[j] * (1.0 + 1e-9));
            let q = x.configuration.as_vector()[j];
            assert!(
                q >= bounds[j][0] - 1e-12 && q <= bounds[j][1] + 1e-12,
                "joint {j}"
            );
        }
        closest = closest.min((x.truth.translation - far.translation).norm());
    }
    let first = (rec.samples()[10].truth.translation - far.translation).norm();
    eprintln!(
        "unreachable target: from {:.1} mm to {:.1} mm away",
        first * 1e3,
        closest * 1e3
    );
    assert!(closest < first, "it moves towards the target");
}
