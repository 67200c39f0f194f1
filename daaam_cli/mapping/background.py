"""The background volume: a world-frame TSDF of everything that is not a fragment (paper §3D).

Wraps open3d's tensor ``VoxelBlockGrid`` (TSDF + weight + colour). Each frame's depth is
integrated with the fragment pixels masked out (depth set to 0 there, so neither surface nor
free space is written for them). The legacy ``ScalableTSDFVolume`` is not used: in open3d
0.20 it integrates nothing.

open3d is imported when a volume is built, never at module import, so the CLI stays light.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from daaam_cli.core.config_fields import doc
from daaam_cli.core.types import CameraIntrinsics, RGBDFrame


@dataclass
class BackgroundConfig:
    """The background TSDF volume."""

    voxel_size_m: float = field(default=0.05, metadata=doc("TSDF voxel size, metres."))
    depth_min_m: float = field(default=0.1, metadata=doc("Depth readings below this are not integrated, metres."))
    depth_max_m: float = field(default=4.0, metadata=doc("Depth readings beyond this are not integrated, metres."))
    trunc_voxel_multiplier: float = field(default=4.0, metadata=doc(
        "TSDF truncation distance in voxels."))
    block_resolution: int = field(default=8, metadata=doc("Voxels per block side of the hash grid."))
    initial_block_count: int = field(default=2000, metadata=doc(
        "Initial hash-map capacity in blocks (it grows as needed)."))
    exclude_dilate_px: int = field(default=2, metadata=doc(
        "Fragment masks are dilated by this many pixels before their depth is removed, so mask "
        "edges that miss the object do not leave object surface in the background."))
    min_weight: float = field(default=3.0, metadata=doc(
        "Minimum integration weight (number of observations) of a voxel for surface and mesh "
        "extraction."))


@dataclass
class SurfacePoints:
    """Zero-crossing points of the TSDF (world frame)."""

    points_xyz: np.ndarray  # (N, 3) float32
    normals_xyz: np.ndarray  # (N, 3) float32, unit, pointing out of the surface (towards free space)
    colors_rgb: np.ndarray  # (N, 3) float32 in [0, 1]

    def __len__(self) -> int:
        return int(self.points_xyz.shape[0])


def _dilate(mask: np.ndarray, px: int) -> np.ndarray:
    if px <= 0:
        return mask
    import cv2

    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * px + 1, 2 * px + 1))
    return cv2.dilate(mask.astype(np.uint8), kernel).astype(bool)


class BackgroundVolume:
    """World-frame TSDF of the background.

    ``integrate`` costs ≈ 5–10 ms per 640×480 frame at 5 cm on one CPU core. open3d runs it
    with OpenMP threads: set ``OMP_NUM_THREADS`` (the CLI sets 1 unless it is set) before
    open3d is first imported; with 2 threads on 2 loaded cores it was 4× slower (57 vs 14 ms).
    """

    def __init__(self, config: BackgroundConfig | None = None) -> None:
        import open3d as o3d
        import open3d.core as o3c

        self.config = cfg = config or BackgroundConfig()
        self._o3d = o3d
        self._o3c = o3c
        self._device = o3c.Device("CPU:0")
        self._vbg = o3d.t.geometry.VoxelBlockGrid(
            attr_names=("tsdf", "weight", "color"),
            attr_dtypes=(o3c.float32, o3c.float32, o3c.float32),
            attr_channels=((1), (1), (3)),
            voxel_size=float(cfg.voxel_size_m),
            block_resolution=int(cfg.block_resolution),
            block_count=int(cfg.initial_block_count),
            device=self._device,
        )
        self._intr_cache: tuple[CameraIntrinsics, Any] | None = None
        self.num_frames = 0

    @property
    def voxel_grid(self) -> Any:
        """The underlying ``open3d.t.geometry.VoxelBlockGrid``."""
        return self._vbg

    @property
    def num_blocks(self) -> int:
        return int(self._vbg.hashmap().size())

    @property
    def num_voxels_allocated(self) -> int:
        return self.num_blocks * self.config.block_resolution ** 3

    def _intrinsic_tensor(self, intrinsics: CameraIntrinsics) -> Any:
        if self._intr_cache is None or self._intr_cache[0] != intrinsics:
            self._intr_cache = (intrinsics, self._o3c.Tensor(intrinsics.K, self._o3c.float64))
        return self._intr_cache[1]

    def integrate(self, frame: RGBDFrame, exclude_mask: np.ndarray | None = None) -> bool:
        """Fuse one frame. ``exclude_mask`` (H, W) bool marks fragment pixels to leave out.

        Returns False (and integrates nothing) when the frame has no usable depth.
        """
        cfg = self.config
        o3d, o3c = self._o3d, self._o3c
        depth = np.asarray(frame.depth_m, dtype=np.float32)
        invalid = ~((depth >= cfg.depth_min_m) & (depth <= cfg.depth_max_m))
        if exclude_mask is not None:
            if exclude_mask.shape != depth.shape:
                raise ValueError(f"exclude_mask shape {exclude_mask.shape} does not match depth {depth.shape}")
            invalid |= _dilate(exclude_mask, cfg.exclude_dilate_px)
        if invalid.all():
            return False
        depth = np.where(invalid, np.float32(0.0), depth)
        rgb = np.ascontiguousarray(frame.rgb, dtype=np.uint8)
        color = rgb.astype(np.float32) * np.float32(1.0 / 255.0)
        depth_img = o3d.t.geometry.Image(o3c.Tensor(depth))
        color_img = o3d.t.geometry.Image(o3c.Tensor(color))
        intr = self._intrinsic_tensor(frame.intrinsics)
        T_cam_world = np.linalg.inv(np.asarray(frame.T_world_cam, dtype=np.float64))
        extr = o3c.Tensor(T_cam_world, o3c.float64)
        blocks = self._vbg.compute_unique_block_coordinates(
            depth_img, intr, extr, 1.0, float(cfg.depth_max_m), float(cfg.trunc_voxel_multiplier))
        self._vbg.integrate(blocks, depth_img, color_img, intr, intr, extr, 1.0, float(cfg.depth_max_m),
                            float(cfg.trunc_voxel_multiplier))
        self.num_frames += 1
        return True

    def extract_mesh(self, min_weight: float | None = None) -> Any:
        """The background surface as a legacy ``open3d.geometry.TriangleMesh`` (world frame,
        vertex colours in [0, 1]) ready for ``o3d.io.write_triangle_mesh``."""
        w = self.config.min_weight if min_weight is None else min_weight
        if self.num_blocks == 0:
            return self._o3d.geometry.TriangleMesh()
        return self._vbg.extract_triangle_mesh(float(w)).to_legacy()

    def extract_points(self, min_weight: float | None = None) -> SurfacePoints:
        """TSDF zero-crossing points with normals (from the TSDF gradient) and colours."""
        w = self.config.min_weight if min_weight is None else min_weight
        if self.num_blocks == 0:
            z = np.zeros((0, 3), dtype=np.float32)
            return SurfacePoints(z, z.copy(), z.copy())
        pc = self._vbg.extract_point_cloud(float(w))
        pts = pc.point.positions.numpy().astype(np.float32, copy=False)
        n = pts.shape[0]
        normals = (pc.point.normals.numpy() if "normals" in pc.point else np.zeros((n, 3))).astype(np.float32)
        norm = np.linalg.norm(normals, axis=1, keepdims=True)
        normals = np.where(norm > 1e-6, normals / np.maximum(norm, 1e-12), 0.0).astype(np.float32)
        colors = (pc.point.colors.numpy() if "colors" in pc.point else np.zeros((n, 3))).astype(np.float32)
        return SurfacePoints(pts, normals, np.clip(colors, 0.0, 1.0))

    def observed_voxels(self, min_weight: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """All voxels observed at least ``min_weight`` times: centres (N, 3) float32 world,
        TSDF values (N,) float32 in [-1, 1] (positive = in front of a surface, i.e. free),
        weights (N,) float32. Only voxels within the truncation band of some surface exist."""
        if self.num_blocks == 0:
            return np.zeros((0, 3), np.float32), np.zeros(0, np.float32), np.zeros(0, np.float32)
        coords, flat_idx = self._vbg.voxel_coordinates_and_flattened_indices()
        tsdf = self._vbg.attribute("tsdf").reshape((-1,))
        weight = self._vbg.attribute("weight").reshape((-1,))
        idx = flat_idx.to(self._o3c.int64)
        w = weight[idx].numpy()
        keep = w >= min_weight
        return (coords.numpy()[keep].astype(np.float32), tsdf[idx].numpy()[keep].astype(np.float32),
                w[keep].astype(np.float32))

    def query_tsdf(self, points_xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """TSDF value (normalised by the truncation, positive in front of surfaces) and weight
        of the voxel nearest to each of ``points_xyz`` (N, 3) world (no interpolation).
        Unobserved points get TSDF NaN and weight 0."""
        o3c = self._o3c
        pts = np.asarray(points_xyz, dtype=np.float64).reshape(-1, 3)
        n = pts.shape[0]
        tsdf_out = np.full(n, np.nan, dtype=np.float32)
        w_out = np.zeros(n, dtype=np.float32)
        if n == 0 or self.num_blocks == 0:
            return tsdf_out, w_out
        cfg = self.config
        res = cfg.block_resolution
        vox = np.round(pts / cfg.voxel_size_m).astype(np.int64)  # voxel i samples the TSDF at i * voxel_size
        block = np.floor_divide(vox, res)
        local = vox - block * res
        buf_idx, found = self._vbg.hashmap().find(o3c.Tensor(block.astype(np.int32)))
        found_np = found.numpy().astype(bool)
        if not found_np.any():
            return tsdf_out, w_out
        buf = buf_idx.numpy().astype(np.int64)
        # attribute layout: (block, z, y, x) within a block (open3d's voxel indexing)
        flat = ((buf * res + local[:, 2]) * res + local[:, 1]) * res + local[:, 0]
        tsdf = self._vbg.attribute("tsdf").reshape((-1,)).numpy()
        weight = self._vbg.attribute("weight").reshape((-1,)).numpy()
        sel = np.flatnonzero(found_np)
        w_out[sel] = weight[flat[sel]]
        t = tsdf[flat[sel]].astype(np.float32)
        t[w_out[sel] <= 0] = np.nan
        tsdf_out[sel] = t
        return tsdf_out, w_out
