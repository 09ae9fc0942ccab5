//! The one place where f64 poses become glam f32 types for the renderer (and back).
//!
//! GPU code works in f32; converting here, once, keeps every other crate in f64 SI units.
//! Precision: f32 carries ~7 significant digits, i.e. ~0.1 µm at 1 m, far below a pixel.

use super::Pose;
use nalgebra::{Point3, Rotation3, Vector3};

/// `a_T_b` as a column-major glam matrix that maps `b` coordinates to `a` coordinates.
pub fn pose_to_glam_mat4(a_t_b: &Pose) -> glam::Mat4 {
    let r = a_t_b.rotation.matrix();
    let t = a_t_b.translation;
    let col = |c: usize| glam::Vec4::new(r[(0, c)] as f32, r[(1, c)] as f32, r[(2, c)] as f32, 0.0);
    glam::Mat4::from_cols(
        col(0),
        col(1),
        col(2),
        glam::Vec4::new(t.x as f32, t.y as f32, t.z as f32, 1.0),
    )
}

/// A pose from a glam rigid transform; the rotation block is re-orthonormalised so that f32
/// rounding cannot leak a non-rotation into f64 code.
pub fn pose_from_glam_mat4(m: &glam::Mat4) -> Pose {
    let c = |i: usize| {
        let v = m.col(i);
        Vector3::new(v.x as f64, v.y as f64, v.z as f64)
    };
    let raw = nalgebra::Matrix3::from_columns(&[c(0), c(1), c(2)]);
    let rotation = Rotation3::from_matrix_eps(&raw, 1e-12, 100, Rotation3::identity());
    Pose::new(rotation, c(3))
}

/// A point as glam f32.
pub fn point_to_glam(p: &Point3<f64>) -> glam::Vec3 {
    glam::Vec3::new(p.x as f32, p.y as f32, p.z as f32)
}

/// A free vector as glam f32.
pub fn vector_to_glam(v: &Vector3<f64>) -> glam::Vec3 {
    glam::Vec3::new(v.x as f32, v.y as f32, v.z as f32)
}

/// A glam f32 point as f64.
pub fn point_from_glam(p: glam::Vec3) -> Point3<f64> {
    Point3::new(p.x as f64, p.y as f64, p.z as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn glam_matrix_transforms_points_like_the_pose() {
        let a_t_b = Pose::from_rpy(0.3, -0.7, 1.9, Vector3::new(0.01, -0.02, 0.05));
        let m = pose_to_glam_mat4(&a_t_b);
        let b_p = Point3::new(0.004, 0.001, -0.003);
        let ours = a_t_b.transform_point(&b_p);
        let theirs = point_from_glam(m.transform_point3(point_to_glam(&b_p)));
        assert!((ours - theirs).norm() < 1e-8);
        let back = pose_from_glam_mat4(&m);
        assert!((back.translation - a_t_b.translation).norm() < 1e-8);
        assert!(
            (back.rotation.matrix() - a_t_b.rotation.matrix())
                .abs()
                .max()
                < 1e-6
        );
    }
}
