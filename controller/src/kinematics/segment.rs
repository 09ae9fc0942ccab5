//! One constant-curvature segment: its end pose and the derivatives of that pose, exact
//! through the straight configuration.
//!
//! A segment of length `L` bends by angle θ in the plane at angle δ from `x_tb` (about
//! `z_tb`). Its end ring sits at
//! `tb_p_te = L [cos δ · (1 − cos θ)/θ, sin δ · (1 − cos θ)/θ, sin θ/θ]`
//! and is rotated by `tb_R_te = Rz(δ) Ry(θ) Rz(−δ) = exp(θ [n]×)` with `n = (−sin δ, cos δ, 0)`:
//! the end ring's x axis keeps pointing at the first backbone (no torsion). Negative θ bends
//! towards δ + π. At θ → 0 the functions `(1 − cos θ)/θ` and `sin θ/θ` and their derivatives
//! are evaluated without division by zero (products of `sinc` or series), so the Jacobian is
//! smooth there; only the δ column vanishes, because δ is undefined for a straight segment.

use ctwin_geometry::pose::Pose;
use ctwin_geometry::pose::so3::sinc;
use nalgebra::{Rotation3, Unit, Vector3};

/// `(1 − cos θ)/θ = 2 sin²(θ/2)/θ = (θ/2) sinc²(θ/2)`.
pub fn f1(theta: f64) -> f64 {
    let s = sinc(0.5 * theta);
    0.5 * theta * s * s
}

/// `d/dθ (1 − cos θ)/θ = sin θ/θ − (1 − cos θ)/θ² = sinc θ − ½ sinc²(θ/2)`.
pub fn f1_prime(theta: f64) -> f64 {
    let s = sinc(0.5 * theta);
    sinc(theta) - 0.5 * s * s
}

/// `sin θ / θ`.
pub fn f2(theta: f64) -> f64 {
    sinc(theta)
}

/// `d/dθ (sin θ/θ) = (θ cos θ − sin θ)/θ²`, by its Taylor series below |θ| = 0.1 where the
/// closed form cancels.
pub fn f2_prime(theta: f64) -> f64 {
    if theta.abs() < 0.1 {
        // Σ_{k≥1} (−1)^k 2k θ^(2k−1) / (2k+1)!
        let t2 = theta * theta;
        let mut term = -theta / 3.0; // k = 1
        let mut sum = term;
        for k in 2..=7 {
            let kf = k as f64;
            // term_k / term_{k−1} = −θ² · k / (k − 1) / ((2k)(2k+1))
            term *= -t2 * kf / (kf - 1.0) / ((2.0 * kf) * (2.0 * kf + 1.0));
            sum += term;
        }
        sum
    } else {
        (theta * theta.cos() - theta.sin()) / (theta * theta)
    }
}

/// The bending axis `n = (−sin δ, cos δ, 0)` in the segment's base frame.
pub fn bending_axis(delta: f64) -> Vector3<f64> {
    Vector3::new(-delta.sin(), delta.cos(), 0.0)
}

/// `tb_T_te` of a segment of length `length` (m) bent by `theta` in direction `delta` (rad).
pub fn segment_pose(length: f64, theta: f64, delta: f64) -> Pose {
    let (s, c) = delta.sin_cos();
    let a = f1(theta);
    let p = Vector3::new(c * a, s * a, f2(theta)) * length;
    let r = Rotation3::from_axis_angle(&Unit::new_unchecked(bending_axis(delta)), theta);
    Pose::new(r, p)
}

/// Derivatives of a segment's end pose, expressed in the segment's base frame `{tb}`.
#[derive(Clone, Copy, Debug)]
pub struct SegmentDerivatives {
    /// `∂ tb_p_te / ∂θ` (m/rad).
    pub dp_dtheta: Vector3<f64>,
    /// `∂ tb_p_te / ∂δ` (m/rad).
    pub dp_ddelta: Vector3<f64>,
    /// Angular velocity of `{te}` per unit θ̇: `(∂R/∂θ) Rᵀ = [n]×`.
    pub omega_theta: Vector3<f64>,
    /// Angular velocity of `{te}` per unit δ̇: `(∂R/∂δ) Rᵀ = [e3 − R e3]×`.
    pub omega_delta: Vector3<f64>,
}

/// The derivatives of [`segment_pose`] with respect to θ and δ.
pub fn segment_derivatives(length: f64, theta: f64, delta: f64) -> SegmentDerivatives {
    let (s, c) = delta.sin_cos();
    let st = theta.sin();
    let a = f1(theta);
    let da = f1_prime(theta);
    SegmentDerivatives {
        dp_dtheta: Vector3::new(c * da, s * da, f2_prime(theta)) * length,
        dp_ddelta: Vector3::new(-s * a, c * a, 0.0) * length,
        omega_theta: bending_axis(delta),
        // e3 − R e3, with R e3 = (cos δ sin θ, sin δ sin θ, cos θ); 1 − cos θ = θ f1(θ).
        omega_delta: Vector3::new(-c * st, -s * st, theta * a),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn helper_functions_match_closed_forms_and_limits() {
        for &t in &[0.3f64, -0.7, 1.2, 2.0, -2.09] {
            assert!((f1(t) - (1.0 - t.cos()) / t).abs() < 1e-15);
            assert!((f2(t) - t.sin() / t).abs() < 1e-15);
            let h = 1e-6;
            assert!((f1_prime(t) - (f1(t + h) - f1(t - h)) / (2.0 * h)).abs() < 1e-9);
            assert!((f2_prime(t) - (f2(t + h) - f2(t - h)) / (2.0 * h)).abs() < 1e-9);
        }
        // Limits at zero and continuity across the series threshold.
        assert_eq!(f1(0.0), 0.0);
        assert_eq!(f2(0.0), 1.0);
        assert_eq!(f1_prime(0.0), 0.5);
        assert_eq!(f2_prime(0.0), 0.0);
        // Reference values from 40-digit arithmetic (mpmath) on both sides of the switch.
        assert!((f2_prime(0.1) - -0.033_300_011_902_557_57).abs() < 2e-15);
        let series_side: f64 = 0.099_999_999_999;
        let closed_form =
            (series_side * series_side.cos() - series_side.sin()) / (series_side * series_side);
        assert!((f2_prime(series_side) - closed_form).abs() < 1e-14);
        assert!((f2_prime(1e-3) - -3.333_333_000_000_012e-4).abs() < 1e-19);
    }

    #[test]
    fn closed_form_arc_of_a_quarter_circle() {
        // θ = 90° in the x-z plane: the end is at (L·2/π, 0, L·2/π) pointing along +x.
        let l = 0.04;
        let pose = segment_pose(l, PI / 2.0, 0.0);
        let r = l / (PI / 2.0);
        assert!((pose.translation - Vector3::new(r, 0.0, r)).norm() < 1e-15);
        assert!((pose.rotation * Vector3::z() - Vector3::x()).norm() < 1e-15);
        // Bending towards +y (δ = 90°).
        let pose = segment_pose(l, PI / 2.0, PI / 2.0);
        assert!((pose.translation - Vector3::new(0.0, r, r)).norm() < 1e-15);
        assert!((pose.rotation * Vector3::z() - Vector3::y()).norm() < 1e-15);
        // Negative θ bends the other way.
        let pose = segment_pose(l, -PI / 2.0, 0.0);
        assert!((pose.translation - Vector3::new(-r, 0.0, r)).norm() < 1e-15);
    }

    #[test]
    fn omega_delta_matches_definition() {
        for &(t, d) in &[(0.4, 0.3), (1.9, -2.0), (1e-8, 1.0)] {
            let der = segment_derivatives(0.03, t, d);
            let r = segment_pose(0.03, t, d).rotation;
            let expected = Vector3::z() - r * Vector3::z();
            assert!((der.omega_delta - expected).norm() < 1e-15);
        }
    }
}
