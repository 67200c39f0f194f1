"""Test helper: read the 7-Scenes redkitchen frames (../shared/data/7scenes_redkitchen_tsdf)
straight into :class:`RGBDFrame` objects, without the ingest stage.

Layout: ``frames/frame-XXXXXX.{color.jpg,depth.png,pose.txt}`` (depth uint16 mm, 0 and
65535 invalid; pose 4x4 camera-to-world), ``camera-intrinsics.txt`` (3x3) and
``gravity-direction.txt`` (gravity in the world frame; the world is roughly y-down).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from daaam_cli.core.types import CameraIntrinsics, RGBDFrame

FRAME_PERIOD_NS = 33_333_333  # ~30 Hz, the folder has no stamps


def intrinsics_7scenes(root: Path, width: int = 640, height: int = 480) -> CameraIntrinsics:
    K = np.loadtxt(root / "camera-intrinsics.txt")
    return CameraIntrinsics(fx=float(K[0, 0]), fy=float(K[1, 1]), cx=float(K[0, 2]), cy=float(K[1, 2]),
                            width=width, height=height)


def up_world_7scenes(root: Path) -> np.ndarray:
    """Unit up vector in the world frame: −gravity."""
    g = np.loadtxt(root / "gravity-direction.txt").reshape(3)
    return -g / np.linalg.norm(g)


def load_frame(root: Path, index: int, intrinsics: CameraIntrinsics | None = None) -> RGBDFrame:
    import cv2

    base = root / "frames" / f"frame-{index:06d}"
    bgr = cv2.imread(str(base) + ".color.jpg", cv2.IMREAD_COLOR)
    depth_raw = cv2.imread(str(base) + ".depth.png", cv2.IMREAD_UNCHANGED)
    if bgr is None or depth_raw is None:
        raise FileNotFoundError(f"7-Scenes frame {index} not found under {root / 'frames'}")
    depth = depth_raw.astype(np.float32) * np.float32(1e-3)
    depth[(depth_raw == 0) | (depth_raw == 65535)] = 0.0
    T = np.loadtxt(str(base) + ".pose.txt").reshape(4, 4)
    K = intrinsics or intrinsics_7scenes(root, depth.shape[1], depth.shape[0])
    return RGBDFrame(index=index, stamp_ns=index * FRAME_PERIOD_NS, T_world_cam=T, intrinsics=K,
                     rgb=np.ascontiguousarray(bgr[:, :, ::-1]), depth_m=depth)


def load_frames(root: Path, indices: range | list[int]) -> list[RGBDFrame]:
    K = intrinsics_7scenes(root)
    return [load_frame(root, i, K) for i in indices]
