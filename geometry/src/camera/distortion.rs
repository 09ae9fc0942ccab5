use nalgebra::{Matrix2, Vector2};
use serde::{Deserialize, Serialize};

/// Plumb-bob lens distortion (OpenCV's `k1, k2, p1, p2, k3`), acting on normalised image
/// coordinates `(x, y) = (X/Z, Y/Z)`:
///
/// `x_d = x (1 + k1 r² + k2 r⁴ + k3 r⁶) + 2 p1 x y + p2 (r² + 2x²)`,
/// `y_d = y (1 + k1 r² + k2 r⁴ + k3 r⁶) + p1 (r² + 2y²) + 2 p2 x y`.
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize, Deserialize)]
pub struct Distortion {
    /// Radial coefficient of r².
    pub k1: f64,
    /// Radial coefficient of r⁴.
    pub k2: f64,
    /// Tangential coefficient p1.
    pub p1: f64,
    /// Tangential coefficient p2.
    pub p2: f64,
    /// Radial coefficient of r⁶.
    pub k3: f64,
}

impl Distortion {
    /// No distortion.
    pub fn none() -> Self {
        Self::default()
    }

    /// The coefficients in OpenCV/Foxglove `D` order `[k1, k2, p1, p2, k3]`.
    pub fn to_array(&self) -> [f64; 5] {
        [self.k1, self.k2, self.p1, self.p2, self.k3]
    }

    /// From OpenCV/Foxglove `D` order `[k1, k2, p1, p2, k3]`.
    pub fn from_array(d: [f64; 5]) -> Self {
        Self {
            k1: d[0],
            k2: d[1],
            p1: d[2],
            p2: d[3],
            k3: d[4],
        }
    }

    /// Whether every coefficient is zero.
    pub fn is_zero(&self) -> bool {
        self.to_array().iter().all(|c| *c == 0.0)
    }

    fn radial(&self, r2: f64) -> (f64, f64) {
        let value = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        let derivative = self.k1 + r2 * (2.0 * self.k2 + 3.0 * r2 * self.k3);
        (value, derivative)
    }

    /// Distorted normalised coordinates of undistorted normalised coordinates.
    pub fn distort(&self, xy: Vector2<f64>) -> Vector2<f64> {
        self.distort_with_jacobian(xy).0
    }

    /// Distorted coordinates and the 2×2 Jacobian `∂x_d/∂x`.
    pub fn distort_with_jacobian(&self, xy: Vector2<f64>) -> (Vector2<f64>, Matrix2<f64>) {
        let (x, y) = (xy.x, xy.y);
        let r2 = x * x + y * y;
        let (rad, drad) = self.radial(r2);
        let (p1, p2) = (self.p1, self.p2);
        let xd = x * rad + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
        let yd = y * rad + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
        let dxx = rad + 2.0 * x * x * drad + 2.0 * p1 * y + 6.0 * p2 * x;
        let dxy = 2.0 * x * y * drad + 2.0 * p1 * x + 2.0 * p2 * y;
        let dyy = rad + 2.0 * y * y * drad + 6.0 * p1 * y + 2.0 * p2 * x;
        (Vector2::new(xd, yd), Matrix2::new(dxx, dxy, dxy, dyy))
    }

    /// The largest squared radius `r²` (normalised, undistorted) up to which the radial part is
    /// monotonic, so that distortion is invertible; capped at 9 (a 71.6° half field of view).
    /// Beyond it the polynomial folds back and `project` would return a wrong pixel.
    pub fn max_valid_r2(&self) -> f64 {
        // d/dr (r · radial(r²)) = 1 + 3 k1 r² + 5 k2 r⁴ + 7 k3 r⁶.
        let slope =
            |r2: f64| 1.0 + r2 * (3.0 * self.k1 + r2 * (5.0 * self.k2 + 7.0 * r2 * self.k3));
        const CAP: f64 = 9.0;
        let steps = 900;
        let mut lo = 0.0;
        for i in 1..=steps {
            let r2 = CAP * i as f64 / steps as f64;
            if slope(r2) <= 0.0 {
                let mut hi = r2;
                for _ in 0..60 {
                    let mid = 0.5 * (lo + hi);
                    if slope(mid) > 0.0 {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                return lo;
            }
            lo = r2;
        }
        CAP
    }

    /// Undistort by Newton's method on the 2-D distortion map, started at the distorted point.
    /// Returns the undistorted point, or the last residual if it did not converge.
    pub fn undistort(&self, xy_d: Vector2<f64>) -> Result<Vector2<f64>, f64> {
        if self.is_zero() {
            return Ok(xy_d);
        }
        let mut xy = xy_d;
        let mut residual = f64::INFINITY;
        for _ in 0..50 {
            let (f, j) = self.distort_with_jacobian(xy);
            let r = f - xy_d;
            residual = r.norm();
            if residual <= 1e-15 * (1.0 + xy_d.norm()) {
                return Ok(xy);
            }
            let Some(j_inv) = j.try_inverse() else {
                return Err(residual);
            };
            xy -= j_inv * r;
            if !xy.iter().all(|v| v.is_finite()) {
                return Err(residual);
            }
        }
        // Newton stalls at rounding level; accept that, refuse anything worse.
        if residual <= 1e-12 {
            Ok(xy)
        } else {
            Err(residual)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Distortion {
        Distortion::from_array([-0.21, 0.065, 4e-4, -3e-4, 0.001])
    }

    #[test]
    fn jacobian_matches_central_differences() {
        let d = sample();
        for &(x, y) in &[(0.0, 0.0), (0.3, -0.2), (-0.8, 0.45), (0.05, 0.9)] {
            let p = Vector2::new(x, y);
            let (_, j) = d.distort_with_jacobian(p);
            let h = 1e-6;
            for c in 0..2 {
                let mut e = Vector2::zeros();
                e[c] = h;
                let fd = (d.distort(p + e) - d.distort(p - e)) / (2.0 * h);
                assert!((fd - j.column(c)).norm() < 1e-8, "column {c} at {p:?}");
            }
        }
    }

    #[test]
    fn undistort_inverts_distort() {
        let d = sample();
        for i in 0..50 {
            for k in 0..50 {
                let p = Vector2::new(-1.1 + 2.2 * i as f64 / 49.0, -0.7 + 1.4 * k as f64 / 49.0);
                let back = d.undistort(d.distort(p)).expect("converges");
                assert!((back - p).norm() < 1e-13);
            }
        }
    }

    #[test]
    fn monotonic_radius_of_strong_barrel() {
        // 1 − 3·0.5 r² = 0 at r² = 2/3.
        let d = Distortion::from_array([-0.5, 0.0, 0.0, 0.0, 0.0]);
        assert!((d.max_valid_r2() - 2.0 / 3.0).abs() < 1e-9);
        assert_eq!(Distortion::none().max_valid_r2(), 9.0);
    }
}
