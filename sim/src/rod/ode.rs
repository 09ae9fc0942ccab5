//! The Cosserat-rod ODE and its RK4 step, on a flat state `y = [p, Q, n, m]` (18 numbers,
//! `Q` row-major), generic over [`Real`] so the same code yields values or exact Jacobians.
//!
//! With arc length `s`, body-frame strains `v`, `u` and world-frame internal force `n` and
//! moment `m` (the wrench the distal part exerts on the proximal part), the rod equations are
//!
//! ```text
//! p_s = R v          R_s = R [u]×          n_s = −f          m_s = −p_s × n − l
//! u = u* + K_bt⁻¹ Rᵀ m        v = e3 (Kirchhoff)  or  v = e3 + K_se⁻¹ Rᵀ n (Cosserat)
//! ```
//! with `f` the weight per unit length and `l = 0`.
//!
//! On a piece of constant intrinsic curvature `u*` the known rotation `E(s) = exp(s [u*]×)`
//! is factored out: `R = Q E`. Then
//!
//! ```text
//! p_s = Q (t + B Qᵀ n)      Q_s = Q [A Qᵀ m]×      t = E e3,  A = E K_bt⁻¹ Eᵀ,  B = E K_se⁻¹ Eᵀ
//! ```
//! so `Q` turns only by the load-induced curvature. Without load `Q` is constant and RK4
//! reduces to Simpson's rule on the exact arc tangent `t(s)`, which allows steps several times
//! longer than integrating `R` itself for the same accuracy. `t`, `A`, `B` at the RK4 nodes
//! depend on `s` only and are precomputed ([`piece_nodes`]).

use super::dual::Real;
use crate::pose_math::{Mat3, mat_mul, mat_mul_diag_transpose, rotation_exp};

/// Offsets of the state blocks.
pub const P: usize = 0;
/// Rotation (`R`, or `Q` inside a piece), row-major.
pub const R: usize = 3;
/// Internal force.
pub const N: usize = 12;
/// Internal moment.
pub const M: usize = 15;

/// The `s`-dependent coefficients at one RK4 node of a piece.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Node {
    /// `t = E e3`, the intrinsic tangent in the piece's start frame.
    pub tangent: [f64; 3],
    /// `A = E K_bt⁻¹ Eᵀ` (1/(N m²)).
    pub bend: Mat3,
    /// `B = E K_se⁻¹ Eᵀ` (1/N), `None` for the Kirchhoff model.
    pub shear: Option<Mat3>,
}

/// The nodes of a piece of `steps` RK4 steps of length `h` (at `s = 0, h/2, h, …`, so
/// `2·steps + 1` of them) and the rotations `E` at the full-step nodes (`steps + 1`).
pub fn piece_nodes(
    u_star: [f64; 3],
    inv_kbt: [f64; 3],
    inv_kse: Option<[f64; 3]>,
    h: f64,
    steps: usize,
) -> (Vec<Node>, Vec<Mat3>) {
    let half = rotation_exp([
        u_star[0] * 0.5 * h,
        u_star[1] * 0.5 * h,
        u_star[2] * 0.5 * h,
    ]);
    let mut e = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let mut nodes = Vec::with_capacity(2 * steps + 1);
    let mut frames = Vec::with_capacity(steps + 1);
    for k in 0..=2 * steps {
        if k > 0 {
            e = mat_mul(&e, &half);
        }
        nodes.push(Node {
            tangent: [e[0][2], e[1][2], e[2][2]],
            bend: mat_mul_diag_transpose(&e, &inv_kbt),
            shear: inv_kse.map(|d| mat_mul_diag_transpose(&e, &d)),
        });
        if k % 2 == 0 {
            frames.push(e);
        }
    }
    (nodes, frames)
}

/// `dy/ds` at `y`, for distributed force `f` (N/m, world) and node coefficients `c`.
#[inline]
pub fn derivative<T: Real>(y: &[T; 18], f: &[f64; 3], c: &Node) -> [T; 18] {
    let q = |i: usize, j: usize| y[R + 3 * i + j];
    let n = [y[N], y[N + 1], y[N + 2]];
    let m = [y[M], y[M + 1], y[M + 2]];
    let qt = |w: &[T; 3], j: usize| q(0, j) * w[0] + q(1, j) * w[1] + q(2, j) * w[2];
    let apply = |a: &Mat3, v: &[T; 3]| {
        [0, 1, 2].map(|i| v[0].scale(a[i][0]) + v[1].scale(a[i][1]) + v[2].scale(a[i][2]))
    };
    let qt_m = [qt(&m, 0), qt(&m, 1), qt(&m, 2)];
    let w = apply(&c.bend, &qt_m);
    // Body-frame (piece-start frame) tangent v̂ = t + B Qᵀ n.
    let mut v = c.tangent.map(T::constant);
    if let Some(b) = &c.shear {
        let qt_n = [qt(&n, 0), qt(&n, 1), qt(&n, 2)];
        let bn = apply(b, &qt_n);
        for i in 0..3 {
            v[i] = v[i] + bn[i];
        }
    }
    let ps = [0, 1, 2].map(|i| q(i, 0) * v[0] + q(i, 1) * v[1] + q(i, 2) * v[2]);
    let mut dy = [T::constant(0.0); 18];
    dy[P] = ps[0];
    dy[P + 1] = ps[1];
    dy[P + 2] = ps[2];
    // Q_s = Q [w]×.
    for i in 0..3 {
        dy[R + 3 * i] = q(i, 1) * w[2] - q(i, 2) * w[1];
        dy[R + 3 * i + 1] = q(i, 2) * w[0] - q(i, 0) * w[2];
        dy[R + 3 * i + 2] = q(i, 0) * w[1] - q(i, 1) * w[0];
    }
    for i in 0..3 {
        dy[N + i] = T::constant(-f[i]);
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

/// One classical fourth-order Runge–Kutta step of length `h` (m) between the nodes
/// `[start, middle, end]`.
#[inline]
pub fn rk4_step<T: Real>(y: &[T; 18], h: f64, f: &[f64; 3], nodes: [&Node; 3]) -> [T; 18] {
    let k1 = derivative(y, f, nodes[0]);
    let k2 = derivative(&axpy(y, 0.5 * h, &k1), f, nodes[1]);
    let k3 = derivative(&axpy(y, 0.5 * h, &k2), f, nodes[1]);
    let k4 = derivative(&axpy(y, h, &k3), f, nodes[2]);
    let mut out = *y;
    for i in 0..18 {
        out[i] = y[i] + (k1[i] + (k2[i] + k3[i]).scale(2.0) + k4[i]).scale(h / 6.0);
    }
    out
}

/// The rotation block of `y` right-multiplied by the constant `e`: `R = Q E`.
#[inline]
pub fn rotate_block<T: Real>(y: &mut [T; 18], e: &Mat3) {
    let q: [T; 9] = std::array::from_fn(|k| y[R + k]);
    for i in 0..3 {
        for j in 0..3 {
            y[R + 3 * i + j] =
                q[3 * i].scale(e[0][j]) + q[3 * i + 1].scale(e[1][j]) + q[3 * i + 2].scale(e[2][j]);
        }
    }
}
