"""Frame-to-model RGB-D tracking: each frame is aligned to a raycast of a local TSDF model
(open3d's tensor dense-SLAM ``Model``, point-to-plane + photometric), then integrated into it.

The model is local: when its block capacity is nearly used up, or after a lost stretch, it
restarts at the current pose, so memory stays bounded however long the recording is.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from daaam_cli.ingest.poses.config import PoseEstimateConfig

_DEPTH_SCALE = 1000.0  # depth units per metre in the model's input frames (uint16 millimetres)


@dataclass
class TrackResult:
    """The pose of one frame as tracked (camera → world of the first frame), or a failure."""

    T_world_cam: np.ndarray | None  # None: tracking failed for this frame
    fitness: float  # share of pixels with a model correspondence (1.0 for the first frame of a model)
    restarted: bool = False  # the local model restarted at this frame
    new_segment: bool = False  # … after tracking was lost: this frame's pose is the last good one's


def scaled_intrinsics(K: np.ndarray, scale: float) -> np.ndarray:
    """K for an image resized by ``scale`` (pixel centres kept)."""
    Ks = np.asarray(K, dtype=np.float64).copy()
    Ks[0, 0] *= scale
    Ks[1, 1] *= scale
    Ks[0, 2] = (Ks[0, 2] + 0.5) * scale - 0.5
    Ks[1, 2] = (Ks[1, 2] + 0.5) * scale - 0.5
    return Ks


def resize_rgbd(rgb: np.ndarray, depth_m: np.ndarray, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """Colour by area averaging, depth by nearest neighbour (no mixed depths at edges)."""
    import cv2

    if scale == 1.0:
        return rgb, depth_m
    h, w = depth_m.shape
    size = (max(1, round(w * scale)), max(1, round(h * scale)))
    return (cv2.resize(rgb, size, interpolation=cv2.INTER_AREA),
            cv2.resize(depth_m, size, interpolation=cv2.INTER_NEAREST))


class FrameToModelTracker:
    """Tracks frames of one camera against a local TSDF model (see the module docstring)."""

    def __init__(self, cfg: PoseEstimateConfig, K: np.ndarray, width: int, height: int):
        import open3d as o3d
        import open3d.core as o3c

        # The dense-SLAM kernels report buffer reallocations on every frame at Info/Warning.
        o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)

        self.cfg = cfg
        self.K = scaled_intrinsics(K, cfg.resolution_scale)
        self.width = max(1, round(width * cfg.resolution_scale))
        self.height = max(1, round(height * cfg.resolution_scale))
        self._device = o3c.Device("CPU:0")
        self._K = o3c.Tensor(self.K, o3c.float64)
        self._model: Any = None
        self._frames_in_model = 0
        self._lost = 0
        self._since_update = 0
        self.T_world_cam = np.eye(4)  # the last good pose
        self.T_world_raycast = np.eye(4)  # where the model frame tracked against was rendered
        self.restarts = 0

    def _restart(self) -> None:
        import open3d as o3d
        import open3d.core as o3c

        slam = o3d.t.pipelines.slam
        self._model = slam.Model(self.cfg.voxel_size_m, 16, self.cfg.model_blocks,
                                 o3c.Tensor(self.T_world_cam), self._device)
        self._input = slam.Frame(self.height, self.width, self._K, self._device)
        self._raycast = slam.Frame(self.height, self.width, self._K, self._device)
        self._frames_in_model = 0
        self.restarts += 1

    def _set_input(self, rgb: np.ndarray, depth_m: np.ndarray) -> None:
        import open3d as o3d
        import open3d.core as o3c

        rgb_s, depth_s = resize_rgbd(rgb, depth_m, self.cfg.resolution_scale)
        # The model takes depth in millimetres (uint16) with uint8 colour, or float with float.
        depth_mm = np.clip(np.rint(depth_s * 1000.0), 0, 65534).astype(np.uint16)
        self._input.set_data_from_image("depth", o3d.t.geometry.Image(o3c.Tensor(depth_mm)))
        self._input.set_data_from_image("color", o3d.t.geometry.Image(o3c.Tensor(np.ascontiguousarray(rgb_s))))

    def _integrate(self) -> None:
        import open3d.core as o3c

        cfg = self.cfg
        self._model.update_frame_pose(self._frames_in_model, o3c.Tensor(self.T_world_cam))
        self._model.integrate(self._input, _DEPTH_SCALE, cfg.depth_max_m, 8.0)
        self._model.synthesize_model_frame(self._raycast, _DEPTH_SCALE, 0.1, cfg.depth_max_m, 8.0, False)
        self.T_world_raycast = self.T_world_cam.copy()
        self._frames_in_model += 1

    def _nearly_full(self) -> bool:
        return int(self._model.voxel_grid.hashmap().size()) > 0.9 * self.cfg.model_blocks

    def track(self, rgb: np.ndarray, depth_m: np.ndarray) -> TrackResult:
        """Pose of this frame (float32 depth in metres, 0 = invalid)."""
        cfg = self.cfg
        if self._model is None or self._lost >= cfg.max_lost_frames:
            # The first frame, or lost for long: a new model, and a new segment whose frames are
            # placed relative to the last good pose (the motion while lost is unknown).
            first = self._model is None
            self._restart()
            self._lost = 0
            self._set_input(rgb, depth_m)
            self._integrate()
            return TrackResult(self.T_world_cam.copy(), 1.0, restarted=True, new_segment=not first)
        self._set_input(rgb, depth_m)
        try:
            res = self._model.track_frame_to_model(self._input, self._raycast, _DEPTH_SCALE, cfg.depth_max_m,
                                                   cfg.depth_diff_m)
        except RuntimeError:  # a singular system: too few correspondences
            return self._failed(0.0)
        # The raycast was rendered at T_world_raycast (up to model_update_every frames ago).
        T = self.T_world_raycast @ res.transformation.numpy()
        fitness = float(res.fitness)
        step = np.linalg.norm(T[:3, 3] - self.T_world_cam[:3, 3])
        if fitness < cfg.min_fitness or not np.all(np.isfinite(T)) or step > cfg.max_step_m * (1 + self._lost):
            return self._failed(fitness)
        self.T_world_cam = T
        self._lost = 0
        restarted = self._nearly_full()
        if restarted:  # tracked against the full model; the new one starts from this frame's pose
            self._restart()
            self._set_input(rgb, depth_m)
        self._since_update += 1
        if restarted or self._since_update >= cfg.model_update_every:
            self._integrate()
            self._since_update = 0
        return TrackResult(self.T_world_cam.copy(), fitness, restarted)

    def _failed(self, fitness: float) -> TrackResult:
        self._lost += 1
        return TrackResult(None, fitness)
