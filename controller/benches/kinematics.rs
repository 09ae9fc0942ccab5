//! Speed of the kinematics the controller runs every cycle: forward kinematics, the analytic
//! Jacobian, the singularity-robust inverse of eq. (6), and one IK solve.

use criterion::{Criterion, criterion_group, criterion_main};
use ctwin_controller::kinematics::{
    Configuration, IkOptions, ManipulatorGeometry, forward_kinematics, jacobian,
    singularity_robust_inverse, solve_ik,
};
use std::hint::black_box;

fn kinematics(c: &mut Criterion) {
    let g = ManipulatorGeometry::default();
    let q = Configuration::new(0.3, 0.04, 0.9, 0.4, 1.1, -2.0);
    c.bench_function("kinematics/forward", |b| {
        b.iter(|| forward_kinematics(black_box(&g), black_box(&q)))
    });
    c.bench_function("kinematics/jacobian", |b| {
        b.iter(|| jacobian(black_box(&g), black_box(&q)))
    });
    let j = jacobian(&g, &q);
    c.bench_function("kinematics/robust_inverse", |b| {
        b.iter(|| singularity_robust_inverse(black_box(&j), 1e-4, 1e-3))
    });
    let target = forward_kinematics(&g, &q).tc_t_tip;
    let home = Configuration::default_start();
    let options = IkOptions::default();
    c.bench_function("kinematics/ik_from_home", |b| {
        b.iter(|| {
            solve_ik(
                black_box(&g),
                black_box(&target),
                black_box(&home),
                &options,
            )
        })
    });
    // The controller's case: the target is a small step from the current configuration.
    let near = Configuration::from_vector(q.as_vector() * 1.02);
    c.bench_function("kinematics/ik_warm_start", |b| {
        b.iter(|| {
            solve_ik(
                black_box(&g),
                black_box(&target),
                black_box(&near),
                &options,
            )
        })
    });
}

criterion_group!(benches, kinematics);
criterion_main!(benches);
