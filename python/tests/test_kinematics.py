"""The numpy model's pose algebra (the forward kinematics is checked against the Rust IK's
solution in test_client)."""

import numpy as np

from ctwin import kinematics as kin


def test_quaternions_and_rotation_vectors_round_trip():
    rng = np.random.default_rng(1)
    for _ in range(50):
        w = rng.normal(size=3)
        w *= rng.uniform(0, 3.1) / np.linalg.norm(w)
        r = kin.exp_so3(w)
        np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(kin.log_so3(r), w, atol=1e-9)
        np.testing.assert_allclose(kin.quat_to_matrix(kin.matrix_to_quat(r)), r, atol=1e-12)


def test_a_straight_arm_reaches_along_its_axis_and_the_jacobian_matches_differences():
    g = {"segment1_length": 0.05, "rigid_link_length": 0.01, "segment2_length": 0.03, "tip_offset": 0.005}
    tip = kin.forward(g, [0.3, 0.02, 0.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(tip[:3, 3], [0, 0, 0.02 + 0.095], atol=1e-15)
    q = np.array([0.2, 0.03, 0.7, 0.4, -0.5, 1.2])
    j = kin.jacobian(g, q)
    dq = np.array([1e-5, -2e-6, 3e-5, -1e-5, 2e-5, 1e-5])
    a, b = kin.forward(g, q), kin.forward(g, q + dq)
    np.testing.assert_allclose(b[:3, 3] - a[:3, 3], j[:3] @ dq, atol=1e-9)
    np.testing.assert_allclose(kin.log_so3(b[:3, :3] @ a[:3, :3].T), j[3:] @ dq, atol=1e-9)
