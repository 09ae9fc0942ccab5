//! The manipulator against the constant-curvature model and the physics it must show.

use super::*;
use ctwin_controller::driver::ManipulatorDriver;
use ctwin_controller::kinematics::{Configuration, ConfigurationRate, forward_kinematics};
use nalgebra::Vector6;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn solve_at(params: &ArmParameters, q: &Configuration, grams: f64) -> ArmState {
    let mut sim = ArmSim::new(params.clone()).unwrap();
    sim.step(q, None, 0.0, &ArmLoad::grams(grams))
        .unwrap()
        .clone()
}

#[test]
fn unloaded_ideal_arm_is_the_constant_curvature_model() {
    let params = ArmParameters::ideal();
    let g = params.geometry;
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let mut worst: f64 = 0.0;
    for _ in 0..200 {
        let t = g.limits.theta_max;
        let q = Configuration::new(
            rng.random_range(-3.0..3.0),
            rng.random_range(0.0..0.1),
            rng.random_range(-t..t),
            rng.random_range(-3.1..3.1),
            rng.random_range(-t..t),
            rng.random_range(-3.1..3.1),
        );
        let state = solve_at(&params, &q, 0.0);
        let cc = forward_kinematics(&g, &q);
        let err = (state.tc_t_tip().translation - cc.tc_t_tip.translation).norm();
        worst = worst.max(err);
        for (a, b) in [
            (state.frames.tc_t_1e, cc.tc_t_1e),
            (state.frames.tc_t_2b, cc.tc_t_2b),
        ] {
            assert!((a.translation - b.translation).norm() <= 1e-9);
        }
        assert!(err <= 1e-9, "tip differs by {err:e} m at {q:?}");
    }
    eprintln!("worst CC tip difference over 200 configurations: {worst:e} m");
}

#[test]
fn a_120_gram_load_sags_along_gravity_by_10_to_20_mm() {
    let params = ArmParameters::default();
    let q = reference_configuration();
    let unloaded = solve_at(&params, &q, 0.0).tc_t_tip().translation;
    let loaded = solve_at(&params, &q, 120.0).tc_t_tip().translation;
    let light = solve_at(&params, &q, 20.0).tc_t_tip().translation;
    let sag = loaded - unloaded;
    let down = params.gravity_in_tc().normalize();
    eprintln!(
        "sag at the reference configuration: 120 g {:.2} mm ({:.2} mm along gravity), 20 g {:.2} mm",
        sag.norm() * 1e3,
        sag.dot(&down) * 1e3,
        (light - unloaded).norm() * 1e3
    );
    assert!(
        sag.dot(&down) > 0.9 * sag.norm(),
        "the tip must sink along gravity"
    );
    assert!(
        (0.010..=0.020).contains(&sag.norm()),
        "sag {} mm",
        sag.norm() * 1e3
    );
}

#[test]
fn mismatch_alone_gives_a_few_millimetres_of_open_loop_error() {
    let params = ArmParameters {
        segment_mass_per_length: [0.0; 2],
        link_mass: 0.0,
        wrist_mass: 0.0,
        ..ArmParameters::default()
    };
    let g = params.geometry;
    let q = reference_configuration();
    let state = solve_at(&params, &q, 0.0);
    let cc = forward_kinematics(&g, &q).tc_t_tip;
    let err = (state.tc_t_tip().translation - cc.translation).norm();
    eprintln!(
        "open-loop tip error from mismatch alone: {:.2} mm",
        err * 1e3
    );
    assert!((0.001..=0.008).contains(&err), "{} mm", err * 1e3);
}

#[test]
fn hysteresis_separates_up_and_down_going_commands() {
    let params = ArmParameters::default();
    let q = reference_configuration();
    let offset = Vector6::new(0.05, 0.005, 0.2, 0.2, 0.2, 0.2);
    // A monotone ramp from `from` to q in 20 steps.
    let approach = |p: &ArmParameters, from: Vector6<f64>| {
        let mut sim = ArmSim::new(p.clone()).unwrap();
        sim.step(
            &Configuration::from_vector(from),
            None,
            0.0,
            &ArmLoad::default(),
        )
        .unwrap();
        for k in 1..=20 {
            let s = k as f64 / 20.0;
            let c = Configuration::from_vector(from + (q.as_vector() - from) * s);
            sim.step(&c, None, 0.01, &ArmLoad::default()).unwrap();
        }
        sim.state().unwrap().tc_t_tip().translation
    };
    let from_below = approach(&params, q.as_vector() - offset);
    let from_above = approach(&params, q.as_vector() + offset);
    let gap = (from_below - from_above).norm();
    eprintln!(
        "hysteresis gap at the reference configuration: {:.2} mm",
        gap * 1e3
    );
    assert!(gap > 0.3e-3, "{gap}");
    // Without backlash the two approaches agree.
    let mut no_play = params.clone();
    no_play.mismatch.backlash = BacklashWidths {
        phi: 0.0,
        feed: 0.0,
        bending: [0.0, 0.0],
    };
    let d = (approach(&no_play, q.as_vector() - offset)
        - approach(&no_play, q.as_vector() + offset))
    .norm();
    assert!(d < 1e-9, "{d}");
}

#[test]
fn the_controller_drives_the_simulator_through_the_driver_trait() {
    let start = reference_configuration();
    let mut arm =
        SimulatedArm::new("sim", ArmParameters::default(), start, ArmLoad::grams(20.0)).unwrap();
    let before = arm.measured_cp().unwrap().unwrap();
    let driver: &mut dyn ManipulatorDriver = &mut arm;
    driver
        .servo_jv(&ConfigurationRate(Vector6::new(
            0.0, 0.0, 0.5, 0.0, 0.0, 0.0,
        )))
        .unwrap();
    for _ in 0..10 {
        arm.advance(1.0 / 60.0).unwrap();
    }
    let js = arm.measured_js().unwrap();
    assert!((js.position.theta1() - (start.theta1() + 0.5 * 10.0 / 60.0)).abs() < 1e-12);
    // 10/60 s to the nearest ns.
    assert_eq!(js.stamp.0, 166_666_667);
    let after = arm.measured_cp().unwrap().unwrap();
    assert!((after.translation - before.translation).norm() > 1e-3);
    assert!(
        arm.servo_jp(&Configuration::new(0.0, 0.5, 0.0, 0.0, 0.0, 0.0))
            .is_err()
    );
    assert!(
        arm.servo_jv(&ConfigurationRate(Vector6::repeat(f64::NAN)))
            .is_err()
    );
}

#[test]
fn bad_steps_are_refused_and_leave_the_state_alone() {
    let mut sim = ArmSim::new(ArmParameters::default()).unwrap();
    let q = reference_configuration();
    sim.step(&q, None, 0.0, &ArmLoad::default()).unwrap();
    let before = sim.state().unwrap().clone();
    assert!(sim.step(&q, None, f64::NAN, &ArmLoad::default()).is_err());
    assert!(
        sim.step(
            &q,
            None,
            0.01,
            &ArmLoad {
                tip_mass: -1.0,
                ..ArmLoad::default()
            }
        )
        .is_err()
    );
    assert_eq!(sim.state().unwrap(), &before);
    let mut bad = ArmParameters::default();
    bad.bending_stiffness[0] = 0.0;
    assert!(ArmSim::new(bad).is_err());
}
