//! Target paths sampled every period: the paper's cube (§V.B) and straight waypoint legs, each
//! after a settling hold.

use super::{Leg, SETTLE_S};
use ctwin_geometry::Pose;
use nalgebra::{Rotation3, UnitQuaternion, Vector3};

/// Targets from `start` along straight `legs` (position linear, orientation slerped), each
/// leg as long as the longer of moving at its speed and turning at `angular_speed`, then its
/// hold (scaled by `hold_scale`); a [`SETTLE_S`] hold at `start` first.
pub fn waypoint_path(
    start: &Pose,
    legs: &[Leg],
    angular_speed: f64,
    hold_scale: f64,
    dt: f64,
) -> Vec<Pose> {
    let mut out = vec![*start; (SETTLE_S / dt).round() as usize];
    let mut from = *start;
    for leg in legs {
        let distance = (leg.target.translation - from.translation).norm();
        let angle = from.rotation.angle_to(&leg.target.rotation);
        let time = (distance / leg.speed).max(angle / angular_speed);
        let n = (time / dt).ceil().max(1.0) as usize;
        let (qa, qb) = (
            UnitQuaternion::from_rotation_matrix(&from.rotation),
            UnitQuaternion::from_rotation_matrix(&leg.target.rotation),
        );
        for k in 1..=n {
            let s = k as f64 / n as f64;
            let q = qa.try_slerp(&qb, s, 1e-9).unwrap_or(qb);
            out.push(Pose::new(
                q.to_rotation_matrix(),
                from.translation.lerp(&leg.target.translation, s),
            ));
        }
        let hold = (leg.hold * hold_scale / dt).round() as usize;
        out.extend(std::iter::repeat_n(leg.target, hold));
        from = leg.target;
    }
    out
}

/// The tip targets along the twelve edges of a box (an Eulerian-ish tour: each edge once,
/// with the three repeated connections a box needs), at `speed`, sampled every `dt`; the
/// orientation is `rot_x(tilt)` on the face `x = +size_x/2` and `I` on `x = −size_x/2`, linear
/// in x between them. A hold of [`SETTLE_S`] at the start lets the loop settle before the
/// path (and the error statistics) begin.
pub fn cube_path(size: [f64; 3], centre: [f64; 3], speed: f64, tilt: f64, dt: f64) -> Vec<Pose> {
    let c = Vector3::from(centre);
    let h = Vector3::from(size) * 0.5;
    let corner = |sx: f64, sy: f64, sz: f64| c + Vector3::new(sx * h.x, sy * h.y, sz * h.z);
    // Near face square, over to the far face, far face square, back edges.
    let tour = [
        corner(-1.0, -1.0, -1.0),
        corner(-1.0, 1.0, -1.0),
        corner(-1.0, 1.0, 1.0),
        corner(-1.0, -1.0, 1.0),
        corner(-1.0, -1.0, -1.0),
        corner(1.0, -1.0, -1.0),
        corner(1.0, 1.0, -1.0),
        corner(1.0, 1.0, 1.0),
        corner(1.0, -1.0, 1.0),
        corner(1.0, -1.0, -1.0),
        corner(1.0, 1.0, -1.0),
        corner(-1.0, 1.0, -1.0),
        corner(-1.0, 1.0, 1.0),
        corner(1.0, 1.0, 1.0),
        corner(1.0, -1.0, 1.0),
        corner(-1.0, -1.0, 1.0),
    ];
    let pose_at = |p: Vector3<f64>| {
        let s = if h.x > 0.0 {
            (p.x - c.x + h.x) / (2.0 * h.x)
        } else {
            0.0
        };
        Pose::new(Rotation3::from_axis_angle(&Vector3::x_axis(), tilt * s), p)
    };
    let mut out = vec![pose_at(tour[0]); (SETTLE_S / dt).round() as usize];
    let step = speed * dt;
    for w in tour.windows(2) {
        let d = w[1] - w[0];
        let n = (d.norm() / step).ceil().max(1.0) as usize;
        for k in 1..=n {
            out.push(pose_at(w[0] + d * (k as f64 / n as f64)));
        }
    }
    out
}
