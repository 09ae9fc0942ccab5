//! Pose hypotheses of a marker from one matched corner's local frame, for a row too short for
//! IPPE (fewer corners than [`min_row_corners`](super::TrackerConfig::min_row_corners)).
//!
//! Why: a corner matched to its cycled unit comes with two image vectors, one element along
//! the row and one along the axis ([`MatchedCorner::right`], [`MatchedCorner::up`]). They are
//! the images of two orthonormal surface directions of length [`ELEMENT`], which fixes the
//! surface's orientation and distance up to the sign of its tilt out of the image (the
//! weak-perspective ambiguity; exact to first order once the view is turned onto the corner's
//! ray). The cycled band's edges then polish such a start
//! ([`identify_from_starts`](super::band_reading::identify_from_starts)).

use super::template_match::MatchedCorner;
use ctwin_assets::geometry::{ELEMENT, RADIUS};
use ctwin_geometry::Pose;
use ctwin_geometry::camera::CameraModel;
use nalgebra::{Point2, Rotation3, Unit, Vector2, Vector3};

/// Turns about the row's tangent tried beside each solution (rad): the axis' tilt out of the
/// image is the least pinned part of the local frame (its sine comes from a difference of
/// squared lengths).
pub const TILT_STEPS: [f64; 5] = [0.0, -0.1, 0.1, -0.2, 0.2];

/// `lens_T_wmA` hypotheses (x of `{wmA}` through the corner, as the rows' IPPE poses) from
/// `corner`'s frame, with `right` the image of one element along the row (the chord to a
/// neighbouring corner where there is one); only those whose surface faces the lens, each also
/// turned about the row's tangent by [`TILT_STEPS`]. Empty when the frame is degenerate or
/// leaves the camera's model.
pub fn corner_frame_poses(
    camera: &CameraModel,
    corner: &MatchedCorner,
    right: Vector2<f64>,
) -> Vec<Pose> {
    let unproject = |p: Vector2<f64>| camera.unproject(&Point2::new(p.x, p.y)).ok();
    let (Some(n0), Some(nr), Some(nu)) = (
        unproject(corner.pixel),
        unproject(corner.pixel + right),
        unproject(corner.pixel + corner.up),
    ) else {
        return Vec::new();
    };
    let length = n0.norm();
    let ray = n0 / length;
    // The view turned so that the corner's ray is its optical axis: there a surface direction
    // D at distance ρ moves the normalised image by D_xy / ρ.
    let Some(onto_axis) = Rotation3::rotation_between(&ray, &Vector3::z()) else {
        return Vec::new();
    };
    let turned = |d: Vector3<f64>| {
        let t = onto_axis * d / (length * ELEMENT);
        Vector2::new(t.x, t.y)
    };
    let (a, b) = (turned(nr - n0), turned(nu - n0));
    let (aa, bb, ab) = (a.norm_squared(), b.norm_squared(), a.dot(&b));
    let det2 = aa * bb - ab * ab;
    let disc = (aa + bb) * (aa + bb) - 4.0 * det2;
    if !(det2 > 0.0 && disc >= 0.0) {
        return Vec::new();
    }
    // s = 1/ρ: |a|² + (s t_z)² = s², |b|² + (s z_z)² = s², a·b + s² t_z z_z = 0.
    let s2 = 0.5 * ((aa + bb) + disc.sqrt());
    let s = s2.sqrt();
    let (u, v) = {
        let u = (s2 - aa).max(0.0).sqrt();
        let v = (s2 - bb).max(0.0).sqrt();
        // The signs: t_z z_z = −a·b / s².
        if ab > 0.0 { (u, -v) } else { (u, v) }
    };
    let corner_p = ray / s;
    let mut poses = Vec::new();
    for sign in [1.0, -1.0] {
        let t = onto_axis.inverse() * Vector3::new(a.x / s, a.y / s, sign * u / s);
        let z = onto_axis.inverse() * Vector3::new(b.x / s, b.y / s, sign * v / s);
        let t = t.normalize();
        let z = (z - t * t.dot(&z)).normalize();
        for &tilt in &TILT_STEPS {
            let about_t = Rotation3::from_axis_angle(&Unit::new_normalize(t), tilt);
            let z = about_t * z;
            let n = t.cross(&z);
            if n.dot(&corner_p) >= 0.0 || !n.iter().all(|c| c.is_finite()) {
                continue;
            }
            let rotation = Rotation3::from_basis_unchecked(&[n, t, z]);
            poses.push(Pose::new(rotation, corner_p - RADIUS * n));
        }
    }
    poses
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tests::placement;
    use ctwin_assets::geometry::{BETA, corner_positions};
    use ctwin_geometry::camera::StereoRig;

    #[test]
    fn a_corner_frame_projected_from_a_marker_gives_back_its_pose() {
        // The local frame at corner 5 of a marker 80 mm away, its axis 50° from the optical
        // axis, taken from the exact projections of one element along the row and the axis.
        let rig = StereoRig::default_endoscope();
        let truth = placement(0.08, 50f64.to_radians(), -5.0 * BETA, [0.004, -0.002]);
        let project = |p: nalgebra::Point3<f64>| {
            let q = rig.left.project(&truth.transform_point(&p)).unwrap();
            Vector2::new(q.x, q.y)
        };
        let c = corner_positions()[5];
        let a = 5.0 * BETA;
        let tangent = Vector3::new(-a.sin(), a.cos(), 0.0);
        let pixel = project(c);
        // Derivatives by a small step, scaled to one element (the frame is a local one).
        let h = 1e-3;
        let right = (project(c + tangent * ELEMENT * h) - pixel) / h;
        let up = (project(c + Vector3::z() * ELEMENT * h) - pixel) / h;
        let corner = MatchedCorner {
            pixel,
            right,
            up,
            score: 1.0,
        };
        let poses = corner_frame_poses(&rig.left, &corner, right);
        // {wmA}: x through corner 5.
        let wm_t_wma = Pose::from_rotation(Rotation3::from_axis_angle(&Vector3::z_axis(), a));
        let want = truth * wm_t_wma;
        let best = poses
            .iter()
            .map(|p| {
                (
                    ctwin_geometry::pose::angle_error(&p.rotation, &want.rotation).norm(),
                    (p.translation - want.translation).norm(),
                )
            })
            .min_by(|x, y| x.0.total_cmp(&y.0))
            .expect("a pose facing the lens");
        assert!(best.0 < 0.5f64.to_radians(), "{}°", best.0.to_degrees());
        assert!(best.1 < 0.3e-3, "{} mm", best.1 * 1e3);
        // A degenerate frame (both vectors alike) gives nothing.
        assert!(
            corner_frame_poses(
                &rig.left,
                &MatchedCorner {
                    up: right,
                    ..corner
                },
                right
            )
            .is_empty()
        );
    }
}
