use super::segment::segment_pose;
use super::{Configuration, ManipulatorGeometry};
use ctwin_geometry::pose::Pose;
use serde::{Deserialize, Serialize};

/// Every frame of the manipulator in `{tc}` for one configuration (paper eq. 4).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Frames {
    /// Base ring of segment 1: the stem rotated by φ and fed by d along `z_tc`.
    pub tc_t_1b: Pose,
    /// End ring of segment 1.
    pub tc_t_1e: Pose,
    /// Base ring of segment 2 (end of the rigid link).
    pub tc_t_2b: Pose,
    /// End ring of segment 2.
    pub tc_t_2e: Pose,
    /// The end-effector frame `{tip}`.
    pub tc_t_tip: Pose,
}

impl Frames {
    /// `(name, tc_T_name)` for every frame, in order from the trocar out.
    pub fn named(&self) -> [(&'static str, Pose); 6] {
        [
            ("tc", Pose::identity()),
            ("1b", self.tc_t_1b),
            ("1e", self.tc_t_1e),
            ("2b", self.tc_t_2b),
            ("2e", self.tc_t_2e),
            ("tip", self.tc_t_tip),
        ]
    }
}

/// Forward kinematics: every frame of the manipulator in `{tc}`.
///
/// `tc_T_1b = Rz(φ) · Tz(d)`, `1b_T_1e` = segment 1, `1e_T_2b = Tz(link)`, `2b_T_2e` =
/// segment 2, `2e_T_tip = Tz(tip offset)`.
pub fn forward_kinematics(geometry: &ManipulatorGeometry, q: &Configuration) -> Frames {
    let tc_t_1b = Pose::rotation_z(q.phi()) * Pose::translation_z(q.feed());
    let tc_t_1e = tc_t_1b * segment_pose(geometry.segment1_length, q.theta1(), q.delta1());
    let tc_t_2b = tc_t_1e * Pose::translation_z(geometry.rigid_link_length);
    let tc_t_2e = tc_t_2b * segment_pose(geometry.segment2_length, q.theta2(), q.delta2());
    let tc_t_tip = tc_t_2e * Pose::translation_z(geometry.tip_offset);
    Frames {
        tc_t_1b,
        tc_t_1e,
        tc_t_2b,
        tc_t_2e,
        tc_t_tip,
    }
}

/// The sampled centre line of both bending segments as frames in `{tc}` (the renderer sweeps
/// tubes along them; the z axis of each frame is the backbone tangent).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Centerline {
    /// `samples` frames along segment 1 from `1b` to `1e`, both included.
    pub segment1: Vec<Pose>,
    /// `samples` frames along segment 2 from `2b` to `2e`, both included.
    pub segment2: Vec<Pose>,
}

/// Sample each segment at `samples` (≥ 2) evenly spaced arc lengths.
pub fn sample_centerline(
    geometry: &ManipulatorGeometry,
    q: &Configuration,
    samples: usize,
) -> Centerline {
    let samples = samples.max(2);
    let frames = forward_kinematics(geometry, q);
    let along = |base: Pose, length: f64, theta: f64, delta: f64| {
        (0..samples)
            .map(|i| {
                let s = i as f64 / (samples - 1) as f64;
                base * segment_pose(s * length, s * theta, delta)
            })
            .collect()
    };
    Centerline {
        segment1: along(
            frames.tc_t_1b,
            geometry.segment1_length,
            q.theta1(),
            q.delta1(),
        ),
        segment2: along(
            frames.tc_t_2b,
            geometry.segment2_length,
            q.theta2(),
            q.delta2(),
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;
    use std::f64::consts::PI;

    #[test]
    fn straight_configuration_is_a_line_along_z() {
        let g = ManipulatorGeometry::default();
        let q = Configuration::new(0.7, 0.02, 0.0, 1.3, 0.0, -2.0);
        let f = forward_kinematics(&g, &q);
        let total =
            0.02 + g.segment1_length + g.rigid_link_length + g.segment2_length + g.tip_offset;
        assert!((f.tc_t_tip.translation - Vector3::new(0.0, 0.0, total)).norm() < 1e-15);
        // Orientation is the stem rotation only.
        let expected = Pose::rotation_z(0.7).rotation;
        assert!(
            (f.tc_t_tip.rotation.matrix() - expected.matrix())
                .abs()
                .max()
                < 1e-15
        );
        assert!((f.tc_t_1e.translation.z - (0.02 + g.segment1_length)).abs() < 1e-15);
    }

    #[test]
    fn single_segment_arc_matches_the_closed_form_circle() {
        // Only segment 1 bends, by θ in direction δ: the end of segment 1 lies on a circle of
        // radius L1/θ about the point (r cos δ, r sin δ, d) in the bending plane, and the tip
        // continues straight along the end tangent.
        let g = ManipulatorGeometry::default();
        for &(theta, delta) in &[(PI / 3.0, 0.4), (2.0, -1.1), (-1.0, 2.5), (1e-3, 0.3)] {
            let q = Configuration::new(0.0, 0.01, theta, delta, 0.0, 0.0);
            let f = forward_kinematics(&g, &q);
            let r = g.segment1_length / theta;
            let dir = Vector3::new(delta.cos(), delta.sin(), 0.0);
            let centre = Vector3::new(0.0, 0.0, 0.01) + dir * r;
            let end = centre - dir * r * theta.cos() + Vector3::z() * r * theta.sin();
            assert!((f.tc_t_1e.translation - end).norm() < 1e-12, "θ {theta}");
            let tangent = dir * theta.sin() + Vector3::z() * theta.cos();
            assert!((f.tc_t_1e.rotation * Vector3::z() - tangent).norm() < 1e-12);
            let rest = g.rigid_link_length + g.segment2_length + g.tip_offset;
            assert!((f.tc_t_tip.translation - (end + tangent * rest)).norm() < 1e-12);
            // Every sampled centre-line point is on that circle.
            let c = sample_centerline(&g, &q, 11);
            for p in &c.segment1 {
                let d = p.translation - centre;
                if theta.abs() > 1e-3 {
                    assert!((d.norm() - r.abs()).abs() < 1e-12);
                }
            }
            assert!((c.segment1[10].translation - f.tc_t_1e.translation).norm() < 1e-15);
        }
    }

    #[test]
    fn centerline_ends_at_the_frames() {
        let g = ManipulatorGeometry::default();
        let q = Configuration::new(0.3, 0.03, 0.8, 0.2, -1.1, 2.0);
        let f = forward_kinematics(&g, &q);
        let c = sample_centerline(&g, &q, 20);
        assert_eq!(c.segment1.len(), 20);
        assert!((c.segment1[0].translation - f.tc_t_1b.translation).norm() < 1e-15);
        assert!((c.segment2[19].translation - f.tc_t_2e.translation).norm() < 1e-15);
        // Consecutive samples are equally spaced along the arc: chord length is constant.
        let chord = |a: &Pose, b: &Pose| (a.translation - b.translation).norm();
        let first = chord(&c.segment2[0], &c.segment2[1]);
        for w in c.segment2.windows(2) {
            assert!((chord(&w[0], &w[1]) - first).abs() < 1e-15);
        }
    }
}
