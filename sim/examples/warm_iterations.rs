//! How many chord steps and Jacobians a warm-started arm step takes along a smooth trajectory.
use ctwin_controller::kinematics::Configuration;
use ctwin_sim::manipulator::{ArmLoad, ArmParameters, ArmSim, reference_configuration};
use nalgebra::Vector6;

fn main() {
    let load = ArmLoad::grams(120.0);
    let q0 = *reference_configuration().as_vector();
    let mut sim = ArmSim::new(ArmParameters::default()).unwrap();
    sim.step(&reference_configuration(), None, 0.0, &load)
        .unwrap();
    let (mut iters, mut jacs) = (0, 0);
    let n = 600;
    for k in 1..=n {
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
        let s = sim.step(&q, None, 1.0 / 60.0, &load).unwrap();
        iters += s.solution.iterations;
        jacs += s.solution.jacobian_evaluations;
    }
    let nodes: usize = sim
        .state()
        .unwrap()
        .solution
        .samples
        .iter()
        .map(|s| s.len() - 1)
        .sum();
    println!(
        "per step: {:.2} chord/Newton iterations, {:.3} Jacobians, {} integration nodes",
        iters as f64 / n as f64,
        jacs as f64 / n as f64,
        nodes
    );
}
