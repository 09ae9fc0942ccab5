"""Poses and the constant-curvature model in numpy, for controllers written in Python.

The same model as ``controller::kinematics`` (paper eq. 4): ``tc_T_tip = Rz(φ) Tz(d) ·
seg(L1, θ1, δ1) · Tz(link) · seg(L2, θ2, δ2) · Tz(tip)``, where a segment of length ``L`` bent
by ``θ`` in the plane at ``δ`` ends at ``L [cos δ (1 − cos θ)/θ, sin δ (1 − cos θ)/θ, sin θ/θ]``
rotated by ``Rz(δ) Ry(θ) Rz(−δ)``. Poses are 4×4 matrices here and ``[x, y, z, qx, qy, qz,
qw]`` on the wire; SI units.
"""

from __future__ import annotations

import numpy as np


def quat_to_matrix(q) -> np.ndarray:
    """Rotation matrix of a unit quaternion ``[qx, qy, qz, qw]``."""
    x, y, z, w = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat(r) -> np.ndarray:
    """``[qx, qy, qz, qw]`` (``qw ≥ 0``) of a rotation matrix."""
    r = np.asarray(r, dtype=float)
    t = np.trace(r)
    if t > 0:
        s = 2.0 * np.sqrt(1.0 + t)
        q = [(r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, 0.25 * s]
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k])
        q = [0.0, 0.0, 0.0, (r[k, j] - r[j, k]) / s]
        q[i] = 0.25 * s
        q[j] = (r[j, i] + r[i, j]) / s
        q[k] = (r[k, i] + r[i, k]) / s
    q = np.array(q)
    return q if q[3] >= 0 else -q


def pose_matrix(p7) -> np.ndarray:
    """4×4 from ``[x, y, z, qx, qy, qz, qw]``."""
    p7 = np.asarray(p7, dtype=float)
    m = np.eye(4)
    m[:3, :3] = quat_to_matrix(p7[3:])
    m[:3, 3] = p7[:3]
    return m


def pose7(m) -> np.ndarray:
    """``[x, y, z, qx, qy, qz, qw]`` from a 4×4."""
    m = np.asarray(m, dtype=float)
    return np.concatenate([m[:3, 3], matrix_to_quat(m[:3, :3])])


def log_so3(r) -> np.ndarray:
    """The rotation vector (rad) of a rotation matrix."""
    cos = np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0)
    angle = np.arccos(cos)
    v = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    if angle < 1e-9:
        return 0.5 * v
    if np.pi - angle < 1e-6:
        # Near π: the axis from the symmetric part.
        axis = np.sqrt(np.maximum((np.diag(r) + 1.0) / 2.0, 0.0))
        i = int(np.argmax(axis))
        axis = (r[:, i] + np.eye(3)[:, i]) / np.sqrt(2.0 * (1.0 + r[i, i]))
        return angle * axis
    return angle / (2.0 * np.sin(angle)) * v


def exp_so3(w) -> np.ndarray:
    """The rotation matrix of a rotation vector (rad)."""
    w = np.asarray(w, dtype=float)
    angle = np.linalg.norm(w)
    if angle < 1e-12:
        return np.eye(3)
    k = w / angle
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * kx + (1 - np.cos(angle)) * kx @ kx


def pose_error(goal, current) -> tuple:
    """Position error (m) and orientation error (rad) of 4×4 ``current`` against ``goal``:
    ``(|p_goal − p|, angle(R_goal Rᵀ))``."""
    dp = np.linalg.norm(goal[:3, 3] - current[:3, 3])
    return dp, float(np.linalg.norm(log_so3(goal[:3, :3] @ current[:3, :3].T)))


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s, 0], [0, 1, 0, 0], [-s, 0, c, 0], [0, 0, 0, 1.0]])


def _tz(d):
    m = np.eye(4)
    m[2, 3] = d
    return m


def segment_pose(length, theta, delta) -> np.ndarray:
    """``tb_T_te`` of one constant-curvature segment."""
    # (1 − cos θ)/θ and sin θ/θ without dividing by zero at θ = 0.
    f1 = 0.5 * theta * np.sinc(theta / (2 * np.pi)) ** 2
    f2 = np.sinc(theta / np.pi)
    m = _rz(delta) @ _ry(theta) @ _rz(-delta)
    m[:3, 3] = length * np.array([np.cos(delta) * f1, np.sin(delta) * f1, f2])
    return m


def forward(geometry: dict, q) -> np.ndarray:
    """``tc_T_tip`` (4×4) of ψ = ``q`` for the lengths of a reset answer's ``geometry``."""
    phi, d, t1, d1, t2, d2 = q
    g = geometry
    return (
        _rz(phi)
        @ _tz(d)
        @ segment_pose(g["segment1_length"], t1, d1)
        @ _tz(g["rigid_link_length"])
        @ segment_pose(g["segment2_length"], t2, d2)
        @ _tz(g["tip_offset"])
    )


def jacobian(geometry: dict, q, step: float = 1e-6) -> np.ndarray:
    """The 6×6 Jacobian of ``[p; rotation vector]`` of ``tc_T_tip`` in ``{tc}`` by central
    differences."""
    q = np.asarray(q, dtype=float)
    j = np.zeros((6, 6))
    for i in range(6):
        dq = np.zeros(6)
        dq[i] = step
        a, b = forward(geometry, q + dq), forward(geometry, q - dq)
        j[:3, i] = (a[:3, 3] - b[:3, 3]) / (2 * step)
        j[3:, i] = log_so3(a[:3, :3] @ b[:3, :3].T) / (2 * step)
    return j
