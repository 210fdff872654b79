"""Rigid-body transforms (SI, right-handed). Rotations act on column vectors: p_a = R_ab p_b."""
from __future__ import annotations

import numpy as np

from ._validate import array


def skew(r) -> np.ndarray:
    """S(r) with S(r) f = r x f."""
    x, y, z = array("r", r, (3,))
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def rot_x(angle_rad: float) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(angle_rad: float) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, 0, s], [0, 1.0, 0], [-s, 0, c]])


def rot_z(angle_rad: float) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def rot_axis(axis, angle_rad: float) -> np.ndarray:
    """Rotation about a unit axis (Rodrigues)."""
    a = array("axis", axis, (3,))
    n = np.linalg.norm(a)
    if n < 1e-12:
        raise ValueError("axis: zero-length axis")
    a = a / n
    K = skew(a)
    return np.eye(3) + np.sin(angle_rad) * K + (1 - np.cos(angle_rad)) * (K @ K)


def rpy_to_matrix(rpy) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = array("rpy", rpy, (3,))
    return rot_z(y) @ rot_y(p) @ rot_x(r)


def matrix_to_rpy(R) -> np.ndarray:
    """Inverse of rpy_to_matrix (pitch in [-pi/2, pi/2])."""
    R = array("R", R, (3, 3))
    pitch = np.arcsin(np.clip(-R[2, 0], -1.0, 1.0))
    if abs(np.cos(pitch)) > 1e-9:
        roll = np.arctan2(R[2, 1], R[2, 2])
        yaw = np.arctan2(R[1, 0], R[0, 0])
    else:  # gimbal lock: put everything into yaw
        roll = 0.0
        yaw = np.arctan2(-R[0, 1], R[1, 1])
    return np.array([roll, pitch, yaw])


def quat_to_matrix(wxyz) -> np.ndarray:
    """Unit quaternion (w, x, y, z) (MuJoCo order; normalised here) to a rotation matrix."""
    q = array("quat", wxyz, (4,))
    n = np.linalg.norm(q)
    if n < 1e-12:
        raise ValueError("quat: zero quaternion")
    w, x, y, z = q / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def make_transform(R=None, p=None) -> np.ndarray:
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = array("R", R, (3, 3))
    if p is not None:
        T[:3, 3] = array("p", p, (3,))
    return T


def invert_transform(T) -> np.ndarray:
    T = array("T", T, (4, 4))
    out = np.eye(4)
    out[:3, :3] = T[:3, :3].T
    out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return out


def dh_transform(alpha: float, a: float, theta: float, d: float) -> np.ndarray:
    """Classical DH (SynGrasp SGDHMatrix): A = Rz(theta) Tz(d) Tx(a) Rx(alpha)."""
    ca, sa, ct, st = np.cos(alpha), np.sin(alpha), np.cos(theta), np.sin(theta)
    return np.array([
        [ct, -st * ca, st * sa, a * ct],
        [st, ct * ca, -ct * sa, a * st],
        [0.0, sa, ca, d],
        [0.0, 0.0, 0.0, 1.0],
    ])


def mean_rotation(Rs) -> np.ndarray:
    """Chordal L2 mean of rotations (n x 3 x 3): the SO(3) projection of their average."""
    Rs = array("Rs", Rs, (None, 3, 3))
    if Rs.shape[0] == 0:
        raise ValueError("Rs: need at least one rotation")
    U, _, Vt = np.linalg.svd(Rs.mean(axis=0))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt
