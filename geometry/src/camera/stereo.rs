use super::{CameraModel, Distortion, Intrinsics};
use crate::error::CameraError;
use crate::pose::Pose;
use nalgebra::{Matrix3, Point2, Point3, Rotation3, Vector3};
use serde::{Deserialize, Serialize};

/// A stereo endoscope: two lenses and the pose of the right lens in the left, `ll_T_rl`.
///
/// The tracker reports marker poses in `{ll}` (paper §III.C); the right lens sees
/// `rl_p = ll_T_rl⁻¹ · ll_p`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StereoRig {
    /// Left lens `{ll}`.
    pub left: CameraModel,
    /// Right lens `{rl}`.
    pub right: CameraModel,
    /// Pose of the right lens in the left lens frame (m).
    pub ll_t_rl: Pose,
}

/// One lens in the form of OpenCV's calibration output and Foxglove's `CameraCalibration`
/// message: `K`, `D`, rectifying rotation `R` and rectified projection `P`, all row-major.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[allow(non_snake_case)] // OpenCV/Foxglove field names.
pub struct LensCalibration {
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// Always `"plumb_bob"`.
    pub distortion_model: String,
    /// `[k1, k2, p1, p2, k3]`.
    pub D: Vec<f64>,
    /// Intrinsic matrix, row-major (px).
    pub K: [f64; 9],
    /// Rotation from the lens frame to the rectified frame, row-major.
    pub R: [f64; 9],
    /// Projection of rectified-frame points, row-major (px; `P[3] = −f·baseline` in px·m for
    /// the right lens, as ROS's `Tx`).
    pub P: [f64; 12],
}

/// Both lenses' calibration messages of a rig.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RectifiedCalibration {
    /// Left lens.
    pub left: LensCalibration,
    /// Right lens.
    pub right: LensCalibration,
}

impl StereoRig {
    /// A rig from two lenses and `ll_T_rl`; the lenses must not coincide.
    pub fn new(left: CameraModel, right: CameraModel, ll_t_rl: Pose) -> Result<Self, CameraError> {
        if !ll_t_rl.is_finite() {
            return Err(CameraError::NonFinite { what: "ll_T_rl" });
        }
        if ll_t_rl.translation.norm() <= 1e-6 {
            return Err(CameraError::InvalidCalibration(
                "stereo baseline must be larger than 1 µm".into(),
            ));
        }
        Ok(Self {
            left,
            right,
            ll_t_rl,
        })
    }

    /// The default 3-D endoscope of docs/design.md §5: 1920×1080 per lens, f ≈ 1150 px, principal
    /// points a few px off centre, moderate barrel distortion, a 5 mm baseline with the small
    /// residual misalignment a factory calibration shows. Replace it with your calibration.
    pub fn default_endoscope() -> Self {
        let left = CameraModel::new(
            1920,
            1080,
            Intrinsics {
                fx: 1152.4,
                fy: 1151.1,
                cx: 963.8,
                cy: 542.3,
                skew: 0.0,
            },
            Distortion::from_array([-0.21, 0.065, 4.0e-4, -3.0e-4, 0.0]),
        )
        .expect("valid default left lens");
        let right = CameraModel::new(
            1920,
            1080,
            Intrinsics {
                fx: 1148.7,
                fy: 1147.9,
                cx: 957.2,
                cy: 537.6,
                skew: 0.0,
            },
            Distortion::from_array([-0.205, 0.06, -2.0e-4, 5.0e-4, 0.0]),
        )
        .expect("valid default right lens");
        let ll_t_rl = Pose::from_rpy(
            0.05_f64.to_radians(),
            -0.08_f64.to_radians(),
            0.03_f64.to_radians(),
            Vector3::new(5.0e-3, 0.02e-3, -0.03e-3),
        );
        Self::new(left, right, ll_t_rl).expect("valid default rig")
    }

    /// The same rig imaged at `scale` times its resolution (a binned or preview read-out):
    /// each lens [`CameraModel::scaled`], the same `ll_T_rl`.
    pub fn scaled(&self, scale: f64) -> Result<Self, CameraError> {
        Self::new(
            self.left.scaled(scale)?,
            self.right.scaled(scale)?,
            self.ll_t_rl,
        )
    }

    /// Distance between the two optical centres (m).
    pub fn baseline(&self) -> f64 {
        self.ll_t_rl.translation.norm()
    }

    /// Pixels of a point given in `{ll}` in the left and the right image.
    pub fn project_stereo(
        &self,
        ll_p: &Point3<f64>,
    ) -> (
        Result<Point2<f64>, CameraError>,
        Result<Point2<f64>, CameraError>,
    ) {
        let rl_p = self.ll_t_rl.inverse().transform_point(ll_p);
        (self.left.project(ll_p), self.right.project(&rl_p))
    }

    /// Rectification in the manner of Fusiello et al.: both lenses are turned to a common
    /// orientation whose x axis is the baseline, sharing one focal length and principal point,
    /// so that a scene point lands on the same row in both rectified images.
    pub fn rectified(&self) -> RectifiedCalibration {
        let ll_r_rl = self.ll_t_rl.rotation;
        let e1 = self.ll_t_rl.translation.normalize();
        let z_mean = (Vector3::z() + ll_r_rl * Vector3::z()) * 0.5;
        let e2 = z_mean.cross(&e1).normalize();
        let e3 = e1.cross(&e2);
        let rect_r_ll = Rotation3::from_matrix_unchecked(Matrix3::from_rows(&[
            e1.transpose(),
            e2.transpose(),
            e3.transpose(),
        ]));
        let rect_r_rl = rect_r_ll * ll_r_rl;
        let (l, r) = (&self.left.intrinsics, &self.right.intrinsics);
        let f = 0.25 * (l.fx + l.fy + r.fx + r.fy);
        let cx = 0.5 * (l.cx + r.cx);
        let cy = 0.5 * (l.cy + r.cy);
        let projection = |tx: f64| [f, 0.0, cx, tx, 0.0, f, cy, 0.0, 0.0, 0.0, 1.0, 0.0];
        let lens = |cam: &CameraModel, rect_r_lens: &Rotation3<f64>, tx: f64| {
            let m = rect_r_lens.matrix();
            LensCalibration {
                width: cam.width,
                height: cam.height,
                distortion_model: "plumb_bob".into(),
                D: cam.distortion.to_array().to_vec(),
                K: cam.intrinsics.k_row_major(),
                R: [
                    m[(0, 0)],
                    m[(0, 1)],
                    m[(0, 2)],
                    m[(1, 0)],
                    m[(1, 1)],
                    m[(1, 2)],
                    m[(2, 0)],
                    m[(2, 1)],
                    m[(2, 2)],
                ],
                P: projection(tx),
            }
        };
        RectifiedCalibration {
            left: lens(&self.left, &rect_r_ll, 0.0),
            right: lens(&self.right, &rect_r_rl, -f * self.baseline()),
        }
    }
}

impl StereoRig {
    /// The rig a pair of ROS calibrations describes (`camera_calibration`'s YAML files or the
    /// `CameraInfo` messages of a stereo pair): each lens from its `K` and `D` (`plumb_bob`),
    /// `ll_R_rl = R_leftᵀ · R_right` from the rectifying rotations, and the baseline from the
    /// right projection's `Tx = −f·B` along the rectified x axis. The inverse of
    /// [`rectified`](Self::rectified).
    pub fn from_rectified(calibration: &RectifiedCalibration) -> Result<Self, CameraError> {
        let (l, r) = (&calibration.left, &calibration.right);
        let invalid = |why: String| CameraError::InvalidCalibration(why);
        let rotation =
            |lens: &LensCalibration, name: &str| -> Result<Rotation3<f64>, CameraError> {
                let m = Matrix3::from_row_slice(&lens.R);
                if !m.iter().all(|v| v.is_finite()) {
                    return Err(CameraError::NonFinite { what: "R" });
                }
                let off = (m.transpose() * m - Matrix3::identity()).abs().max();
                if off > 1e-6 || m.determinant() < 0.0 {
                    return Err(invalid(format!(
                        "{name} R is not a rotation (‖RᵀR − I‖ = {off:.1e}, det {:.6})",
                        m.determinant()
                    )));
                }
                Ok(Rotation3::from_matrix_unchecked(m))
            };
        let rect_r_ll = rotation(l, "left")?;
        let rect_r_rl = rotation(r, "right")?;
        if !l.P.iter().chain(&r.P).all(|v| v.is_finite()) {
            return Err(CameraError::NonFinite { what: "P" });
        }
        if l.P[3] != 0.0 {
            return Err(invalid(format!(
                "the left lens's P has Tx = {} (≠ 0): are the lenses swapped?",
                l.P[3]
            )));
        }
        let f = r.P[0];
        if f <= 0.0 {
            return Err(invalid(format!("the right lens's P has f = {f}")));
        }
        let baseline = -r.P[3] / f;
        if baseline <= 0.0 {
            return Err(invalid(format!(
                "the right lens's P has Tx = {} (a right lens has Tx = −f·B < 0)",
                r.P[3]
            )));
        }
        let lens = |c: &LensCalibration, name: &str| -> Result<CameraModel, CameraError> {
            if c.distortion_model != "plumb_bob" {
                return Err(invalid(format!(
                    "{name} lens: distortion model \"{}\" (ctwin reads plumb_bob)",
                    c.distortion_model
                )));
            }
            let d: [f64; 5] = match c.D.len() {
                // ROS writes an empty D for an undistorted camera.
                0 => [0.0; 5],
                5 => [c.D[0], c.D[1], c.D[2], c.D[3], c.D[4]],
                n => {
                    return Err(invalid(format!(
                        "{name} lens: {n} distortion coefficients, plumb_bob has 5"
                    )));
                }
            };
            CameraModel::new(
                c.width,
                c.height,
                Intrinsics::from_k_row_major(c.K)?,
                Distortion::from_array(d),
            )
        };
        let ll_r_rl = rect_r_ll.inverse() * rect_r_rl;
        let ll_p_rl = rect_r_ll.inverse() * Vector3::new(baseline, 0.0, 0.0);
        Self::new(
            lens(l, "left")?,
            lens(r, "right")?,
            Pose::new(ll_r_rl, ll_p_rl),
        )
    }

    /// How `other` differs from this rig, beyond what a recalibration of the same endoscope
    /// moves (0.5 px in focal length or principal point, 1e-3 in a distortion coefficient,
    /// 0.05 mm of baseline, 0.05° of relative rotation): one line each, empty when they agree.
    pub fn disagreements(&self, other: &StereoRig) -> Vec<String> {
        let mut out = Vec::new();
        for (name, a, b) in [
            ("left", &self.left, &other.left),
            ("right", &self.right, &other.right),
        ] {
            if (a.width, a.height) != (b.width, b.height) {
                out.push(format!(
                    "{name} lens: {}×{} against {}×{} px",
                    a.width, a.height, b.width, b.height
                ));
            }
            let (ia, ib) = (&a.intrinsics, &b.intrinsics);
            for (what, x, y) in [
                ("fx", ia.fx, ib.fx),
                ("fy", ia.fy, ib.fy),
                ("cx", ia.cx, ib.cx),
                ("cy", ia.cy, ib.cy),
            ] {
                if (x - y).abs() > 0.5 {
                    out.push(format!("{name} lens: {what} {x:.2} against {y:.2} px"));
                }
            }
            let (da, db) = (a.distortion.to_array(), b.distortion.to_array());
            if da.iter().zip(&db).any(|(x, y)| (x - y).abs() > 1e-3) {
                out.push(format!("{name} lens: distortion {da:?} against {db:?}"));
            }
        }
        let (ta, tb) = (self.ll_t_rl.translation, other.ll_t_rl.translation);
        if (ta - tb).norm() > 0.05e-3 {
            out.push(format!(
                "ll_T_rl translation differs by {:.3} mm (baseline {:.3} against {:.3} mm)",
                (ta - tb).norm() * 1e3,
                ta.norm() * 1e3,
                tb.norm() * 1e3
            ));
        }
        let angle = (self.ll_t_rl.rotation.inverse() * other.ll_t_rl.rotation).angle();
        if angle.to_degrees() > 0.05 {
            out.push(format!(
                "ll_T_rl rotation differs by {:.3}°",
                angle.to_degrees()
            ));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3x4, Vector4};

    fn apply(r: &[f64; 9], p: &[f64; 12], lens_p: &Vector3<f64>) -> Point2<f64> {
        let r = Matrix3::from_row_slice(r);
        let p = Matrix3x4::from_row_slice(p);
        let rect = r * lens_p;
        let h = p * Vector4::new(rect.x, rect.y, rect.z, 1.0);
        Point2::new(h.x / h.z, h.y / h.z)
    }

    #[test]
    fn default_rig_has_the_design_figures() {
        let rig = StereoRig::default_endoscope();
        assert!((rig.baseline() - 5e-3).abs() < 1e-6);
        assert_eq!((rig.left.width, rig.left.height), (1920, 1080));
        assert!((rig.left.intrinsics.fx - 1150.0).abs() < 5.0);
    }

    #[test]
    fn rectified_rows_agree_and_disparity_gives_depth() {
        let rig = StereoRig::default_endoscope();
        let cal = rig.rectified();
        let rl_t_ll = rig.ll_t_rl.inverse();
        for &(x, y, z) in &[(0.0, 0.0, 0.03), (0.01, -0.02, 0.06), (-0.03, 0.015, 0.12)] {
            let ll_p = Vector3::new(x, y, z);
            let rl_p = rl_t_ll.transform_point(&Point3::from(ll_p)).coords;
            // As in OpenCV, both P matrices act on points in the rectified *left* frame R1 ll_p.
            let left = apply(&cal.left.R, &cal.left.P, &ll_p);
            let right = apply(&cal.left.R, &cal.right.P, &ll_p);
            assert!(
                (left.y - right.y).abs() < 1e-9,
                "rows differ: {left} {right}"
            );
            // R2 turns right-lens coordinates into that same orientation: projecting R2 rl_p with
            // the shared intrinsics (no shift) lands on the same right pixel.
            let mut p_no_shift = cal.right.P;
            p_no_shift[3] = 0.0;
            let via_r2 = apply(&cal.right.R, &p_no_shift, &rl_p);
            assert!((via_r2 - right).norm() < 1e-9, "{via_r2} vs {right}");
            let disparity = left.x - right.x;
            let depth = cal.left.P[0] * rig.baseline() / disparity;
            let rect_z = (Matrix3::from_row_slice(&cal.left.R) * ll_p).z;
            assert!(
                (depth - rect_z).abs() < 1e-9 * z.max(1.0),
                "{depth} vs {rect_z}"
            );
        }
    }

    #[test]
    fn zero_baseline_is_refused() {
        let rig = StereoRig::default_endoscope();
        assert!(StereoRig::new(rig.left.clone(), rig.right.clone(), Pose::identity()).is_err());
    }

    #[test]
    fn the_rectified_calibration_gives_the_rig_back() {
        let rig = StereoRig::default_endoscope();
        let back = StereoRig::from_rectified(&rig.rectified()).unwrap();
        let (a, b) = (&rig.ll_t_rl, &back.ll_t_rl);
        assert!((a.translation - b.translation).norm() < 1e-12);
        assert!((a.rotation.matrix() - b.rotation.matrix()).abs().max() < 1e-12);
        assert_eq!(rig.left, back.left);
        assert_eq!(rig.right, back.right);
        assert!(rig.disagreements(&back).is_empty());
    }

    #[test]
    fn a_calibration_that_is_not_a_stereo_pair_is_refused() {
        let good = StereoRig::default_endoscope().rectified();
        let mut swapped = good.clone();
        std::mem::swap(&mut swapped.left, &mut swapped.right);
        assert!(StereoRig::from_rectified(&swapped).is_err());
        let mut model = good.clone();
        model.left.distortion_model = "rational_polynomial".into();
        let e = StereoRig::from_rectified(&model).unwrap_err();
        assert!(e.to_string().contains("rational_polynomial"), "{e}");
        let mut skewed = good.clone();
        skewed.right.R[0] = 2.0;
        assert!(StereoRig::from_rectified(&skewed).is_err());
        let mut eight = good;
        eight.right.D = vec![0.0; 8];
        assert!(StereoRig::from_rectified(&eight).is_err());
    }

    #[test]
    fn disagreements_name_what_differs() {
        let rig = StereoRig::default_endoscope();
        let mut other = rig.clone();
        other.left.intrinsics.fx += 2.0;
        other.ll_t_rl.translation.x += 0.2e-3;
        let d = rig.disagreements(&other);
        assert_eq!(d.len(), 2, "{d:?}");
        assert!(d[0].contains("left lens: fx"), "{d:?}");
        assert!(d[1].contains("translation"), "{d:?}");
    }
}
