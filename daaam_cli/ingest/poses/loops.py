"""Keyframes and loop closure: an appearance descriptor per keyframe, candidates near the
current estimate that look alike, and a two-step geometric check that turns a candidate into a
relative-pose constraint: point-to-plane ICP between the keyframes' point clouds (coarse to fine),
then dense RGB-D odometry (depth + intensity) between their images from the ICP result. The two
must agree; ICP alone slides along planar structure.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from daaam_cli.ingest.poses.config import PoseEstimateConfig

_THUMB = (32, 24)  # descriptor thumbnail, pixels
_CLOUD_VOXEL_M = 0.03


@dataclass
class Keyframe:
    frame: int  # index among the ingested frames
    T_odom: np.ndarray  # tracked camera → world
    cloud: Any  # open3d.t PointCloud in the camera frame (voxel-downsampled, with normals)
    descriptor: np.ndarray  # zero-mean, unit-norm grey thumbnail
    segment: int  # tracking segment (a new one after tracking was lost)
    grey: np.ndarray  # (h, w) uint8 at the tracker's resolution
    depth_mm: np.ndarray  # (h, w) uint16


@dataclass
class LoopClosure:
    a: int  # keyframe indices (a older than b)
    b: int
    T_a_b: np.ndarray  # pose of keyframe b in keyframe a's camera frame
    fitness: float
    rmse_m: float


def descriptor(rgb: np.ndarray) -> np.ndarray:
    """Zero-mean, unit-norm grey thumbnail with its gradients normalised out of lighting."""
    import cv2

    grey = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    small = cv2.resize(grey, _THUMB, interpolation=cv2.INTER_AREA).astype(np.float32).ravel()
    small -= small.mean()
    norm = float(np.linalg.norm(small))
    return small / norm if norm > 1e-6 else small


def keyframe_cloud(depth_m: np.ndarray, K: np.ndarray, depth_max_m: float) -> Any:
    """A voxel-downsampled point cloud with normals from a (scaled) depth image."""
    import open3d as o3d
    import open3d.core as o3c

    img = o3d.t.geometry.Image(o3c.Tensor(np.ascontiguousarray(depth_m, dtype=np.float32)))
    pcd = o3d.t.geometry.PointCloud.create_from_depth_image(
        img, o3c.Tensor(K, o3c.float64), depth_scale=1.0, depth_max=depth_max_m)
    pcd = pcd.voxel_down_sample(_CLOUD_VOXEL_M)
    if len(pcd.point.positions) >= 30:
        pcd.estimate_normals(max_nn=20, radius=3 * _CLOUD_VOXEL_M)
    return pcd


def is_new_keyframe(cfg: PoseEstimateConfig, T_last: np.ndarray, T: np.ndarray, frames_since: int) -> bool:
    rel = np.linalg.inv(T_last) @ T
    angle = np.degrees(np.arccos(np.clip((np.trace(rel[:3, :3]) - 1) / 2, -1.0, 1.0)))
    return bool(np.linalg.norm(rel[:3, 3]) > cfg.keyframe_translation_m or angle > cfg.keyframe_rotation_deg
                or frames_since >= cfg.keyframe_max_frames)


def candidates(cfg: PoseEstimateConfig, keyframes: list[Keyframe], new: Keyframe,
               T_new: np.ndarray, T_of: list[np.ndarray]) -> list[int]:
    """Older keyframes near ``T_new`` that look like ``new``, most alike first."""
    cos_max = np.cos(np.radians(cfg.loop_max_angle_deg))
    scored = []
    for i, kf in enumerate(keyframes):
        if new.frame - kf.frame < cfg.loop_min_gap_frames:
            continue
        T = T_of[i]
        near = np.linalg.norm(T[:3, 3] - T_new[:3, 3]) < cfg.loop_radius_m
        if (near or kf.segment != new.segment) and float(T[:3, 2] @ T_new[:3, 2]) > cos_max:
            scored.append((float(kf.descriptor @ new.descriptor), i))
    scored.sort(reverse=True)
    return [i for _, i in scored[:cfg.loop_candidates]]


def _rgbd(kf: Keyframe) -> Any:
    import open3d as o3d
    import open3d.core as o3c

    grey3 = np.ascontiguousarray(np.repeat(kf.grey[:, :, None], 3, axis=2))
    return o3d.t.geometry.RGBDImage(o3d.t.geometry.Image(o3c.Tensor(grey3)),
                                    o3d.t.geometry.Image(o3c.Tensor(kf.depth_mm)))


def verify(cfg: PoseEstimateConfig, a: Keyframe, b: Keyframe, T_a_b_guess: np.ndarray,
           K: np.ndarray) -> LoopClosure | None:
    """T_a_b by ICP, refined by RGB-D odometry; None when either fails or they disagree."""
    import open3d as o3d
    import open3d.core as o3c

    reg = o3d.t.pipelines.registration
    if len(a.cloud.point.positions) < 100 or len(b.cloud.point.positions) < 100 or "normals" not in a.cloud.point:
        return None
    icp = reg.multi_scale_icp(
        b.cloud, a.cloud, o3d.utility.DoubleVector([_CLOUD_VOXEL_M * 2, _CLOUD_VOXEL_M]),
        [reg.ICPConvergenceCriteria(max_iteration=30), reg.ICPConvergenceCriteria(max_iteration=15)],
        o3d.utility.DoubleVector([0.15, 0.05]), o3c.Tensor(T_a_b_guess), reg.TransformationEstimationPointToPlane())
    if float(icp.fitness) < cfg.loop_min_fitness or float(icp.inlier_rmse) > cfg.loop_max_rmse_m:
        return None
    odo = o3d.t.pipelines.odometry
    try:
        dense = odo.rgbd_odometry_multi_scale(
            _rgbd(b), _rgbd(a), o3c.Tensor(K, o3c.float64), icp.transformation, 1000.0, cfg.depth_max_m,
            [odo.OdometryConvergenceCriteria(k) for k in (20, 10, 5)], odo.Method.Hybrid)
    except RuntimeError:  # a singular system: the images do not overlap enough
        return None
    T = dense.transformation.numpy()
    if (float(dense.fitness) < cfg.loop_min_fitness * 0.75 or not np.all(np.isfinite(T))
            or np.linalg.norm(T[:3, 3] - icp.transformation.numpy()[:3, 3]) > cfg.loop_agreement_m):
        return None
    return LoopClosure(-1, -1, T, float(dense.fitness), float(dense.inlier_rmse))
