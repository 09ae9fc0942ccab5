//! IPPE: infinitesimal plane-based pose estimation (Collins & Bartoli, IJCV 2014). From points
//! on the plane z = 0 of a frame and their normalised (undistorted) image coordinates, the two
//! poses that explain the homography's first-order behaviour at the points' centroid. Both are
//! returned, best first; a later stage disambiguates.

use ctwin_geometry::Pose;
use nalgebra::{DMatrix, Matrix2, Matrix3, Rotation3, SymmetricEigen, Vector2, Vector3};

pub use crate::error::IppeError;

/// Homography `H` (3×3, up to scale) with `[u v 1]ᵀ ~ H [x y 1]ᵀ`, by the normalised DLT.
fn homography(plane: &[Vector2<f64>], image: &[Vector2<f64>]) -> Option<Matrix3<f64>> {
    let normaliser = |pts: &[Vector2<f64>]| {
        let n = pts.len() as f64;
        let mean = pts.iter().sum::<Vector2<f64>>() / n;
        let spread = pts.iter().map(|p| (p - mean).norm()).sum::<f64>() / n;
        if spread <= 0.0 || !spread.is_finite() {
            return None;
        }
        let s = std::f64::consts::SQRT_2 / spread;
        Some(Matrix3::new(
            s,
            0.0,
            -s * mean.x,
            0.0,
            s,
            -s * mean.y,
            0.0,
            0.0,
            1.0,
        ))
    };
    let tp = normaliser(plane)?;
    let ti = normaliser(image)?;
    let mut a = DMatrix::<f64>::zeros(2 * plane.len(), 9);
    for (k, (p, q)) in plane.iter().zip(image).enumerate() {
        let p = tp * Vector3::new(p.x, p.y, 1.0);
        let q = ti * Vector3::new(q.x, q.y, 1.0);
        let (x, y) = (p.x, p.y);
        let (u, v) = (q.x, q.y);
        let r0 = [x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y, -u];
        let r1 = [0.0, 0.0, 0.0, x, y, 1.0, -v * x, -v * y, -v];
        for j in 0..9 {
            a[(2 * k, j)] = r0[j];
            a[(2 * k + 1, j)] = r1[j];
        }
    }
    let ata = a.transpose() * &a;
    let eig = SymmetricEigen::new(ata);
    let (mut best, mut best_value) = (0, f64::INFINITY);
    for (i, &v) in eig.eigenvalues.iter().enumerate() {
        if v < best_value {
            best_value = v;
            best = i;
        }
    }
    let h = eig.eigenvectors.column(best);
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    let h = ti.try_inverse()? * hn * tp;
    h.iter().all(|v| v.is_finite()).then_some(h)
}

/// The two IPPE poses `lens_T_plane` (plane points at `(x, y, 0)`), the one with the lower
/// reprojection error first.
pub fn ippe(plane: &[Vector2<f64>], image: &[Vector2<f64>]) -> Result<[Pose; 2], IppeError> {
    if plane.len() < 4 || plane.len() != image.len() {
        return Err(IppeError::TooFewPoints(plane.len().min(image.len())));
    }
    if !plane
        .iter()
        .chain(image)
        .all(|p| p.x.is_finite() && p.y.is_finite())
    {
        return Err(IppeError::Degenerate);
    }
    // Centre the plane points; IPPE works at the centroid.
    let centroid = plane.iter().sum::<Vector2<f64>>() / plane.len() as f64;
    let centred: Vec<_> = plane.iter().map(|p| p - centroid).collect();
    let mut poses = Vec::with_capacity(2);
    for rot in candidate_rotations(&centred, image)? {
        let pose = with_translation(rot, &centred, image, &centroid)?;
        if pose.is_finite() {
            poses.push((reprojection_error(&pose, plane, image), pose));
        }
    }
    if poses.len() < 2 {
        return Err(IppeError::Degenerate);
    }
    poses.sort_by(|a, b| a.0.total_cmp(&b.0));
    Ok([poses[0].1, poses[1].1])
}

/// The two rotations IPPE allows: from the homography's Jacobian at the centroid, turned onto
/// the ray through the centroid's image (`R_v`), the plane's normal tilted either way.
fn candidate_rotations(
    centred: &[Vector2<f64>],
    image: &[Vector2<f64>],
) -> Result<[Rotation3<f64>; 2], IppeError> {
    let mut h = homography(centred, image).ok_or(IppeError::Degenerate)?;
    if h[(2, 2)].abs() < 1e-15 {
        return Err(IppeError::Degenerate);
    }
    h /= h[(2, 2)];
    let (p, q) = (h[(0, 2)], h[(1, 2)]);
    let j = Matrix2::new(
        h[(0, 0)] - h[(2, 0)] * p,
        h[(0, 1)] - h[(2, 1)] * p,
        h[(1, 0)] - h[(2, 0)] * q,
        h[(1, 1)] - h[(2, 1)] * q,
    );
    // R_v turns the optical axis onto the ray through the centroid's image.
    let ray = Vector3::new(p, q, 1.0).normalize();
    let rv = Rotation3::rotation_between(&Vector3::z(), &ray).unwrap_or(Rotation3::identity());
    let rvm = rv.matrix();
    let b = Matrix2::new(
        rvm[(0, 0)] - p * rvm[(2, 0)],
        rvm[(0, 1)] - p * rvm[(2, 1)],
        rvm[(1, 0)] - q * rvm[(2, 0)],
        rvm[(1, 1)] - q * rvm[(2, 1)],
    );
    let a = b.try_inverse().ok_or(IppeError::Degenerate)? * j;
    // γ: the largest singular value of A.
    let ata = a.transpose() * a;
    let (t0, t1, t01) = (ata[(0, 0)], ata[(1, 1)], ata[(0, 1)]);
    let gamma = (0.5 * (t0 + t1 + ((t0 - t1).powi(2) + 4.0 * t01 * t01).sqrt())).sqrt();
    if !(gamma > 0.0 && gamma.is_finite()) {
        return Err(IppeError::Degenerate);
    }
    let r = a / gamma;
    let b0 = (1.0 - r[(0, 0)].powi(2) - r[(1, 0)].powi(2))
        .max(0.0)
        .sqrt();
    let mut b1 = (1.0 - r[(0, 1)].powi(2) - r[(1, 1)].powi(2))
        .max(0.0)
        .sqrt();
    if r[(0, 0)] * r[(0, 1)] + r[(1, 0)] * r[(1, 1)] > 0.0 {
        b1 = -b1;
    }
    Ok([1.0, -1.0].map(|sign| {
        let c1 = Vector3::new(r[(0, 0)], r[(1, 0)], sign * b0);
        let c2 = Vector3::new(r[(0, 1)], r[(1, 1)], sign * b1);
        let c3 = c1.cross(&c2);
        let local = Matrix3::from_columns(&[c1, c2, c3]);
        Rotation3::from_matrix(&(rvm * local))
    }))
}

/// The pose with rotation `rot` whose translation fits the centred points to the image by
/// linear least squares (`x (r₃·P + t_z) = r₁·P + t_x` …), in front of the lens, with the
/// centring undone.
fn with_translation(
    rot: Rotation3<f64>,
    centred: &[Vector2<f64>],
    image: &[Vector2<f64>],
    centroid: &Vector2<f64>,
) -> Result<Pose, IppeError> {
    let mut m = Matrix3::zeros();
    let mut rhs = Vector3::zeros();
    for (pp, q) in centred.iter().zip(image) {
        let rp = rot * Vector3::new(pp.x, pp.y, 0.0);
        let rows = [
            (Vector3::new(1.0, 0.0, -q.x), q.x * rp.z - rp.x),
            (Vector3::new(0.0, 1.0, -q.y), q.y * rp.z - rp.y),
        ];
        for (row, value) in rows {
            m += row * row.transpose();
            rhs += row * value;
        }
    }
    let mut t = m.try_inverse().ok_or(IppeError::Degenerate)? * rhs;
    // The linear system fixes the translation only up to the sign of the depths: a
    // solution with the plane behind the lens projects the same points as its point
    // reflection through the lens centre, (−R·diag(1, 1, −1), −t), which is in front.
    let rot = if t.z < 0.0 {
        t = -t;
        Rotation3::from_matrix_unchecked(
            -(rot.matrix() * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, -1.0))),
        )
    } else {
        rot
    };
    // Undo the centring: lens_T_plane = lens_T_centred · centred_T_plane.
    let t = t - rot * Vector3::new(centroid.x, centroid.y, 0.0);
    Ok(Pose::new(rot, t))
}

/// Summed squared reprojection error of the plane points (normalised image units); a point
/// behind the lens costs 10⁶.
fn reprojection_error(pose: &Pose, plane: &[Vector2<f64>], image: &[Vector2<f64>]) -> f64 {
    plane
        .iter()
        .zip(image)
        .map(|(pp, q)| {
            let x = pose.transform_point(&nalgebra::Point3::new(pp.x, pp.y, 0.0));
            if x.z <= 0.0 {
                return 1e6;
            }
            (Vector2::new(x.x / x.z, x.y / x.z) - q).norm_squared()
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    #[test]
    fn recovers_the_pose_of_a_seen_circle_arc() {
        let truth = Pose::from_rpy(0.7, -0.4, 0.3, Vector3::new(0.004, -0.003, 0.06));
        let plane: Vec<Vector2<f64>> = (0..9)
            .map(|i| {
                let a = -1.2 + 0.26 * i as f64;
                Vector2::new(0.004 * a.cos(), 0.004 * a.sin())
            })
            .collect();
        let image: Vec<Vector2<f64>> = plane
            .iter()
            .map(|p| {
                let x = truth.transform_point(&Point3::new(p.x, p.y, 0.0));
                Vector2::new(x.x / x.z, x.y / x.z)
            })
            .collect();
        let [best, other] = ippe(&plane, &image).unwrap();
        let d_rot = ctwin_geometry::pose::angle_error(&best.rotation, &truth.rotation).norm();
        assert!(d_rot < 1e-6, "{d_rot}");
        assert!((best.translation - truth.translation).norm() < 1e-9);
        // The other solution is the mirror one, not the same.
        assert!(ctwin_geometry::pose::angle_error(&other.rotation, &truth.rotation).norm() > 0.05);
        assert!(ippe(&plane[..3], &image[..3]).is_err());
        let collinear: Vec<_> = (0..5).map(|i| Vector2::new(i as f64, 0.0)).collect();
        assert!(ippe(&collinear, &image[..5]).is_err());
    }
}
