//! The one place where edge units (mm, degrees) meet SI units (m, rad).

use ctwin_controller::kinematics::Configuration;
use ctwin_geometry::Pose;
use nalgebra::Vector3;

/// Millimetres per metre.
pub const MM_PER_M: f64 = 1000.0;

/// `ψ` from `[φ°, d mm, θ1°, δ1°, θ2°, δ2°]` as users type it.
pub fn configuration_from_deg_mm(v: [f64; 6]) -> Configuration {
    Configuration::new(
        v[0].to_radians(),
        v[1] / MM_PER_M,
        v[2].to_radians(),
        v[3].to_radians(),
        v[4].to_radians(),
        v[5].to_radians(),
    )
}

/// `ψ` as `[φ°, d mm, θ1°, δ1°, θ2°, δ2°]`.
pub fn configuration_to_deg_mm(q: &Configuration) -> [f64; 6] {
    let v = q.as_vector();
    [
        v[0].to_degrees(),
        v[1] * MM_PER_M,
        v[2].to_degrees(),
        v[3].to_degrees(),
        v[4].to_degrees(),
        v[5].to_degrees(),
    ]
}

/// A pose from a position in mm and roll, pitch, yaw in degrees (`R = Rz Ry Rx`).
pub fn pose_from_mm_rpy_deg(position_mm: [f64; 3], rpy_deg: [f64; 3]) -> Pose {
    Pose::from_rpy(
        rpy_deg[0].to_radians(),
        rpy_deg[1].to_radians(),
        rpy_deg[2].to_radians(),
        Vector3::from(position_mm) / MM_PER_M,
    )
}

/// A pose as a position in mm and roll, pitch, yaw in degrees (`R = Rz Ry Rx`), the inverse
/// of [`pose_from_mm_rpy_deg`].
pub fn pose_to_mm_rpy_deg(pose: &Pose) -> ([f64; 3], [f64; 3]) {
    let (roll, pitch, yaw) = pose.rpy();
    (
        (pose.translation * MM_PER_M).into(),
        [roll, pitch, yaw].map(f64::to_degrees),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edge_units_round_trip() {
        let v = [10.0, 42.0, -30.0, 90.0, 45.0, -135.0];
        let back = configuration_to_deg_mm(&configuration_from_deg_mm(v));
        for (a, b) in v.iter().zip(back) {
            assert!((a - b).abs() < 1e-12);
        }
        assert!((configuration_from_deg_mm(v).feed() - 0.042).abs() < 1e-15);
    }
}
