//! The rods and the task world solved together within each step: two arms of the grape
//! suture hold the needle for 5 s while both closed loops fight over where it should be. With
//! the old explicit coupling (the tip loads a step behind the grasps) this rang; solved to a
//! fixed point each step, the force between the grips grows smoothly as the loops wind the
//! arms up against each other and settles near the grasp's stiffness times the disagreement.
//!
//! No camera: each loop closes on the arm's true tip (what perfect vision would give), with a
//! resolved-rate P law through the controller's Jacobian, so that the test is about the
//! coupling, not the tracker.

use ctwin_controller::driver::ManipulatorDriver;
use ctwin_controller::kinematics::{
    ConfigurationRate, jacobian, pose_error, singularity_robust_inverse,
};
use ctwin_controller::task::SutureTask;
use ctwin_geometry::Pose;
use ctwin_scenarios::scenario::load_scenario;
use ctwin_sim::manipulator::SimulatedJaw;
use ctwin_sim::task::TaskWorld;
use ctwin_twin::{TwinArm, TwinTask};
use nalgebra::Vector3;

const DT: f64 = 1.0 / 60.0;
/// The loops' gain (1/s): the paper's PD law's proportional part at its order.
const GAIN: f64 = 3.0;

/// One resolved-rate step of each arm towards its goal (`tc_T_tip`, believed trocar frame) on
/// its true tip.
fn servo(arms: &mut [TwinArm], goals: &[Pose]) {
    for (arm, goal) in arms.iter_mut().zip(goals) {
        let tip = arm.true_tip().unwrap();
        let geometry = arm.sim().sim().params().geometry;
        let q = arm.driver().measured_js().unwrap().position;
        let j = jacobian(&geometry, &q);
        let (inv, _) = singularity_robust_inverse(&j, 1e-4, 1e-3).unwrap();
        let rate = inv * pose_error(goal, &tip) * GAIN;
        arm.driver().servo_jv(&ConfigurationRate(rate)).unwrap();
    }
}

#[test]
fn two_closed_loops_holding_the_needle_for_five_seconds_wind_up_smoothly_without_ringing() {
    let path = ctwin_tests::workspace_root().join("scenarios/scenarios/suture-grape.toml");
    let spec = load_scenario(&path).unwrap().loop_spec(true, None);
    let s = spec.suture.as_ref().unwrap();
    let task = SutureTask::new(s.plan).unwrap();
    // Both grasps on the needle where it waits in its stand, above the grape.
    let ph_t_nd = s.plan.ph_t_nd_start;
    let world_t_ph = s.world_t_ph();
    let grasp = |k: usize| world_t_ph * task.planned_grasp(k, &ph_t_nd);
    let mut arms: Vec<TwinArm> = spec
        .arms
        .iter()
        .enumerate()
        .map(|(k, a)| {
            let target = a.params.world_t_tc.inverse() * grasp(k);
            TwinArm::new(&a.name, &a.params, a.marker_id, a.load_kg, &target)
                .unwrap()
                .with_gripper()
        })
        .collect();
    let mut goals: Vec<Pose> = arms
        .iter()
        .enumerate()
        .map(|(k, arm)| arm.world_t_tc().inverse() * grasp(k))
        .collect();
    // Onto the grasps, jaws open (no task yet: nothing to touch).
    for _ in 0..180 {
        servo(&mut arms, &goals);
        for arm in &mut arms {
            arm.advance(DT).unwrap();
        }
    }
    for (k, arm) in arms.iter().enumerate() {
        let e = pose_error(&goals[k], &arm.true_tip().unwrap());
        assert!(
            e.fixed_rows::<3>(0).norm() < 0.05e-3,
            "arm {k} off its grasp by {e:?}"
        );
    }
    let world = TaskWorld::new(s.physics, &(world_t_ph * ph_t_nd), 2)
        .unwrap()
        .with_stand();
    let mut twin_task = TwinTask::new(world);
    let mut time = 0.0;
    let mut step = |arms: &mut Vec<TwinArm>, goals: &[Pose], task: &mut TwinTask| {
        servo(arms, goals);
        for arm in arms.iter_mut() {
            arm.advance(DT).unwrap();
        }
        time += DT;
        task.advance(arms, time, DT).unwrap();
    };
    // Both jaws shut (arm 1 first, as in the suture): both hold it, the stand lets go.
    for k in 0..2 {
        arms[k].driver().jaw_servo_jp(0.0).unwrap();
        for _ in 0..30 {
            step(&mut arms, &goals, &mut twin_task);
        }
    }
    let world = twin_task.world();
    assert!(
        world.held_at(0).is_some() && world.held_at(1).is_some(),
        "both should hold: {:?}",
        twin_task.events()
    );
    assert!(!world.in_stand());
    // The fight: arm 2's goal 1 mm off along its jaw's x (along the wire), arm 1 holds its own.
    let delta = 1e-3;
    let jaw_x = goals[1].rotation * Vector3::x();
    goals[1].translation += jaw_x * delta;
    let mut force = Vec::new();
    for _ in 0..300 {
        step(&mut arms, &goals, &mut twin_task);
        let f = twin_task.grasp_wrench(1).expect("arm 2 holds").force.norm();
        force.push(f);
    }
    let stats = *twin_task.coupling_stats();
    eprintln!(
        "force 0.5 s {:.4} N, 1.5 s {:.4} N, 3 s {:.4} N, 5 s {:.4} N; coupling {stats:?}",
        force[29], force[89], force[179], force[299]
    );
    assert!(twin_task.world().held_at(0).is_some() && twin_task.world().held_at(1).is_some());
    // Bounded: never more than the grasp's spring over the whole disagreement (with 20 %
    // for the compliance the loops see turning), far from a slip.
    let k_grasp = s.physics.grasp.stiffness;
    let max = force.iter().copied().fold(0.0, f64::max);
    assert!(max < 1.2 * k_grasp * delta, "peak {max} N");
    // It grows as the loops wind up, and reaches most of k δ within 5 s.
    assert!(force[299] > force[29], "{} → {}", force[29], force[299]);
    assert!(force[299] > 0.5 * k_grasp * delta, "{} N", force[299]);
    // No ringing: ringing is a force that swings back and forth from one frame to the next
    // (the old coupling rang at two frames). Count the reversals of the force's change that
    // are more than the coupling's tolerance either way: a smooth path has a handful (the
    // loops' own transient in the first half second turns it once down and once up).
    let tolerance = ctwin_twin::CouplingSettings::default().force_tolerance;
    let change: Vec<f64> = force.windows(2).map(|w| w[1] - w[0]).collect();
    let reversals = change
        .windows(2)
        .filter(|d| {
            d[0] * d[1] < 0.0 && d[0].abs() > 2.0 * tolerance && d[1].abs() > 2.0 * tolerance
        })
        .count();
    eprintln!(
        "forces every 0.1 s (mN): {:?}; {reversals} reversals",
        force
            .iter()
            .step_by(6)
            .map(|f| (f * 1e4).round() / 10.0)
            .collect::<Vec<_>>()
    );
    assert!(
        reversals <= 4,
        "{reversals} reversals of the force's change"
    );
    // Past the loops' transient (the first half second) the force only grows, but for the
    // coupling's tolerance in each step.
    let mut highest: f64 = 0.0;
    let mut drawdown: f64 = 0.0;
    for f in &force[30..] {
        highest = highest.max(*f);
        drawdown = drawdown.max(highest - f);
    }
    assert!(
        drawdown < 5.0 * tolerance,
        "fell back {drawdown} N after 0.5 s"
    );
    // The jaws stayed on their stops, the loads agreed within the coupling's tolerance.
    for (k, arm) in arms.iter().enumerate() {
        let stop = twin_task.world().held_opening(k).unwrap();
        assert!(
            stop > SimulatedJaw::HOLDING,
            "the wire stops the jaw at {stop} rad"
        );
        assert!((arm.sim().jaw().unwrap().opening - stop).abs() < 1e-9);
    }
    assert!(stats.max_residual <= 1e-4, "{stats:?}");
}

#[test]
fn a_jaw_pushed_into_the_grape_is_held_out_by_its_blades_and_the_press_is_recorded() {
    let path = ctwin_tests::workspace_root().join("scenarios/scenarios/suture-grape.toml");
    let spec = load_scenario(&path).unwrap().loop_spec(true, None);
    let s = spec.suture.as_ref().unwrap();
    let task = SutureTask::new(s.plan).unwrap();
    let world_t_ph = s.world_t_ph();
    let radius = s.physics.phantom.radius;
    // Arm 1's jaw as it takes the needle, moved over the grape's top: its blades 1 mm above.
    let a = &spec.arms[0];
    let jaw = world_t_ph * task.planned_grasp(0, &s.plan.ph_t_nd_start);
    let blades = s.physics.jaw;
    let lowest = blades
        .blades(0.0)
        .iter()
        .flat_map(|b| {
            [-1.0, 1.0].into_iter().flat_map(move |x| {
                [-1.0, 1.0].into_iter().flat_map(move |y| {
                    [-1.0, 1.0].into_iter().map(move |z| {
                        let half = Vector3::new(
                            x * 0.5 * blades.blade_width,
                            y * 0.5 * blades.blade_thickness,
                            z * 0.5 * blades.blade_length,
                        );
                        (jaw.rotation * b.transform_point(&half.into()).coords).z
                    })
                })
            })
        })
        .fold(f64::INFINITY, f64::min);
    let above = |h: f64| {
        Pose::new(
            jaw.rotation,
            world_t_ph.translation + Vector3::new(0.0, 0.0, radius + h - lowest),
        )
    };
    let goal = a.params.world_t_tc.inverse() * above(1e-3);
    let mut arms = vec![
        TwinArm::new(&a.name, &a.params, a.marker_id, a.load_kg, &goal)
            .unwrap()
            .with_gripper(),
    ];
    arms[0].driver().jaw_servo_jp(0.0).unwrap();
    let far = Pose::from_translation(world_t_ph.translation + Vector3::new(0.0, 0.2, 0.0));
    let mut world_task = TwinTask::new(TaskWorld::new(s.physics, &far, 1).unwrap().with_stand());
    let mut time = 0.0;
    // Settle above, then the loop's goal 2 mm into the grape for 2 s.
    let mut deepest: f64 = 0.0;
    let mut pressed: f64 = 0.0;
    for k in 0..180 {
        let goals = [arms[0].world_t_tc().inverse() * above(if k < 60 { 1e-3 } else { -2e-3 })];
        servo(&mut arms, &goals);
        arms[0].advance(DT).unwrap();
        time += DT;
        world_task.advance(&mut arms, time, DT).unwrap();
        let c = world_task.world().jaw_contacts(0).unwrap();
        deepest = deepest.max(c.grape_depth());
        pressed = pressed.max(c.grape_force());
        // The blades' press is the arm's load: the grape pushes the jaw up.
        if c.grape_force() > 0.0 {
            assert!(world_task.load(0).force.z > 0.0);
        }
    }
    let bruise = world_task.world().bruise();
    eprintln!(
        "deepest {:.3} mm, press {:.3} N, bruise {:.3} mm, coupling {:?}",
        deepest * 1e3,
        pressed,
        bruise * 1e3,
        world_task.coupling_stats()
    );
    // Held out: the blades indent the grape by the press over the contact's stiffness, far
    // less than the 2 mm the loop asks for.
    assert!(pressed > 0.0);
    assert!(deepest < 1e-3, "the blades went {} mm in", deepest * 1e3);
    assert!(deepest <= 1.05 * pressed / blades.tissue_stiffness + 1e-5);
    // A press past the bruise force is damage, in the record with the tear.
    if pressed > blades.bruise_force * 1.05 {
        assert!(bruise > 0.0);
    }
    assert!(
        (world_task.world().tissue_damage() - (world_task.world().tissue().tear() + bruise)).abs()
            < 1e-12
    );
}

/// A rod of compliance `c` against a world of stiffness `k` about a rest point: the load the
/// world gives at the rod's tip, `W(L) = k (x0 − c L)`. Taking the world's answer as the next
/// load (the explicit coupling) diverges for k c > 1; the coupling's Anderson mixing converges.
#[test]
fn a_stiff_world_on_a_soft_arm_converges_where_the_explicit_coupling_diverges() {
    use ctwin_twin::coupling::Anderson;
    use nalgebra::DVector;
    let (k, c, x0) = (
        DVector::from_vec(vec![2000.0, 400.0, 1.0]),
        0.02,
        DVector::from_vec(vec![1e-3, -2e-3, 5e-3]),
    );
    let world = |l: &DVector<f64>| (&x0 - l * c).component_mul(&k);
    let exact = x0.component_mul(&k).component_div(&k.map(|k| 1.0 + k * c));
    let mut l = DVector::zeros(3);
    for _ in 0..5 {
        l = world(&l);
    }
    assert!(
        (&l - &exact).amax() > 10.0,
        "explicit should diverge here: {l}"
    );
    let mut acc = Anderson::new(0.5, 8);
    let mut l = DVector::zeros(3);
    let mut iterations = 0;
    while (world(&l) - &l).amax() > 1e-9 {
        l = acc.next(&l, &world(&l));
        iterations += 1;
        assert!(iterations < 20, "not converged: {l} against {exact}");
    }
    assert!((&l - &exact).amax() < 1e-8, "{l} against {exact}");
}

#[test]
fn the_blades_drawn_are_the_blades_that_touch() {
    let drawn = ctwin_render::scene::JAW_BLADES;
    let touching = ctwin_sim::task::JawSpec::default();
    assert_eq!(drawn.hinge_behind, touching.hinge_behind);
    assert_eq!(drawn.length, touching.blade_length);
    assert_eq!(drawn.width, touching.blade_width);
    assert_eq!(drawn.thickness, touching.blade_thickness);
}
