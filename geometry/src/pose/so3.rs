//! The exponential and logarithm of SO(3), and the angle-error vector `dθ` of eq. (8).
//!
//! All three are written to stay exact near the two places where textbook formulas lose
//! precision: angles near 0 (where `sin θ / θ` divides zero by zero) and angles near π (where
//! the skew part of `R` vanishes and the axis must come from its symmetric part).

use nalgebra::{Matrix3, Rotation3, Vector3};

/// The skew-symmetric matrix `[w]×`, so that `[w]× v = w × v`.
pub fn hat(w: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -w.z, w.y, w.z, 0.0, -w.x, -w.y, w.x, 0.0)
}

/// The vector `w` of a skew-symmetric matrix `[w]×` (the skew part of any matrix).
pub fn vee(m: &Matrix3<f64>) -> Vector3<f64> {
    0.5 * Vector3::new(
        m[(2, 1)] - m[(1, 2)],
        m[(0, 2)] - m[(2, 0)],
        m[(1, 0)] - m[(0, 1)],
    )
}

/// `sin θ / θ`, exact through θ = 0.
pub fn sinc(theta: f64) -> f64 {
    if theta.abs() < 1e-4 {
        let t2 = theta * theta;
        1.0 - t2 / 6.0 * (1.0 - t2 / 20.0)
    } else {
        theta.sin() / theta
    }
}

/// `(1 − cos θ) / θ²`, exact through θ = 0 (written as `2 sin²(θ/2) / θ²` to avoid cancellation).
pub fn one_minus_cos_over_sq(theta: f64) -> f64 {
    let half = sinc(0.5 * theta);
    0.5 * half * half
}

/// The exponential map `exp([w]×)`: the rotation by angle `|w|` (rad) about `w / |w|`.
pub fn exp_so3(w: &Vector3<f64>) -> Rotation3<f64> {
    let theta = w.norm();
    let k = hat(w);
    let m = Matrix3::identity() + sinc(theta) * k + one_minus_cos_over_sq(theta) * k * k;
    Rotation3::from_matrix_unchecked(m)
}

/// The logarithm of SO(3): the rotation vector `w` (axis × angle, angle in [0, π]) with
/// `exp_so3(w) = r`. At exactly π either axis sign is a valid answer; the one returned is the
/// one whose sign agrees with the (tiny) skew part of `r`.
pub fn log_so3(r: &Rotation3<f64>) -> Vector3<f64> {
    let m = r.matrix();
    let sin_axis = vee(m); // sin θ · axis
    let sin_theta = sin_axis.norm();
    let cos_theta = ((m.trace() - 1.0) * 0.5).clamp(-1.0, 1.0);
    let theta = sin_theta.atan2(cos_theta);
    if cos_theta > 0.0 {
        // θ < π/2: the skew part is well conditioned.
        return sin_axis / sinc(theta);
    }
    // θ ≥ π/2: read the axis from the symmetric part, (1 − cos θ) a aᵀ = sym(R) − cos θ I.
    let s = 0.5 * (m + m.transpose()) - Matrix3::identity() * cos_theta;
    let one_minus_cos = 1.0 - cos_theta;
    let (mut best, mut best_val) = (0, s[(0, 0)]);
    for i in 1..3 {
        if s[(i, i)] > best_val {
            best = i;
            best_val = s[(i, i)];
        }
    }
    let mut axis = s.column(best).into_owned() / (best_val * one_minus_cos).sqrt();
    axis /= axis.norm();
    if axis.dot(&sin_axis) < 0.0 {
        axis = -axis;
    }
    axis * theta
}

/// The angle-error vector of eq. (8): `dθ(R1, R2)`, the axis times the angle of `R1 R2ᵀ`.
///
/// It is the rotation, expressed in the frame both rotations are given in, that takes `R2` to
/// `R1`: `R1 = exp([dθ]×) R2`. Hence `dθ(R2, R1) = −dθ(R1, R2)` (up to the sign freedom at π).
pub fn angle_error(r1: &Rotation3<f64>, r2: &Rotation3<f64>) -> Vector3<f64> {
    log_so3(&(r1 * r2.inverse()))
}

/// How far pose `a` is from pose `b`: distance between origins (m), rotation angle (rad).
pub fn pose_gap(a: &crate::Pose, b: &crate::Pose) -> (f64, f64) {
    (
        (a.translation - b.translation).norm(),
        angle_error(&a.rotation, &b.rotation).norm(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::PI;

    fn axis_strategy() -> impl Strategy<Value = Vector3<f64>> {
        prop::array::uniform3(-1.0f64..1.0)
            .prop_filter("non-degenerate axis", |a| Vector3::from(*a).norm() > 1e-3)
            .prop_map(|a| Vector3::from(a).normalize())
    }

    fn rotation_close(a: &Rotation3<f64>, b: &Rotation3<f64>) -> f64 {
        (a.matrix() - b.matrix()).abs().max()
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 2000, rng_seed: proptest::test_runner::RngSeed::Fixed(3), ..ProptestConfig::default() })]

        #[test]
        fn log_inverts_exp_below_pi(axis in axis_strategy(), angle in 0.0f64..(PI - 1e-6)) {
            let w = axis * angle;
            let back = log_so3(&exp_so3(&w));
            prop_assert!((back - w).norm() <= 1e-12 * (1.0 + angle), "w {w:?} back {back:?}");
        }

        #[test]
        fn log_inverts_exp_for_tiny_angles(axis in axis_strategy(), exponent in -15.0f64..-3.0) {
            let w = axis * 10f64.powf(exponent);
            let back = log_so3(&exp_so3(&w));
            prop_assert!((back - w).norm() <= 1e-15 * w.norm().max(1e-300) + 1e-300, "w {w:?} back {back:?}");
        }

        #[test]
        fn log_near_pi_is_finite_and_exact(axis in axis_strategy(), gap in 0.0f64..1e-4) {
            let w = axis * (PI - gap);
            let r = exp_so3(&w);
            let back = log_so3(&r);
            prop_assert!(back.iter().all(|x| x.is_finite()));
            prop_assert!((back.norm() - (PI - gap)).abs() < 1e-10);
            // The recovered rotation is the same rotation (the axis sign is free only at π).
            prop_assert!(rotation_close(&exp_so3(&back), &r) < 1e-12);
        }

        #[test]
        fn exp_is_a_rotation(w in prop::array::uniform3(-10.0f64..10.0)) {
            let r = exp_so3(&Vector3::from(w));
            let m = r.matrix();
            prop_assert!((m * m.transpose() - Matrix3::identity()).abs().max() < 1e-14);
            prop_assert!((m.determinant() - 1.0).abs() < 1e-14);
        }

        #[test]
        fn exp_matches_nalgebra(w in prop::array::uniform3(-3.0f64..3.0)) {
            let w = Vector3::from(w);
            let ours = exp_so3(&w);
            let theirs = Rotation3::new(w);
            prop_assert!(rotation_close(&ours, &theirs) < 1e-14);
        }

        #[test]
        fn angle_error_is_antisymmetric(a in axis_strategy(), b in axis_strategy(), ta in 0.0f64..3.0, tb in 0.0f64..3.0) {
            let r1 = exp_so3(&(a * ta));
            let r2 = exp_so3(&(b * tb));
            let d12 = angle_error(&r1, &r2);
            let d21 = angle_error(&r2, &r1);
            if d12.norm() < PI - 1e-6 {
                prop_assert!((d12 + d21).norm() < 1e-12, "{d12:?} {d21:?}");
            } else {
                // At π both signs are the same rotation.
                prop_assert!((d12.norm() - d21.norm()).abs() < 1e-9);
            }
            // R1 = exp(dθ) R2.
            prop_assert!(rotation_close(&(exp_so3(&d12) * r2), &r1) < 1e-12);
        }
    }

    #[test]
    fn angle_error_of_known_rotations() {
        let rx = |a: f64| Rotation3::from_axis_angle(&Vector3::x_axis(), a);
        let rz = |a: f64| Rotation3::from_axis_angle(&Vector3::z_axis(), a);
        // rot_x(π/4) against identity: (π/4, 0, 0), the paper's cube-path orientation change.
        let d = angle_error(&rx(PI / 4.0), &Rotation3::identity());
        assert!((d - Vector3::new(PI / 4.0, 0.0, 0.0)).norm() < 1e-15);
        // Same rotation: zero, not NaN.
        let d = angle_error(&rz(0.3), &rz(0.3));
        assert!(d.norm() < 1e-15 && d.iter().all(|x| x.is_finite()));
        // Angles differing by 1e-9 rad.
        let d = angle_error(&rz(0.3 + 1e-9), &rz(0.3));
        // Rounding of the matrix product bounds the accuracy at ~1e-16 absolute.
        assert!((d - Vector3::new(0.0, 0.0, 1e-9)).norm() < 1e-15);
        // Exactly π about z: magnitude π along ±z.
        let d = angle_error(&rz(PI), &Rotation3::identity());
        assert!((d.norm() - PI).abs() < 1e-12);
        assert!(d.x.abs() < 1e-12 && d.y.abs() < 1e-12);
        // π − 1e-9 about x: the sign is well defined and positive.
        let d = angle_error(&rx(PI - 1e-9), &Rotation3::identity());
        assert!((d - Vector3::new(PI - 1e-9, 0.0, 0.0)).norm() < 1e-9);
        // dθ composes: rot_z(0.5) vs rot_z(0.2) = 0.3 about z.
        let d = angle_error(&rz(0.5), &rz(0.2));
        assert!((d - Vector3::new(0.0, 0.0, 0.3)).norm() < 1e-15);
    }

    #[test]
    fn identity_log_is_zero() {
        let w = log_so3(&Rotation3::identity());
        assert_eq!(w, Vector3::zeros());
    }
}
