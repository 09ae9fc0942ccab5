//! ctwin's `f64` poses and points to rapier's `f32` ones and back.

use ctwin_geometry::Pose;
use nalgebra::{Point3, Quaternion, Rotation3, UnitQuaternion, Vector3};
use rapier3d::math::{Pose as RPose, Rotation as RRotation, Vector as RVector};

pub(super) fn to_rapier(p: &Pose) -> RPose {
    let q = UnitQuaternion::from_rotation_matrix(&p.rotation);
    RPose::from_parts(
        RVector::new(
            p.translation.x as f32,
            p.translation.y as f32,
            p.translation.z as f32,
        ),
        RRotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32),
    )
}

/// `p` for a body now at `now`: the quaternion's sign chosen next to `now`'s, so that the step
/// rapier takes from one kinematic pose to the next is the short one whichever sign the
/// conversion from a matrix happens to give.
pub(super) fn to_rapier_near(p: &Pose, now: &RPose) -> RPose {
    let mut r = to_rapier(p);
    let (a, b) = (r.rotation, now.rotation);
    if a.x * b.x + a.y * b.y + a.z * b.z + a.w * b.w < 0.0 {
        r.rotation = RRotation::from_xyzw(-a.x, -a.y, -a.z, -a.w);
    }
    r
}

pub(super) fn from_rapier(p: &RPose) -> Pose {
    let r = p.rotation;
    let q = UnitQuaternion::from_quaternion(Quaternion::new(
        r.w as f64, r.x as f64, r.y as f64, r.z as f64,
    ));
    Pose::new(
        Rotation3::from(q),
        Vector3::new(
            p.translation.x as f64,
            p.translation.y as f64,
            p.translation.z as f64,
        ),
    )
}

pub(super) fn vector(v: &[f64; 3]) -> RVector {
    RVector::new(v[0] as f32, v[1] as f32, v[2] as f32)
}

pub(super) fn point(p: &Point3<f64>) -> RVector {
    RVector::new(p.x as f32, p.y as f32, p.z as f32)
}
