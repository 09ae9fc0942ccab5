//! JSON views of poses and configurations in edge units (mm, degrees).

use ctwin_controller::kinematics::{Centerline, Configuration, Frames};
use ctwin_geometry::Pose;
use ctwin_scenarios::units::{MM_PER_M, configuration_to_deg_mm};
use serde_json::{Value, json};

/// A pose as position (mm), roll-pitch-yaw (deg, `R = Rz Ry Rx`), quaternion and matrix.
pub fn pose(p: &Pose) -> Value {
    let t = p.translation * MM_PER_M;
    let (r, pi, y) = p.rpy();
    let m = p.rotation.matrix();
    json!({
        "position_mm": [t.x, t.y, t.z],
        "rpy_deg": [r.to_degrees(), pi.to_degrees(), y.to_degrees()],
        "quaternion_xyzw": p.quaternion_xyzw(),
        "rotation": [
            [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
            [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
            [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
        ],
    })
}

/// A configuration with named components in degrees and mm.
pub fn configuration(q: &Configuration) -> Value {
    let v = configuration_to_deg_mm(q);
    json!({
        "phi_deg": v[0],
        "feed_mm": v[1],
        "theta1_deg": v[2],
        "delta1_deg": v[3],
        "theta2_deg": v[4],
        "delta2_deg": v[5],
    })
}

/// Every frame `tc_T_x` by name.
pub fn frames(f: &Frames) -> Value {
    let map: serde_json::Map<String, Value> = f
        .named()
        .iter()
        .map(|(name, p)| (name.to_string(), pose(p)))
        .collect();
    Value::Object(map)
}

/// Centre-line points (mm) of both segments.
pub fn centerline(c: &Centerline) -> Value {
    let points = |poses: &[Pose]| -> Vec<[f64; 3]> {
        poses
            .iter()
            .map(|p| {
                let t = p.translation * MM_PER_M;
                [t.x, t.y, t.z]
            })
            .collect()
    };
    json!({ "segment1": points(&c.segment1), "segment2": points(&c.segment2) })
}
