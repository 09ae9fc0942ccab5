//! Small fixed-size matrix helpers for the rod kernel's precomputation (row-major `[[f64; 3]; 3]`).

/// A 3×3 matrix, row-major.
pub type Mat3 = [[f64; 3]; 3];

/// `a b`.
pub fn mat_mul(a: &Mat3, b: &Mat3) -> Mat3 {
    std::array::from_fn(|i| {
        std::array::from_fn(|j| a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j])
    })
}

/// `e diag(d) eᵀ`.
pub fn mat_mul_diag_transpose(e: &Mat3, d: &[f64; 3]) -> Mat3 {
    std::array::from_fn(|i| {
        std::array::from_fn(|j| {
            e[i][0] * d[0] * e[j][0] + e[i][1] * d[1] * e[j][1] + e[i][2] * d[2] * e[j][2]
        })
    })
}

/// `exp([w]×)` by Rodrigues' formula, exact through |w| = 0.
pub fn rotation_exp(w: [f64; 3]) -> Mat3 {
    let r = ctwin_geometry::pose::exp_so3(&nalgebra::Vector3::from(w));
    let m = r.matrix();
    std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)]))
}
