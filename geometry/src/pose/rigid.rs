use nalgebra::{Isometry3, Matrix4, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use std::ops::Mul;

/// A rigid-body motion, an element of SE(3), in metres.
///
/// Read a value named `a_T_b` as "the pose of frame b in frame a": it maps coordinates of a
/// point in `b` to coordinates in `a` (`a_p = a_R_b * b_p + a_p_b`), and composes as
/// `a_T_c = a_T_b * b_T_c`. This is the one pose type shared by every ctwin crate.
///
/// ```
/// use ctwin_geometry::Pose;
/// use nalgebra::{Point3, Vector3};
///
/// // The wrist marker 60 mm in front of the left lens, and the tip 12 mm along its axis.
/// let ll_t_wm = Pose::from_translation(Vector3::new(0.0, 0.0, 0.060));
/// let wm_t_tip = Pose::translation_z(0.012);
/// let ll_t_tip = ll_t_wm * wm_t_tip;
/// let ll_p_tip = ll_t_tip.transform_point(&Point3::origin());
/// assert!((ll_p_tip.z - 0.072).abs() < 1e-15);
/// assert!((ll_t_tip.inverse() * ll_t_tip).translation.norm() < 1e-15);
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Rotation `a_R_b`: columns are the axes of `b` expressed in `a`.
    pub rotation: Rotation3<f64>,
    /// Translation `a_p_b`: the origin of `b` expressed in `a` (m).
    pub translation: Vector3<f64>,
}

impl Default for Pose {
    fn default() -> Self {
        Self::identity()
    }
}

impl Pose {
    /// The pose of a frame in itself.
    pub fn identity() -> Self {
        Self {
            rotation: Rotation3::identity(),
            translation: Vector3::zeros(),
        }
    }

    /// A pose from its rotation and translation (m).
    pub fn new(rotation: Rotation3<f64>, translation: Vector3<f64>) -> Self {
        Self {
            rotation,
            translation,
        }
    }

    /// A pure translation (m).
    pub fn from_translation(translation: Vector3<f64>) -> Self {
        Self::new(Rotation3::identity(), translation)
    }

    /// A pure rotation.
    pub fn from_rotation(rotation: Rotation3<f64>) -> Self {
        Self::new(rotation, Vector3::zeros())
    }

    /// A translation along z by `distance` (m): the rigid link and tool offsets of the arm.
    pub fn translation_z(distance: f64) -> Self {
        Self::from_translation(Vector3::new(0.0, 0.0, distance))
    }

    /// The rotation about z by `angle` (rad).
    pub fn rotation_z(angle: f64) -> Self {
        Self::from_rotation(Rotation3::from_axis_angle(&Vector3::z_axis(), angle))
    }

    /// From roll, pitch, yaw (rad) as `R = Rz(yaw) Ry(pitch) Rx(roll)` (ROS and nalgebra's
    /// `from_euler_angles`), and a translation (m).
    pub fn from_rpy(roll: f64, pitch: f64, yaw: f64, translation: Vector3<f64>) -> Self {
        Self::new(Rotation3::from_euler_angles(roll, pitch, yaw), translation)
    }

    /// The pose of a camera frame (x right, y down, z forward, as `{ll}`) at `position` whose
    /// optical axis points at `target` and whose image-down direction is `down` (all in the
    /// parent frame); `None` when the directions are degenerate (target at the position, or
    /// `down` along the line of sight).
    pub fn looking_at(
        position: Vector3<f64>,
        target: Vector3<f64>,
        down: Vector3<f64>,
    ) -> Option<Self> {
        let z = (target - position).try_normalize(1e-9)?;
        let y = (down - z * down.dot(&z)).try_normalize(1e-6)?;
        let x = y.cross(&z);
        Some(Self::new(
            Rotation3::from_basis_unchecked(&[x, y, z]),
            position,
        ))
    }

    /// Roll, pitch, yaw (rad) of the rotation, in the convention of [`Pose::from_rpy`].
    pub fn rpy(&self) -> (f64, f64, f64) {
        self.rotation.euler_angles()
    }

    /// `b_T_a` for `self = a_T_b`.
    pub fn inverse(&self) -> Self {
        let rotation = self.rotation.inverse();
        Self::new(rotation, -(rotation * self.translation))
    }

    /// Coordinates in `a` of a point given in `b`.
    pub fn transform_point(&self, b_p: &Point3<f64>) -> Point3<f64> {
        Point3::from(self.rotation * b_p.coords + self.translation)
    }

    /// Coordinates in `a` of a free vector (direction, velocity) given in `b`.
    pub fn transform_vector(&self, b_v: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * b_v
    }

    /// The pose `f` (0–1) of the way from `self` to `to`: the translation linear, the rotation
    /// along the shortest turn from one to the other.
    pub fn interpolate(&self, to: &Pose, f: f64) -> Pose {
        // Through the quaternion: a rotation matrix a rounding away from orthonormal has a
        // trace over 3 near the identity, and its axis–angle would be NaN.
        let turn = nalgebra::UnitQuaternion::from_rotation_matrix(
            &(self.rotation.inverse() * to.rotation),
        )
        .scaled_axis();
        Pose::new(
            self.rotation * Rotation3::from_scaled_axis(turn * f),
            self.translation + (to.translation - self.translation) * f,
        )
    }

    /// Whether every entry is a finite number; the boundary check for poses read from outside.
    pub fn is_finite(&self) -> bool {
        self.rotation.matrix().iter().all(|x| x.is_finite())
            && self.translation.iter().all(|x| x.is_finite())
    }

    /// The 4×4 homogeneous matrix.
    pub fn to_homogeneous(&self) -> Matrix4<f64> {
        self.to_isometry().to_homogeneous()
    }

    /// The same motion as a nalgebra isometry.
    pub fn to_isometry(&self) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::from(self.translation),
            UnitQuaternion::from_rotation_matrix(&self.rotation),
        )
    }

    /// From a nalgebra isometry.
    pub fn from_isometry(iso: &Isometry3<f64>) -> Self {
        Self::new(iso.rotation.to_rotation_matrix(), iso.translation.vector)
    }

    /// The unit quaternion of the rotation, as `[x, y, z, w]` (Foxglove and ROS order).
    pub fn quaternion_xyzw(&self) -> [f64; 4] {
        let q = UnitQuaternion::from_rotation_matrix(&self.rotation);
        [q.i, q.j, q.k, q.w]
    }
}

impl Mul for Pose {
    type Output = Pose;

    /// `a_T_b * b_T_c = a_T_c`.
    fn mul(self, rhs: Pose) -> Pose {
        Pose::new(
            self.rotation * rhs.rotation,
            self.rotation * rhs.translation + self.translation,
        )
    }
}

impl Mul<&Pose> for &Pose {
    type Output = Pose;

    fn mul(self, rhs: &Pose) -> Pose {
        *self * *rhs
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::so3::exp_so3;
    use proptest::prelude::*;

    #[test]
    fn interpolating_between_nearly_equal_rotations_a_rounding_off_orthonormal_stays_finite() {
        // A tip frame from a long chain of products: trace a hair over 3. Its axis–angle
        // through the matrix is NaN; the suture's jaws were driven by such a NaN once.
        let mut m = nalgebra::Matrix3::identity() * (1.0 + 1e-12);
        m[(0, 1)] = -1e-9;
        m[(1, 0)] = 1e-9;
        let r = Rotation3::from_matrix_unchecked(m);
        let a = Pose::new(r, Vector3::new(0.1, 0.0, 0.0));
        let b = Pose::new(Rotation3::identity(), Vector3::new(0.2, 0.0, 0.0));
        for f in [0.0, 0.125, 0.5, 1.0] {
            let p = a.interpolate(&b, f);
            assert!(p.is_finite(), "{f}: {p:?}");
            assert!((p.translation.x - (0.1 + 0.1 * f)).abs() < 1e-15);
        }
        assert!(b.interpolate(&a, 0.5).is_finite());
    }

    fn pose_strategy() -> impl Strategy<Value = Pose> {
        let w = prop::array::uniform3(-3.0f64..3.0);
        let t = prop::array::uniform3(-0.2f64..0.2);
        (w, t).prop_map(|(w, t)| Pose::new(exp_so3(&Vector3::from(w)), Vector3::from(t)))
    }

    fn assert_pose_close(a: &Pose, b: &Pose, tol: f64) {
        let dr = (a.rotation.matrix() - b.rotation.matrix()).abs().max();
        let dt = (a.translation - b.translation).abs().max();
        assert!(
            dr <= tol && dt <= tol,
            "poses differ: dR {dr:e}, dt {dt:e}\n{a:?}\n{b:?}"
        );
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 512, rng_seed: proptest::test_runner::RngSeed::Fixed(2), ..ProptestConfig::default() })]

        #[test]
        fn inverse_composes_to_identity(a_t_b in pose_strategy()) {
            assert_pose_close(&(a_t_b * a_t_b.inverse()), &Pose::identity(), 1e-14);
            assert_pose_close(&(a_t_b.inverse() * a_t_b), &Pose::identity(), 1e-14);
        }

        #[test]
        fn composition_is_associative(a in pose_strategy(), b in pose_strategy(), c in pose_strategy()) {
            assert_pose_close(&((a * b) * c), &(a * (b * c)), 1e-14);
        }

        #[test]
        fn inverse_of_product_reverses_order(a in pose_strategy(), b in pose_strategy()) {
            assert_pose_close(&(a * b).inverse(), &(b.inverse() * a.inverse()), 1e-14);
        }

        #[test]
        fn composition_matches_homogeneous_matrices(a in pose_strategy(), b in pose_strategy()) {
            let m = a.to_homogeneous() * b.to_homogeneous();
            let diff = (m - (a * b).to_homogeneous()).abs().max();
            prop_assert!(diff < 1e-14);
        }

        #[test]
        fn point_transform_round_trips(a_t_b in pose_strategy(), p in prop::array::uniform3(-0.5f64..0.5)) {
            let b_p = Point3::from(p);
            let a_p = a_t_b.transform_point(&b_p);
            let back = a_t_b.inverse().transform_point(&a_p);
            prop_assert!((back - b_p).norm() < 1e-15);
            // Transforming by a composition equals transforming twice.
            let c_t_a = a_t_b.inverse();
            let twice = c_t_a.transform_point(&a_t_b.transform_point(&b_p));
            prop_assert!((twice - (c_t_a * a_t_b).transform_point(&b_p)).norm() < 1e-15);
        }

        #[test]
        fn isometry_round_trip(a in pose_strategy()) {
            assert_pose_close(&Pose::from_isometry(&a.to_isometry()), &a, 1e-14);
        }

        #[test]
        fn rpy_round_trip(r in -3.0f64..3.0, p in -1.5f64..1.5, y in -3.0f64..3.0) {
            let pose = Pose::from_rpy(r, p, y, Vector3::zeros());
            let (r2, p2, y2) = pose.rpy();
            let again = Pose::from_rpy(r2, p2, y2, Vector3::zeros());
            assert_pose_close(&pose, &again, 1e-12);
        }
    }

    #[test]
    fn frame_naming_composes_left_to_right() {
        // b sits 1 m along x of a, rotated 90° about z; c sits 1 m along x of b.
        let a_t_b = Pose::new(
            Rotation3::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2),
            Vector3::new(1.0, 0.0, 0.0),
        );
        let b_t_c = Pose::from_translation(Vector3::new(1.0, 0.0, 0.0));
        let a_t_c = a_t_b * b_t_c;
        assert!((a_t_c.translation - Vector3::new(1.0, 1.0, 0.0)).norm() < 1e-15);
    }
}
