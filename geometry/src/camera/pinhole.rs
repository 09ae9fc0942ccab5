use super::Distortion;
use crate::error::CameraError;
use nalgebra::{Matrix3, Point2, Point3, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// Pinhole intrinsics: `K = [fx s cx; 0 fy cy; 0 0 1]` (px).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    /// Focal length along x (px).
    pub fx: f64,
    /// Focal length along y (px).
    pub fy: f64,
    /// Principal point column (px).
    pub cx: f64,
    /// Principal point row (px).
    pub cy: f64,
    /// Skew (px); zero for every modern sensor.
    pub skew: f64,
}

impl Intrinsics {
    /// The 3×3 camera matrix `K`.
    pub fn k_matrix(&self) -> Matrix3<f64> {
        Matrix3::new(
            self.fx, self.skew, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0,
        )
    }

    /// `K` row-major, as OpenCV and Foxglove store it.
    pub fn k_row_major(&self) -> [f64; 9] {
        [
            self.fx, self.skew, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0,
        ]
    }

    /// From a row-major `K`; the last row must be `[0 0 1]` and `K[1][0]` zero.
    pub fn from_k_row_major(k: [f64; 9]) -> Result<Self, CameraError> {
        if k.iter().any(|v| !v.is_finite()) {
            return Err(CameraError::NonFinite { what: "K" });
        }
        if k[3] != 0.0 || k[6] != 0.0 || k[7] != 0.0 || k[8] != 1.0 {
            return Err(CameraError::InvalidCalibration(format!(
                "K must be [fx s cx, 0 fy cy, 0 0 1], got {k:?}"
            )));
        }
        Ok(Self {
            fx: k[0],
            skew: k[1],
            cx: k[2],
            fy: k[4],
            cy: k[5],
        })
    }
}

/// One lens: image size, pinhole intrinsics and plumb-bob distortion.
///
/// Invariant (kornia's pinhole doc, with distortion): for a point `p` in the lens frame with
/// `p.z > 0` inside the model's valid field, `unproject(project(p))` is parallel to `p`, and
/// `project(z · unproject(px)) = px` for any `z > 0`.
///
/// Serialisable for records; read calibrations through the validated rig file
/// ([`parse_rig`](super::parse_rig)), never by deserialising this type.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CameraModel {
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// Pinhole intrinsics.
    pub intrinsics: Intrinsics,
    /// Lens distortion.
    pub distortion: Distortion,
    /// Largest undistorted r² where the distortion is invertible (derived, cached).
    #[serde(skip)]
    max_r2: f64,
}

impl CameraModel {
    /// A validated camera: positive size and focal lengths, finite coefficients.
    pub fn new(
        width: u32,
        height: u32,
        intrinsics: Intrinsics,
        distortion: Distortion,
    ) -> Result<Self, CameraError> {
        if width == 0 || height == 0 {
            return Err(CameraError::InvalidCalibration(format!(
                "image size must be positive, got {width}×{height}"
            )));
        }
        let k = intrinsics.k_row_major();
        if k.iter()
            .chain(distortion.to_array().iter())
            .any(|v| !v.is_finite())
        {
            return Err(CameraError::NonFinite {
                what: "calibration coefficient",
            });
        }
        if intrinsics.fx <= 0.0 || intrinsics.fy <= 0.0 {
            return Err(CameraError::InvalidCalibration(format!(
                "focal lengths must be positive, got fx = {}, fy = {}",
                intrinsics.fx, intrinsics.fy
            )));
        }
        Ok(Self {
            width,
            height,
            intrinsics,
            distortion,
            max_r2: distortion.max_valid_r2(),
        })
    }

    /// The same lens imaged at `scale` times its resolution (`scale` in (0, 1] for a binned or
    /// preview read-out): focal lengths scaled, the principal point kept on the same ray
    /// (`c' = s (c + ½) − ½`, pixel centres at integers), the size rounded, the distortion
    /// (in normalised coordinates) unchanged.
    pub fn scaled(&self, scale: f64) -> Result<Self, CameraError> {
        if !(scale.is_finite() && scale > 0.0 && scale <= 1.0) {
            return Err(CameraError::InvalidCalibration(format!(
                "image scale must be in (0, 1], got {scale}"
            )));
        }
        let k = &self.intrinsics;
        Self::new(
            ((self.width as f64 * scale).round() as u32).max(1),
            ((self.height as f64 * scale).round() as u32).max(1),
            Intrinsics {
                fx: k.fx * scale,
                fy: k.fy * scale,
                cx: scale * (k.cx + 0.5) - 0.5,
                cy: scale * (k.cy + 0.5) - 0.5,
                skew: k.skew * scale,
            },
            self.distortion,
        )
    }

    /// Largest undistorted squared radius (normalised) that [`project`](Self::project) accepts.
    pub fn max_valid_r2(&self) -> f64 {
        self.max_r2
    }

    /// Pixel of a point given in the lens frame (m). Points on or behind the image plane, or
    /// outside the field where the distortion polynomial is invertible, are reported.
    pub fn project(&self, lens_p: &Point3<f64>) -> Result<Point2<f64>, CameraError> {
        if !lens_p.iter().all(|v| v.is_finite()) {
            return Err(CameraError::NonFinite { what: "point" });
        }
        if lens_p.z <= 0.0 {
            return Err(CameraError::BehindCamera { z: lens_p.z });
        }
        let xy = Vector2::new(lens_p.x / lens_p.z, lens_p.y / lens_p.z);
        if xy.norm_squared() > self.max_r2 {
            return Err(CameraError::OutsideValidField {
                radius: xy.norm(),
                max_radius: self.max_r2.sqrt(),
            });
        }
        Ok(self.normalized_to_pixel(self.distortion.distort(xy)))
    }

    /// [`project`](Self::project) and its 2×3 Jacobian `∂pixel/∂lens_p` (distortion included).
    pub fn project_with_jacobian(
        &self,
        lens_p: &Point3<f64>,
    ) -> Result<(Point2<f64>, nalgebra::Matrix2x3<f64>), CameraError> {
        let px = self.project(lens_p)?;
        let iz = 1.0 / lens_p.z;
        let xy = Vector2::new(lens_p.x * iz, lens_p.y * iz);
        let (_, d) = self.distortion.distort_with_jacobian(xy);
        let k = &self.intrinsics;
        let kd = nalgebra::Matrix2::new(k.fx, k.skew, 0.0, k.fy) * d;
        let dn = nalgebra::Matrix2x3::new(iz, 0.0, -xy.x * iz, 0.0, iz, -xy.y * iz);
        Ok((px, kd * dn))
    }

    /// Pixel of distorted normalised coordinates.
    pub fn normalized_to_pixel(&self, xy_d: Vector2<f64>) -> Point2<f64> {
        let k = &self.intrinsics;
        Point2::new(k.fx * xy_d.x + k.skew * xy_d.y + k.cx, k.fy * xy_d.y + k.cy)
    }

    /// Distorted normalised coordinates of a pixel.
    pub fn pixel_to_normalized(&self, px: &Point2<f64>) -> Vector2<f64> {
        let k = &self.intrinsics;
        let y = (px.y - k.cy) / k.fy;
        let x = (px.x - k.cx - k.skew * y) / k.fx;
        Vector2::new(x, y)
    }

    /// The viewing ray of a pixel, scaled to `z = 1` in the lens frame: the point at depth `z`
    /// is `z · unproject(px)`. Undistortion is iterative (Newton) and converges to rounding.
    pub fn unproject(&self, px: &Point2<f64>) -> Result<Vector3<f64>, CameraError> {
        if !px.iter().all(|v| v.is_finite()) {
            return Err(CameraError::NonFinite { what: "pixel" });
        }
        let xy_d = self.pixel_to_normalized(px);
        match self.distortion.undistort(xy_d) {
            Ok(xy) => Ok(Vector3::new(xy.x, xy.y, 1.0)),
            Err(residual) => Err(CameraError::UndistortionDiverged {
                u: px.x,
                v: px.y,
                residual,
            }),
        }
    }

    /// Whether a pixel lies inside the image (pixel centres at integer coordinates).
    pub fn contains(&self, px: &Point2<f64>) -> bool {
        px.x >= -0.5
            && px.y >= -0.5
            && px.x < self.width as f64 - 0.5
            && px.y < self.height as f64 - 0.5
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::StereoRig;

    #[test]
    fn a_scaled_lens_images_every_point_at_the_scaled_pixel() {
        let rig = StereoRig::default_endoscope();
        let half = rig.scaled(0.5).unwrap();
        assert_eq!((half.left.width, half.left.height), (960, 540));
        for (cam, small) in [(&rig.left, &half.left), (&rig.right, &half.right)] {
            for p in [
                Point3::new(0.0, 0.0, 0.05),
                Point3::new(0.02, -0.01, 0.06),
                Point3::new(-0.03, 0.015, 0.1),
            ] {
                let (a, b) = (cam.project(&p).unwrap(), small.project(&p).unwrap());
                // Pixel centres at integers: pixel u of the full image spans u ± ½, and
                // covers the half-size pixel (u + ½)/2 − ½.
                assert!((b.x - ((a.x + 0.5) * 0.5 - 0.5)).abs() < 1e-9, "{a} {b}");
                assert!((b.y - ((a.y + 0.5) * 0.5 - 0.5)).abs() < 1e-9, "{a} {b}");
            }
        }
        assert!(rig.left.scaled(0.0).is_err() && rig.left.scaled(f64::NAN).is_err());
        assert!(rig.left.scaled(2.0).is_err());
    }

    #[test]
    fn round_trip_over_the_whole_image_is_below_a_micropixel() {
        let rig = StereoRig::default_endoscope();
        for cam in [&rig.left, &rig.right] {
            let mut worst: f64 = 0.0;
            let step = 8;
            let mut count = 0;
            for v in (0..cam.height).step_by(step).chain([cam.height - 1]) {
                for u in (0..cam.width).step_by(step).chain([cam.width - 1]) {
                    let px = Point2::new(u as f64, v as f64);
                    let ray = cam.unproject(&px).expect("inside the image");
                    for depth in [0.03, 0.12] {
                        let back = cam.project(&Point3::from(ray * depth)).expect("projects");
                        worst = worst.max((back - px).norm());
                    }
                    count += 1;
                }
            }
            assert!(count > 30_000);
            assert!(worst <= 1e-6, "worst round-trip error {worst:e} px");
        }
    }

    #[test]
    fn points_behind_the_camera_are_reported() {
        let cam = StereoRig::default_endoscope().left;
        for z in [0.0, -1e-9, -0.05] {
            assert_eq!(
                cam.project(&Point3::new(0.01, 0.0, z)),
                Err(CameraError::BehindCamera { z })
            );
        }
        assert!(matches!(
            cam.project(&Point3::new(f64::NAN, 0.0, 0.1)),
            Err(CameraError::NonFinite { .. })
        ));
        assert!(cam.unproject(&Point2::new(f64::INFINITY, 0.0)).is_err());
    }

    #[test]
    fn points_outside_the_valid_field_are_reported() {
        let cam = CameraModel::new(
            640,
            480,
            Intrinsics {
                fx: 500.0,
                fy: 500.0,
                cx: 320.0,
                cy: 240.0,
                skew: 0.0,
            },
            Distortion::from_array([-0.5, 0.0, 0.0, 0.0, 0.0]),
        )
        .unwrap();
        // r = 1 > sqrt(2/3): the polynomial has folded back.
        assert!(cam.project(&Point3::new(0.1, 0.0, 0.1)).is_err());
        assert!(cam.project(&Point3::new(0.05, 0.0, 0.1)).is_ok());
    }

    #[test]
    fn undistorted_projection_is_the_pinhole() {
        let cam = CameraModel::new(
            1920,
            1080,
            Intrinsics {
                fx: 1150.0,
                fy: 1140.0,
                cx: 960.0,
                cy: 540.0,
                skew: 0.0,
            },
            Distortion::none(),
        )
        .unwrap();
        let px = cam.project(&Point3::new(0.01, -0.02, 0.1)).unwrap();
        assert!((px - Point2::new(960.0 + 115.0, 540.0 - 228.0)).norm() < 1e-12);
    }

    #[test]
    fn invalid_calibrations_are_refused() {
        let good = Intrinsics {
            fx: 1.0,
            fy: 1.0,
            cx: 0.0,
            cy: 0.0,
            skew: 0.0,
        };
        let refused = |width, k| CameraModel::new(width, 10, k, Distortion::none()).is_err();
        assert!(!refused(10, good));
        assert!(refused(10, Intrinsics { fx: -1.0, ..good }));
        assert!(refused(
            10,
            Intrinsics {
                cx: f64::NAN,
                ..good
            }
        ));
        assert!(refused(0, good));
        assert!(
            Intrinsics::from_k_row_major([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 2.0]).is_err()
        );
    }
}
