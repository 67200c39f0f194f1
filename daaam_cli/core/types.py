"""Plain data types shared by every stage (numpy arrays, no IO)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics in pixels (OpenCV convention, origin at the top-left pixel centre)."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    distortion: tuple[float, ...] = ()

    @property
    def K(self) -> np.ndarray:  # noqa: N802 - conventional name
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


@dataclass
class RGBDFrame:
    """One synchronised frame.

    ``rgb``: (H, W, 3) uint8 in RGB order. ``depth_m``: (H, W) float32 metres, 0 = invalid.
    ``T_world_cam``: (4, 4) float64 camera-to-world, OpenCV camera axes (x right, y down,
    z forward).
    """

    index: int
    stamp_ns: int
    T_world_cam: np.ndarray
    intrinsics: CameraIntrinsics
    rgb: np.ndarray
    depth_m: np.ndarray
    extras: dict[str, np.ndarray] = field(default_factory=dict)
