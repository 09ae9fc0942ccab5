//! The Cosserat-rod ODE and its RK4 step, on a flat state `y = [p, R, n, m]` (18 numbers,
//! `R` row-major), generic over [`Real`] so the same code yields values or exact Jacobians.
//!
//! With arc length `s`, body-frame strains `v`, `u` and world-frame internal force `n` and
//! moment `m` (the wrench the distal part exerts on the proximal part):
//!
//! ```text
//! p_s = R v          R_s = R [u]×          n_s = −f          m_s = −p_s × n − l
//! u = u* + K_bt⁻¹ Rᵀ m        v = e3 (Kirchhoff)  or  v = e3 + K_se⁻¹ Rᵀ n (Cosserat)
//! ```
//! `f` is the distributed force per unit length (weight), `l = 0` (no distributed moments).

use super::dual::Real;

/// Offsets of the state blocks.
pub const P: usize = 0;
/// Rotation, row-major.
pub const R: usize = 3;
/// Internal force.
pub const N: usize = 12;
/// Internal moment.
pub const M: usize = 15;

/// Constant coefficients of the ODE on one piece of rod.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Coefficients {
    /// `K_bt⁻¹` diagonal (1/(N m²)).
    pub inv_kbt: [f64; 3],
    /// `K_se⁻¹` diagonal (1/N); zeros for the Kirchhoff model.
    pub inv_kse: [f64; 3],
    /// Intrinsic curvature `u*` in the body frame (1/m).
    pub u_star: [f64; 3],
    /// Distributed force per unit length in the world frame (N/m).
    pub f: [f64; 3],
}

/// `dy/ds` for the state `y`.
#[inline]
pub fn derivative<T: Real>(y: &[T; 18], c: &Coefficients) -> [T; 18] {
    let r = |i: usize, j: usize| y[R + 3 * i + j];
    let n = [y[N], y[N + 1], y[N + 2]];
    let m = [y[M], y[M + 1], y[M + 2]];
    // Body-frame moment and force: Rᵀ m, Rᵀ n.
    let rt = |w: &[T; 3], j: usize| r(0, j) * w[0] + r(1, j) * w[1] + r(2, j) * w[2];
    let u = [
        rt(&m, 0).scale(c.inv_kbt[0]) + T::constant(c.u_star[0]),
        rt(&m, 1).scale(c.inv_kbt[1]) + T::constant(c.u_star[1]),
        rt(&m, 2).scale(c.inv_kbt[2]) + T::constant(c.u_star[2]),
    ];
    let mut dy = [T::constant(0.0); 18];
    // p_s = R v.
    let ps = if c.inv_kse == [0.0; 3] {
        [r(0, 2), r(1, 2), r(2, 2)]
    } else {
        let v = [
            rt(&n, 0).scale(c.inv_kse[0]),
            rt(&n, 1).scale(c.inv_kse[1]),
            rt(&n, 2).scale(c.inv_kse[2]) + T::constant(1.0),
        ];
        [0, 1, 2].map(|i| r(i, 0) * v[0] + r(i, 1) * v[1] + r(i, 2) * v[2])
    };
    dy[P] = ps[0];
    dy[P + 1] = ps[1];
    dy[P + 2] = ps[2];
    // R_s = R [u]×.
    for i in 0..3 {
        dy[R + 3 * i] = r(i, 1) * u[2] - r(i, 2) * u[1];
        dy[R + 3 * i + 1] = r(i, 2) * u[0] - r(i, 0) * u[2];
        dy[R + 3 * i + 2] = r(i, 0) * u[1] - r(i, 1) * u[0];
    }
    // n_s = −f.
    for i in 0..3 {
        dy[N + i] = T::constant(-c.f[i]);
    }
    // m_s = −p_s × n.
    dy[M] = n[1] * ps[2] - n[2] * ps[1];
    dy[M + 1] = n[2] * ps[0] - n[0] * ps[2];
    dy[M + 2] = n[0] * ps[1] - n[1] * ps[0];
    dy
}

#[inline]
fn axpy<T: Real>(y: &[T; 18], h: f64, k: &[T; 18]) -> [T; 18] {
    let mut out = *y;
    for i in 0..18 {
        out[i] = y[i] + k[i].scale(h);
    }
    out
}

/// One classical fourth-order Runge–Kutta step of length `h` (m).
#[inline]
pub fn rk4_step<T: Real>(y: &[T; 18], h: f64, c: &Coefficients) -> [T; 18] {
    let k1 = derivative(y, c);
    let k2 = derivative(&axpy(y, 0.5 * h, &k1), c);
    let k3 = derivative(&axpy(y, 0.5 * h, &k2), c);
    let k4 = derivative(&axpy(y, h, &k3), c);
    let mut out = *y;
    for i in 0..18 {
        out[i] = y[i] + (k1[i] + (k2[i] + k3[i]).scale(2.0) + k4[i]).scale(h / 6.0);
    }
    out
}
