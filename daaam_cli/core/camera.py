"""Pinhole camera maths: back-projection, projection and point transforms (numpy only).

Conventions: OpenCV camera axes (x right, y down, z forward), pixel centres at integer
coordinates, ``T_world_cam`` maps camera coordinates to world coordinates, depth in metres
with 0 meaning "no reading". Lens distortion is ignored (rectified images are assumed).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from daaam_cli.core.types import CameraIntrinsics


@lru_cache(maxsize=16)
def _ray_grid(fx: float, fy: float, cx: float, cy: float, width: int, height: int,
              stride: int) -> tuple[np.ndarray, np.ndarray]:
    xs = (np.arange(0, width, stride, dtype=np.float32) - np.float32(cx)) / np.float32(fx)
    ys = (np.arange(0, height, stride, dtype=np.float32) - np.float32(cy)) / np.float32(fy)
    x_n, y_n = np.meshgrid(xs, ys)
    x_n.setflags(write=False)
    y_n.setflags(write=False)
    return x_n, y_n


def pixel_rays(intrinsics: CameraIntrinsics, stride: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Normalised image coordinates ``((u - cx) / fx, (v - cy) / fy)`` as two read-only
    (H // stride, W // stride) float32 grids, cached per intrinsics and stride."""
    k = intrinsics
    return _ray_grid(float(k.fx), float(k.fy), float(k.cx), float(k.cy), int(k.width), int(k.height),
                     int(stride))


def _check_depth(depth_m: np.ndarray, intrinsics: CameraIntrinsics) -> None:
    if depth_m.shape != (intrinsics.height, intrinsics.width):
        raise ValueError(f"depth shape {depth_m.shape} does not match intrinsics "
                         f"{intrinsics.height}x{intrinsics.width} (HxW)")


def backproject(depth_m: np.ndarray, intrinsics: CameraIntrinsics, mask: np.ndarray | None = None,
                stride: int = 1, return_pixels: bool = False
                ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Depth image → camera-frame points.

    ``depth_m``: (H, W) metres, 0 / non-finite = invalid. ``mask``: optional (H, W) bool; only
    pixels inside it are used. ``stride``: keep every n-th row and column.
    Returns ``points_cam`` (N, 3) float32 in the camera frame; with ``return_pixels`` also the
    (N, 2) int32 pixel coordinates ``(u, v)`` of the full-resolution image.
    """
    _check_depth(depth_m, intrinsics)
    x_n, y_n = pixel_rays(intrinsics, stride)
    d = depth_m[::stride, ::stride]
    valid = d > 0  # NaN compares False
    if mask is not None:
        valid &= mask[::stride, ::stride].astype(bool, copy=False)
    idx = np.flatnonzero(valid)
    z = d.reshape(-1)[idx].astype(np.float32, copy=False)
    pts = np.empty((idx.size, 3), dtype=np.float32)
    pts[:, 0] = x_n.reshape(-1)[idx] * z
    pts[:, 1] = y_n.reshape(-1)[idx] * z
    pts[:, 2] = z
    if not return_pixels:
        return pts
    w_s = x_n.shape[1]
    uv = np.empty((idx.size, 2), dtype=np.int32)
    uv[:, 0] = (idx % w_s) * stride
    uv[:, 1] = (idx // w_s) * stride
    return pts, uv


def backproject_pixels(depth_m: np.ndarray, intrinsics: CameraIntrinsics, flat_index: np.ndarray) -> np.ndarray:
    """Back-project the pixels at ``flat_index`` (row-major indices into the (H, W) image, all
    with valid depth) → (N, 3) float32 camera-frame points."""
    _check_depth(depth_m, intrinsics)
    x_n, y_n = pixel_rays(intrinsics, 1)
    z = depth_m.reshape(-1)[flat_index].astype(np.float32, copy=False)
    pts = np.empty((z.size, 3), dtype=np.float32)
    pts[:, 0] = x_n.reshape(-1)[flat_index] * z
    pts[:, 1] = y_n.reshape(-1)[flat_index] * z
    pts[:, 2] = z
    return pts


def transform_points(T_a_b: np.ndarray, points_b: np.ndarray) -> np.ndarray:
    """Apply the 4x4 rigid transform ``T_a_b`` to (N, 3) points in frame b → (N, 3) in frame a
    (the input dtype is kept for float32 / float64)."""
    pts = np.asarray(points_b)
    dtype = pts.dtype if pts.dtype in (np.float32, np.float64) else np.float64
    T = np.asarray(T_a_b, dtype=dtype)
    return pts.astype(dtype, copy=False) @ T[:3, :3].T + T[:3, 3]


def project(points_world: np.ndarray, T_world_cam: np.ndarray, intrinsics: CameraIntrinsics
            ) -> tuple[np.ndarray, np.ndarray]:
    """World points (N, 3) → pixel coordinates ``uv`` (N, 2) float64 and camera depth ``z``
    (N,) metres. Points behind the camera (z ≤ 0) get ``uv = NaN``; no image-bounds check
    (use :func:`in_image`)."""
    T = np.asarray(T_world_cam, dtype=np.float64)
    R_cw = T[:3, :3].T
    p_cam = (np.asarray(points_world, dtype=np.float64) - T[:3, 3]) @ R_cw.T
    z = p_cam[:, 2]
    uv = np.full((p_cam.shape[0], 2), np.nan)
    front = z > 1e-9
    uv[front, 0] = intrinsics.fx * p_cam[front, 0] / z[front] + intrinsics.cx
    uv[front, 1] = intrinsics.fy * p_cam[front, 1] / z[front] + intrinsics.cy
    return uv, z


def in_image(uv: np.ndarray, intrinsics: CameraIntrinsics, margin_px: float = 0.0) -> np.ndarray:
    """(N,) bool: pixel coordinates that round to a pixel inside the image (NaN → False)."""
    u, v = uv[:, 0], uv[:, 1]
    with np.errstate(invalid="ignore"):
        return ((u >= -0.5 + margin_px) & (u < intrinsics.width - 0.5 - margin_px)
                & (v >= -0.5 + margin_px) & (v < intrinsics.height - 0.5 - margin_px))
