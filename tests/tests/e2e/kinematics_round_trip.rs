//! End to end through the public API: a configuration's tip pose, handed to the IK from the
//! command line's default start, comes back as a configuration with the same tip pose.

use ctwin_controller::kinematics::{
    Configuration, IkOptions, ManipulatorGeometry, forward_kinematics, solve_ik,
};

#[test]
fn fk_then_ik_returns_the_same_tip_pose() {
    let g = ManipulatorGeometry::default();
    let start = Configuration::default_start();
    for (i, q) in [
        Configuration::new(0.2, 0.03, 0.6, 0.4, 1.0, -1.2),
        Configuration::new(-1.0, 0.07, -0.9, 2.0, 0.3, 0.1),
        Configuration::new(2.5, 0.01, 1.5, -2.5, -1.8, 2.9),
    ]
    .iter()
    .enumerate()
    {
        let target = forward_kinematics(&g, q).tc_t_tip;
        let s = solve_ik(&g, &target, &start, &IkOptions::default()).unwrap();
        assert!(s.converged(), "case {i}: {s:?}");
        let reached = forward_kinematics(&g, &s.configuration).tc_t_tip;
        assert!(
            (reached.translation - target.translation).norm() < 1e-8,
            "case {i}"
        );
        assert!(
            ctwin_geometry::pose::angle_error(&reached.rotation, &target.rotation).norm() < 1e-7
        );
    }
}
