//! Speed of the rod solver and of one quasi-static step of the simulated arm.

use criterion::{Criterion, criterion_group, criterion_main};
use ctwin_controller::kinematics::Configuration;
use ctwin_geometry::Pose;
use ctwin_sim::manipulator::{ArmLoad, ArmParameters, ArmSim, reference_configuration};
use ctwin_sim::rod::{
    Chain, ConstitutiveModel, Element, Rod, SolverOptions, Stiffness, Wrench, solve,
};
use nalgebra::{Vector3, Vector6};
use std::hint::black_box;

fn rod_chain(force_x: f64) -> Chain {
    let k = Stiffness::solid_circle(0.5e-3, 60e9, 0.3).unwrap();
    Chain {
        base: Pose::identity(),
        elements: vec![Element::Rod(Rod::arc(
            0.05,
            ConstitutiveModel::Kirchhoff,
            k,
            Vector3::new(0.0, 20.0, 0.0),
        ))],
        gravity: Vector3::zeros(),
        tip_load: Wrench {
            force: Vector3::new(force_x, 0.1, -0.2),
            moment: Vector3::zeros(),
        },
    }
}

fn rod(c: &mut Criterion) {
    let options = SolverOptions::default();
    let chain = rod_chain(0.5);
    c.bench_function("rod/solve_cold", |b| {
        b.iter(|| solve(black_box(&chain), &options, None).unwrap())
    });
    let (_, warm) = solve(&rod_chain(0.49), &options, None).unwrap();
    c.bench_function("rod/solve_warm", |b| {
        b.iter(|| solve(black_box(&chain), &options, Some(&warm)).unwrap())
    });
}

fn arm(c: &mut Criterion) {
    // A smooth trajectory at 60 Hz: each step moves θ1 and δ2 a little from the last one.
    let params = ArmParameters::default();
    let load = ArmLoad::grams(120.0);
    let q0 = *reference_configuration().as_vector();
    let mut sim = ArmSim::new(params).unwrap();
    sim.step(&reference_configuration(), None, 0.0, &load)
        .unwrap();
    let mut k = 0u64;
    c.bench_function("arm/step_120g_warm", |b| {
        b.iter(|| {
            k += 1;
            let t = k as f64 / 60.0;
            let q = Configuration::from_vector(
                q0 + Vector6::new(
                    0.0,
                    0.0,
                    0.1 * (0.5 * t).sin(),
                    0.0,
                    0.0,
                    0.2 * (0.3 * t).sin(),
                ),
            );
            sim.step(black_box(&q), None, 1.0 / 60.0, &load)
                .unwrap()
                .solution
                .iterations
        })
    });
    c.bench_function("arm/step_120g_cold", |b| {
        b.iter(|| {
            let mut fresh = ArmSim::new(ArmParameters::default()).unwrap();
            fresh
                .step(black_box(&reference_configuration()), None, 0.0, &load)
                .unwrap()
                .solution
                .iterations
        })
    });
}

criterion_group!(benches, rod, arm);
criterion_main!(benches);
