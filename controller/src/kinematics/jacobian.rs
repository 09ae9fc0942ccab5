use super::segment::{segment_derivatives, segment_pose};
use super::{Configuration, ManipulatorGeometry};
use ctwin_geometry::pose::Pose;
use nalgebra::{Matrix6, Vector3};

/// The analytic 6×6 Jacobian `J` of eq. (5): `[v; ω] = J ψ̇`, with `v` the velocity of the
/// tip origin and `ω` the angular velocity of `{tip}`, both in `{tc}` (m/s, rad/s); columns
/// in the order of `ψ = [φ, d, θ1, δ1, θ2, δ2]`.
///
/// For a factor `F(q)` between the frames `a` (its base) and `e` (its end) of the chain,
/// `ω = tc_R_a ω_F` and `v = tc_R_a ∂p_F/∂q + ω × (p_tip − p_e)`, with `ω_F` and `∂p_F/∂q`
/// from [`segment_derivatives`]. No finite differences, no division by θ.
pub fn jacobian(geometry: &ManipulatorGeometry, q: &Configuration) -> Matrix6<f64> {
    // Recompute the chain here rather than call forward_kinematics so the intermediate
    // rotations are shared with the derivative terms.
    let tc_t_1b = Pose::rotation_z(q.phi()) * Pose::translation_z(q.feed());
    let b1_t_1e = segment_pose(geometry.segment1_length, q.theta1(), q.delta1());
    let tc_t_1e = tc_t_1b * b1_t_1e;
    let tc_t_2b = tc_t_1e * Pose::translation_z(geometry.rigid_link_length);
    let b2_t_2e = segment_pose(geometry.segment2_length, q.theta2(), q.delta2());
    let tc_t_2e = tc_t_2b * b2_t_2e;
    let p_tip = (tc_t_2e * Pose::translation_z(geometry.tip_offset)).translation;

    let mut j = Matrix6::zeros();
    let mut set = |col: usize, v: Vector3<f64>, w: Vector3<f64>| {
        j.fixed_view_mut::<3, 1>(0, col).copy_from(&v);
        j.fixed_view_mut::<3, 1>(3, col).copy_from(&w);
    };
    // φ: rotation about z_tc through the trocar origin.
    let z = Vector3::z();
    set(0, z.cross(&p_tip), z);
    // d: translation along z_tc.
    set(1, z, Vector3::zeros());

    let segments = [
        (
            tc_t_1b,
            tc_t_1e,
            geometry.segment1_length,
            q.theta1(),
            q.delta1(),
            2,
        ),
        (
            tc_t_2b,
            tc_t_2e,
            geometry.segment2_length,
            q.theta2(),
            q.delta2(),
            4,
        ),
    ];
    for (tc_t_base, tc_t_end, length, theta, delta, col) in segments {
        let der = segment_derivatives(length, theta, delta);
        let r = tc_t_base.rotation;
        let lever = p_tip - tc_t_end.translation;
        let w_theta = r * der.omega_theta;
        set(col, r * der.dp_dtheta + w_theta.cross(&lever), w_theta);
        let w_delta = r * der.omega_delta;
        set(col + 1, r * der.dp_ddelta + w_delta.cross(&lever), w_delta);
    }
    j
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::forward_kinematics;
    use ctwin_geometry::pose::angle_error;
    use nalgebra::Vector6;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn central_difference(g: &ManipulatorGeometry, q: &Configuration, h: f64) -> Matrix6<f64> {
        let mut j = Matrix6::zeros();
        for c in 0..6 {
            let mut e = Vector6::zeros();
            e[c] = h;
            let plus =
                forward_kinematics(g, &Configuration::from_vector(q.as_vector() + e)).tc_t_tip;
            let minus =
                forward_kinematics(g, &Configuration::from_vector(q.as_vector() - e)).tc_t_tip;
            let v = (plus.translation - minus.translation) / (2.0 * h);
            let w = angle_error(&plus.rotation, &minus.rotation) / (2.0 * h);
            j.fixed_view_mut::<3, 1>(0, c).copy_from(&v);
            j.fixed_view_mut::<3, 1>(3, c).copy_from(&w);
        }
        j
    }

    /// Seeded random configurations across the joint space, a third of them with both
    /// segments within 1e-6 rad of straight.
    fn random_configurations(n: usize, seed: u64) -> Vec<Configuration> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let g = ManipulatorGeometry::default();
        let t = g.limits.theta_max;
        (0..n)
            .map(|i| {
                let mut theta = || match i % 3 {
                    0 => rng.random_range(-1e-6..1e-6),
                    _ => rng.random_range(-t..t),
                };
                let (t1, t2) = (theta(), theta());
                Configuration::new(
                    rng.random_range(-3.0..3.0),
                    rng.random_range(0.0..0.1),
                    t1,
                    rng.random_range(-3.2..3.2),
                    t2,
                    rng.random_range(-3.2..3.2),
                )
            })
            .collect()
    }

    #[test]
    fn analytic_jacobian_matches_central_differences() {
        let g = ManipulatorGeometry::default();
        let configs = random_configurations(1200, 7);
        let mut worst: f64 = 0.0;
        for q in &configs {
            let j = jacobian(&g, q);
            let fd = central_difference(&g, q, 1e-6);
            let rel = (j - fd).norm() / j.norm();
            worst = worst.max(rel);
            assert!(rel <= 1e-6, "relative error {rel:e} at {q:?}");
            assert!(j.iter().all(|v| v.is_finite()));
        }
        eprintln!(
            "worst relative Jacobian error over {}: {worst:e}",
            configs.len()
        );
    }

    #[test]
    fn jacobian_is_continuous_through_the_straight_configuration() {
        let g = ManipulatorGeometry::default();
        let at = |t: f64| jacobian(&g, &Configuration::new(0.2, 0.03, t, 0.7, -t, 1.9));
        let j0 = at(0.0);
        for t in [1e-12, 1e-9, 1e-6] {
            assert!((at(t) - j0).norm() <= 10.0 * t + 1e-15);
        }
        // At θ = 0 the δ columns vanish: δ is undefined for a straight segment.
        assert!(j0.column(3).norm() < 1e-18 && j0.column(5).norm() < 1e-18);
    }
}
