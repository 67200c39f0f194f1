"""Rigid-transform helpers (numpy only). Quaternions are (w, x, y, z) unless a name says xyzw."""

from __future__ import annotations

import numpy as np


def quat_wxyz_to_matrix(q_wxyz: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions (w, x, y, z) → (..., 3, 3) rotation matrices."""
    q = np.asarray(q_wxyz, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - w * z)
    R[..., 0, 2] = 2 * (x * z + w * y)
    R[..., 1, 0] = 2 * (x * y + w * z)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - w * x)
    R[..., 2, 0] = 2 * (x * z - w * y)
    R[..., 2, 1] = 2 * (y * z + w * x)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def matrix_to_quat_wxyz(R: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices → (..., 4) quaternions (w, x, y, z) with w ≥ 0."""
    from scipy.spatial.transform import Rotation

    R = np.asarray(R, dtype=np.float64)
    xyzw = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_quat()
    wxyz = np.concatenate([xyzw[:, 3:], xyzw[:, :3]], axis=1)
    wxyz *= np.where(wxyz[:, :1] < 0, -1.0, 1.0)
    return wxyz.reshape(R.shape[:-2] + (4,))


def make_T(R: np.ndarray, t_xyz: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t_xyz
    return T


def T_from_pose(position_xyz: np.ndarray, quat_wxyz: np.ndarray) -> np.ndarray:
    return make_T(quat_wxyz_to_matrix(np.asarray(quat_wxyz)), np.asarray(position_xyz, dtype=np.float64))


def invert_T(T: np.ndarray) -> np.ndarray:
    """Inverse of (..., 4, 4) rigid transforms."""
    T = np.asarray(T, dtype=np.float64)
    R = T[..., :3, :3]
    t = T[..., :3, 3]
    out = np.zeros_like(T)
    Rt = np.swapaxes(R, -1, -2)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, t)
    out[..., 3, 3] = 1.0
    return out


def slerp_wxyz(q0: np.ndarray, q1: np.ndarray, alpha: float) -> np.ndarray:
    """Spherical interpolation between unit quaternions, shortest path."""
    q0 = np.asarray(q0, dtype=np.float64)
    q1 = np.asarray(q1, dtype=np.float64)
    dot = float(np.dot(q0, q1))
    if dot < 0.0:
        q1 = -q1
        dot = -dot
    if dot > 0.9995:
        q = q0 + alpha * (q1 - q0)
        return q / np.linalg.norm(q)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    s = np.sin(theta)
    return (np.sin((1 - alpha) * theta) * q0 + np.sin(alpha * theta) * q1) / s


def interpolate_T(T0: np.ndarray, T1: np.ndarray, alpha: float) -> np.ndarray:
    """Interpolate rigid transforms: linear in translation, slerp in rotation."""
    q = slerp_wxyz(matrix_to_quat_wxyz(T0[:3, :3]), matrix_to_quat_wxyz(T1[:3, :3]), alpha)
    t = (1 - alpha) * T0[:3, 3] + alpha * T1[:3, 3]
    return make_T(quat_wxyz_to_matrix(q), t)


def is_rigid(T: np.ndarray, atol: float = 1e-4) -> bool:
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        return False
    R = T[:3, :3]
    return bool(np.allclose(R @ R.T, np.eye(3), atol=atol) and abs(np.linalg.det(R) - 1) < atol
                and np.allclose(T[3], [0, 0, 0, 1], atol=atol))


def horizontal_basis(up_world: np.ndarray) -> np.ndarray:
    """(2, 3) orthonormal axes spanning the plane perpendicular to ``up_world``."""
    up = np.asarray(up_world, dtype=np.float64)
    up = up / np.linalg.norm(up)
    ref = np.array([1.0, 0, 0]) if abs(up[0]) < 0.9 else np.array([0, 1.0, 0])
    e1 = ref - (ref @ up) * up
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(up, e1)
    return np.stack([e1, e2])


def box_corners(lo_xyz: np.ndarray, hi_xyz: np.ndarray) -> np.ndarray:
    """(8, 3) corners of the axis-aligned box [lo, hi]; corner k has bit 2 → x, bit 1 → y, bit 0 → z at hi."""
    lo, hi = np.asarray(lo_xyz, np.float64), np.asarray(hi_xyz, np.float64)
    bits = (np.arange(8)[:, None] >> np.array([2, 1, 0])[None, :]) & 1
    return np.where(bits == 1, hi[None, :], lo[None, :])


def align_to_up(up_world: np.ndarray) -> np.ndarray:
    """(3, 3) rotation R with R @ up_world = +z."""
    up = np.asarray(up_world, dtype=np.float64)
    up = up / np.linalg.norm(up)
    z = np.array([0.0, 0.0, 1.0])
    v = np.cross(up, z)
    s = np.linalg.norm(v)
    c = float(up @ z)
    if s < 1e-9:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx * ((1 - c) / s**2)


def camera_up_world(T_world_cams: np.ndarray) -> np.ndarray:
    """Mean up vector of the cameras: −mean of their y axes in the world (OpenCV y is down)."""
    T = np.asarray(T_world_cams, dtype=np.float64).reshape(-1, 4, 4)
    up = -T[:, :3, 1].mean(axis=0)
    n = float(np.linalg.norm(up))
    if not np.isfinite(n) or n < 1e-9:
        raise ValueError(f"cannot normalise vector {up.tolist()}")
    return up / n
