"""Levelling an estimated trajectory: the world's up direction from the floor plane (RANSAC over
the keyframes' points), or from gravity when the recording has an IMU, and a world frame with
z up.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from daaam_cli.core.geometry import align_to_up, camera_up_world

_MAX_TILT_DEG = 35.0  # the floor's normal lies within this of the cameras' mean "up"
_MIN_FLOOR_SHARE = 0.03  # of all keyframe points
_PLANE_DIST_M = 0.03


def floor_plane(points_world: np.ndarray, up_prior: np.ndarray, seed: int = 0) -> tuple[np.ndarray, float] | None:
    """(unit up normal n, offset d with n·x + d = 0) of the lowest large plane facing ``up_prior``."""
    import open3d as o3d

    if len(points_world) < 500:
        return None
    o3d.utility.random.seed(seed)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points_world))
    cos_tilt = np.cos(np.radians(_MAX_TILT_DEG))
    best: tuple[float, np.ndarray, float] | None = None
    rest = pcd
    for _ in range(6):
        if len(rest.points) < 300:
            break
        (a, b, c, d), inliers = rest.segment_plane(_PLANE_DIST_M, 3, 500)
        n = np.array([a, b, c])
        norm = np.linalg.norm(n)
        n, d = n / norm, d / norm
        if n @ up_prior < 0:
            n, d = -n, -d
        if n @ up_prior > cos_tilt and len(inliers) > _MIN_FLOOR_SHARE * len(points_world):
            height = -d  # the plane's height along n
            if best is None or height < best[0]:
                best = (height, n, d)
        rest = rest.select_by_index(inliers, invert=True)
    return None if best is None else (best[1], best[2])


def levelling(up_world: np.ndarray) -> np.ndarray:
    """T_level_world: the rotation taking ``up_world`` onto +z (the origin stays at the first camera;
    the map stage finds the floor's height itself)."""
    T = np.eye(4)
    T[:3, :3] = align_to_up(up_world)
    return T


def level(T_world_cam: list[np.ndarray], keyframe_clouds: list[tuple[np.ndarray, Any]],
          gravity_cam: np.ndarray | None = None) -> tuple[np.ndarray, str]:
    """(T_level_world, how "up" was found): keyframe clouds as (T_world_cam, open3d.t cloud in camera)."""
    if gravity_cam is not None:  # gravity is up itself: no plane to look for
        up = -(T_world_cam[0][:3, :3] @ gravity_cam)
        return levelling(up / np.linalg.norm(up)), "IMU gravity"
    up_prior = camera_up_world(np.asarray(T_world_cam))
    pts = [(T[:3, :3] @ c.point.positions.numpy().T).T + T[:3, 3] for T, c in keyframe_clouds
           if len(c.point.positions)]
    points = np.concatenate(pts) if pts else np.zeros((0, 3))
    if len(points) > 200_000:
        points = points[np.random.default_rng(0).choice(len(points), 200_000, replace=False)]
    plane = floor_plane(points, up_prior)
    if plane is None:
        return levelling(up_prior), "the cameras' mean orientation (no floor plane found)"
    return levelling(plane[0]), "the floor plane"
