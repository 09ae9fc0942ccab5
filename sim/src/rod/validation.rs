//! Validation of the rod solver against independent solutions.
//!
//! - Small deflection: a cantilever with a tip force `F` perpendicular to it deflects by
//!   `F L³ / (3 EI)` to first order; the nonlinear correction is O((F L²/EI)²).
//! - Large deflection: the planar elastica `EI θ'' = −F cos θ` (θ the tangent angle from the
//!   clamp axis, force along the deflection direction), solved here by scalar shooting on
//!   `θ'(0)` with bisection and a fine midpoint integration, i.e. by another method than the
//!   6-unknown Newton shooting under test.
//! - Preshaped arc: with `u* = (0, κ, 0)` and no load, `p(s) = ((1 − cos κs)/κ, 0, sin κs/κ)`.
//! - Global equilibrium: the base wrench balances every external load taken about the base,
//!   with the distributed weight integrated over the solved centre line.
//! - Cosserat vs Kirchhoff: the extra compliance is `K_se⁻¹`, so the shape difference scales
//!   with 1/(GA, EA).

use super::*;
use crate::SimError;
use ctwin_geometry::Pose;
use nalgebra::Vector3;

fn nitinol(radius: f64) -> Stiffness {
    Stiffness::solid_circle(radius, 60e9, 0.3).unwrap()
}

fn cantilever(rod: Rod, tip_force: Vector3<f64>) -> Chain {
    Chain {
        base: Pose::identity(),
        elements: vec![Element::Rod(rod)],
        gravity: Vector3::zeros(),
        tip_load: Wrench {
            force: tip_force,
            moment: Vector3::zeros(),
        },
    }
}

/// Net force and moment (about the base) of every external load and the base reaction on the
/// solved shape, with the distributed weight integrated over the solved centre line by
/// composite Simpson (3/8 on an odd tail) on each run of equally spaced nodes. Both are zero
/// for a shape in equilibrium.
fn equilibrium_error(chain: &Chain, s: &Solution) -> (f64, f64) {
    let o = chain.base.translation;
    let tip = s.tip().translation;
    let mut force = chain.tip_load.force - s.base_force;
    let mut moment = chain.tip_load.moment + (tip - o).cross(&chain.tip_load.force) - s.base_moment;
    for (k, element) in chain.elements.iter().enumerate() {
        let (poses, arc) = (&s.samples[k], &s.sample_arc_lengths[k]);
        match element {
            Element::Rod(rod) => {
                let w = chain.gravity * rod.mass_per_length;
                // ∫ (p − o) ds over runs of equal spacing.
                let mut integral = Vector3::zeros();
                let mut begin = 0;
                while begin + 1 < poses.len() {
                    let h = arc[begin + 1] - arc[begin];
                    let mut end = begin + 1;
                    while end + 1 < poses.len()
                        && ((arc[end + 1] - arc[end]) - h).abs() < 1e-12 * rod.length
                    {
                        end += 1;
                    }
                    let f = |i: usize| poses[i].translation - o;
                    let n = end - begin;
                    let simpson = |a: usize, b: usize| {
                        let mut acc = f(a) + f(b);
                        for i in a + 1..b {
                            acc += f(i) * if (i - a) % 2 == 1 { 4.0 } else { 2.0 };
                        }
                        acc * (h / 3.0)
                    };
                    integral += match n {
                        1 => (f(begin) + f(end)) * (0.5 * h),
                        _ if n % 2 == 0 => simpson(begin, end),
                        3 => {
                            (f(begin) + f(begin + 1) * 3.0 + f(begin + 2) * 3.0 + f(end))
                                * (3.0 * h / 8.0)
                        }
                        _ => {
                            simpson(begin, end - 3)
                                + (f(end - 3) + f(end - 2) * 3.0 + f(end - 1) * 3.0 + f(end))
                                    * (3.0 * h / 8.0)
                        }
                    };
                    begin = end;
                }
                force += w * rod.length;
                moment += integral.cross(&w);
                for load in &rod.point_loads {
                    let node = arc
                        .iter()
                        .position(|a| (a - load.s).abs() < 1e-12)
                        .expect("a node at each point load");
                    force += load.wrench.force;
                    moment += (poses[node].translation - o).cross(&load.wrench.force)
                        + load.wrench.moment;
                }
            }
            Element::Rigid(body) => {
                let weight = chain.gravity * body.mass;
                let com = poses[0].transform_point(&nalgebra::Point3::from(body.centre_of_mass));
                force += weight;
                moment += (com.coords - o).cross(&weight);
            }
        }
    }
    (force.norm(), moment.norm())
}

/// Solve and check global equilibrium to 1e-9 (N and N m).
fn solve_balanced(chain: &Chain, options: &SolverOptions) -> Solution {
    let (s, _) = solve(chain, options, None).unwrap();
    let (f, m) = equilibrium_error(chain, &s);
    assert!(
        f <= 1e-9 && m <= 1e-9,
        "out of equilibrium by {f:e} N and {m:e} N m"
    );
    s
}

#[test]
fn small_deflection_cantilever_matches_beam_theory() {
    let (l, r) = (0.05, 0.5e-3);
    let k = nitinol(r);
    let f = 1e-3;
    let chain = cantilever(
        Rod::straight(l, ConstitutiveModel::Kirchhoff, k),
        Vector3::new(f, 0.0, 0.0),
    );
    let (s, _) = solve(&chain, &SolverOptions::default(), None).unwrap();
    let beam = f * l.powi(3) / (3.0 * k.bending[0]);
    let x = s.tip().translation.x;
    eprintln!(
        "small deflection: {x:e} m vs F L³/3EI = {beam:e} m (relative {:e})",
        (x - beam) / beam
    );
    assert!(((x - beam) / beam).abs() < 1e-5, "{x} vs {beam}");
    // Reaction: the rod pulls its clamp along +x and twists it about −y·… : m(0) = p_L × F.
    assert!((s.base_force - Vector3::new(f, 0.0, 0.0)).norm() < 1e-10);
    assert!((s.base_moment.y - f * s.tip().translation.z).abs() < 1e-12);
}

/// Planar elastica by scalar shooting: returns the tip (x, z) for a cantilever of length `l`,
/// bending stiffness `ei`, with tip force `f` along +x.
fn elastica_tip(l: f64, ei: f64, f: f64) -> (f64, f64) {
    let steps = 200_000;
    let h = l / steps as f64;
    // θ' = ω, ω' = −(f/ei) cos θ; x' = sin θ, z' = cos θ; shoot ω(0) so that ω(l) = 0.
    let run = |omega0: f64| {
        let (mut th, mut om, mut x, mut z) = (0.0f64, omega0, 0.0f64, 0.0f64);
        for _ in 0..steps {
            // Explicit midpoint rule.
            let thm = th + 0.5 * h * om;
            let omm = om - 0.5 * h * f / ei * th.cos();
            x += h * thm.sin();
            z += h * thm.cos();
            th += h * omm;
            om -= h * f / ei * thm.cos();
        }
        (om, x, z)
    };
    let (mut lo, mut hi) = (0.0, f * l / ei * 1.0001);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if run(mid).0 > 0.0 {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    let (_, x, z) = run(0.5 * (lo + hi));
    (x, z)
}

#[test]
fn large_deflection_cantilever_matches_the_elastica() {
    let (l, r) = (0.05, 0.5e-3);
    let k = nitinol(r);
    // F L² / EI = 3: the tip turns by about 60°.
    let f = 3.0 * k.bending[0] / (l * l);
    let chain = cantilever(
        Rod::straight(l, ConstitutiveModel::Kirchhoff, k),
        Vector3::new(f, 0.0, 0.0),
    );
    let (s, _) = solve(&chain, &SolverOptions::default(), None).unwrap();
    let (x, z) = elastica_tip(l, k.bending[0], f);
    let tip = s.tip().translation;
    assert!(x > 0.3 * l, "deflection is large: {x}");
    let err = ((tip.x - x).powi(2) + (tip.z - z).powi(2)).sqrt();
    eprintln!(
        "elastica: tip ({:.9}, {:.9}) m vs ({x:.9}, {z:.9}) m, difference {err:e} m",
        tip.x, tip.z
    );
    assert!(
        err <= 1e-6 * l,
        "tip error {err:e} m (ours {tip:?}, elastica ({x}, {z}))"
    );
}

#[test]
fn preshaped_arc_without_load_is_the_exact_arc_with_fourth_order_convergence() {
    let (l, kappa) = (0.04, 2.0 / 0.04); // 2 rad over 40 mm.
    let rod = Rod::arc(
        l,
        ConstitutiveModel::Kirchhoff,
        nitinol(0.5e-3),
        Vector3::new(0.0, kappa, 0.0),
    );
    let chain = cantilever(rod, Vector3::zeros());
    let exact = Vector3::new(
        (1.0 - (kappa * l).cos()) / kappa,
        0.0,
        (kappa * l).sin() / kappa,
    );
    let error_with = |max_step: f64| {
        let options = SolverOptions {
            max_step,
            max_turn: 10.0,
            ..SolverOptions::default()
        };
        let (s, _) = solve(&chain, &options, None).unwrap();
        (s.tip().translation - exact).norm()
    };
    // Default options meet the 1e-6·L.
    let s = solve_balanced(&chain, &SolverOptions::default());
    assert!((s.tip().translation - exact).norm() <= 1e-6 * l);
    let errors: Vec<f64> = [4e-3, 2e-3, 1e-3].iter().map(|&h| error_with(h)).collect();
    let orders: Vec<f64> = errors.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
    eprintln!("arc tip errors {errors:?}, observed orders {orders:.2?}");
    for p in orders {
        assert!((p - 4.0).abs() < 0.3, "observed order {p}");
    }
}

#[test]
fn every_solved_shape_is_in_global_equilibrium() {
    let l = 0.06;
    let mut rod = Rod::arc(
        l,
        ConstitutiveModel::Cosserat,
        nitinol(0.6e-3),
        Vector3::new(5.0, 20.0, 3.0),
    );
    rod.curvature.push(CurvaturePiece {
        until: l,
        u: Vector3::new(0.0, -10.0, 0.0),
    });
    rod.curvature[0].until = 0.03;
    rod.mass_per_length = 6450.0 * std::f64::consts::PI * 0.6e-3f64.powi(2);
    rod.point_loads.push(PointLoad {
        s: 0.02,
        wrench: Wrench {
            force: Vector3::new(0.05, -0.02, 0.01),
            moment: Vector3::new(0.0, 1e-3, -2e-4),
        },
    });
    let gravity = Vector3::new(0.0, -9.81, -2.0);
    let chain = Chain {
        base: Pose::from_rpy(0.2, -0.4, 1.0, Vector3::new(0.01, 0.0, -0.02)),
        elements: vec![
            Element::Rod(rod.clone()),
            Element::Rigid(RigidBody {
                offset: Pose::from_rpy(0.1, 0.2, 0.0, Vector3::new(0.0, 0.002, 0.01)),
                mass: 0.004,
                centre_of_mass: Vector3::new(0.0, 0.001, 0.005),
            }),
        ],
        gravity,
        tip_load: Wrench {
            force: Vector3::new(-0.3, 0.1, 0.2),
            moment: Vector3::new(2e-3, 0.0, 1e-3),
        },
    };
    solve_balanced(&chain, &SolverOptions::default());
}

#[test]
fn cosserat_differs_from_kirchhoff_in_proportion_to_the_compliance() {
    let l = 0.05;
    let k = nitinol(0.5e-3);
    let load = Vector3::new(0.5, 0.0, -0.8);
    let tip_of = |model, scale: f64| {
        let mut stiff = k;
        stiff.shear *= scale;
        stiff.axial *= scale;
        let chain = cantilever(
            Rod::arc(l, model, stiff, Vector3::new(0.0, 10.0, 0.0)),
            load,
        );
        solve(&chain, &SolverOptions::default(), None)
            .unwrap()
            .0
            .tip()
            .translation
    };
    let kirchhoff = tip_of(ConstitutiveModel::Kirchhoff, 1.0);
    let d1 = (tip_of(ConstitutiveModel::Cosserat, 1.0) - kirchhoff).norm();
    let d10 = (tip_of(ConstitutiveModel::Cosserat, 10.0) - kirchhoff).norm();
    let d100 = (tip_of(ConstitutiveModel::Cosserat, 100.0) - kirchhoff).norm();
    eprintln!("Cosserat − Kirchhoff: {d1:e}, {d10:e}, {d100:e} m");
    assert!(d1 > 0.0);
    assert!((d1 / d10 - 10.0).abs() < 0.5, "{}", d1 / d10);
    assert!((d10 / d100 - 10.0).abs() < 0.5, "{}", d10 / d100);
}

#[test]
fn warm_start_reaches_the_same_solution_in_fewer_iterations() {
    let k = nitinol(0.5e-3);
    let chain = |f: f64| {
        cantilever(
            Rod::arc(
                0.05,
                ConstitutiveModel::Kirchhoff,
                k,
                Vector3::new(0.0, 15.0, 0.0),
            ),
            Vector3::new(f, 0.2, 0.0),
        )
    };
    let (_, warm) = solve(&chain(1.0), &SolverOptions::default(), None).unwrap();
    let (cold, _) = solve(&chain(1.02), &SolverOptions::default(), None).unwrap();
    let (hot, _) = solve(&chain(1.02), &SolverOptions::default(), Some(&warm)).unwrap();
    assert!((cold.tip().translation - hot.tip().translation).norm() < 1e-12);
    assert!(hot.residual <= SolverOptions::default().tolerance);
    // The warm solve needs no Jacobian at all: chord steps with the previous one.
    assert_eq!(hot.jacobian_evaluations, 0);
    assert!(cold.jacobian_evaluations >= 2);
}

#[test]
fn bad_inputs_and_absurd_loads_are_errors_not_nan() {
    let k = nitinol(0.5e-3);
    let options = SolverOptions::default();
    for bad in [
        Rod::straight(-0.01, ConstitutiveModel::Kirchhoff, k),
        Rod::straight(f64::NAN, ConstitutiveModel::Kirchhoff, k),
        Rod::arc(
            0.05,
            ConstitutiveModel::Kirchhoff,
            k,
            Vector3::new(f64::INFINITY, 0.0, 0.0),
        ),
    ] {
        assert!(matches!(
            solve(&cantilever(bad, Vector3::zeros()), &options, None),
            Err(SimError::InvalidInput(_))
        ));
    }
    let rod = Rod::straight(0.05, ConstitutiveModel::Kirchhoff, k);
    assert!(
        solve(
            &cantilever(rod.clone(), Vector3::new(f64::NAN, 0.0, 0.0)),
            &options,
            None
        )
        .is_err()
    );
    // A lateral load 10⁶ times the elastic scale with a tight iteration budget: an error that
    // carries the last residual, never a NaN pose.
    let tight = SolverOptions {
        max_iterations: 2,
        ..options
    };
    match solve(
        &cantilever(rod.clone(), Vector3::new(1e6, 0.0, 0.0)),
        &tight,
        None,
    ) {
        Err(SimError::NotConverged { residual, .. }) => assert!(!residual.is_nan()),
        other => panic!("expected NotConverged, got {other:?}"),
    }
    // Whatever the outcome with the full budget, nothing is NaN.
    for f in [1e3, 1e6, -1e4] {
        if let Ok((s, _)) = solve(
            &cantilever(rod.clone(), Vector3::new(f, 0.0, f)),
            &options,
            None,
        ) {
            assert!(s.tip().is_finite() && s.base_moment.iter().all(|v| v.is_finite()));
        }
    }
}

#[test]
fn a_point_load_at_the_very_tip_equals_a_tip_load() {
    let k = nitinol(0.5e-3);
    let force = Vector3::new(0.3, -0.1, 0.05);
    let mut with_point = Rod::arc(
        0.05,
        ConstitutiveModel::Kirchhoff,
        k,
        Vector3::new(0.0, 10.0, 0.0),
    );
    with_point.point_loads.push(PointLoad {
        s: 0.05,
        wrench: Wrench {
            force,
            moment: Vector3::zeros(),
        },
    });
    let plain = Rod::arc(
        0.05,
        ConstitutiveModel::Kirchhoff,
        k,
        Vector3::new(0.0, 10.0, 0.0),
    );
    let (a, _) = solve(
        &cantilever(with_point, Vector3::zeros()),
        &SolverOptions::default(),
        None,
    )
    .unwrap();
    let (b, _) = solve(&cantilever(plain, force), &SolverOptions::default(), None).unwrap();
    assert!((a.tip().translation - b.tip().translation).norm() < 1e-12);
    assert!(
        a.residual <= SolverOptions::default().tolerance,
        "{}",
        a.residual
    );
}

#[test]
fn the_loaded_arm_chain_is_in_global_equilibrium() {
    use crate::manipulator::{ArmLoad, ArmParameters, ArmSim, reference_configuration};
    // The arm's own chain (stem compliance, two segments, link, wrist, 120 g), solved with the
    // arm's default (coarse) steps, checked with the quadrature above.
    let mut sim = ArmSim::new(ArmParameters::default()).unwrap();
    let state = sim
        .step(
            &reference_configuration(),
            None,
            0.0,
            &ArmLoad::grams(120.0),
        )
        .unwrap()
        .clone();
    let chain = sim
        .chain_of(&state.actuation, &ArmLoad::grams(120.0))
        .unwrap();
    let (f, m) = equilibrium_error(&chain, &state.solution);
    assert!(
        f <= 1e-9 && m <= 1e-9,
        "arm out of equilibrium by {f:e} N and {m:e} N m"
    );
}
