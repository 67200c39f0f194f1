"""Coarse free-space counter: which voxels camera rays passed through before their hit.

The background TSDF (open3d ``VoxelBlockGrid``) only keeps voxels near surfaces, so it cannot
tell "seen empty" from "never seen". This accumulator keeps, per coarse voxel (default 10 cm,
world axis-aligned), the number of integrated frames in which some depth ray crossed the voxel
and ended at least ``surface_margin_m`` beyond it. The places step uses it to count floor
cells as traversable whose floor surface was never integrated but whose column above the
floor was seen through (see :mod:`daaam_cli.mapping.places`).

Per frame: every ``pixel_stride``-th pixel of the depth image gives a ray; points are sampled
along each ray every ``voxel_size_m`` (along the optical axis) up to depth − margin; the voxels
they fall in get +1 (once per frame: ``a[idx] += 1`` with repeated indices adds once). Storage
is a dense ``uint8`` array (saturating at 255) over the bounding box seen so far, grown on
demand and capped at ``max_voxels``; samples outside a box that cannot grow are dropped.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from daaam_cli.core.config_fields import doc
from daaam_cli.core.types import RGBDFrame


@dataclass
class FreeSpaceConfig:
    """Coarse free-space accumulator (rays seen through; feeds places.free_space)."""

    voxel_size_m: float = field(default=0.1, metadata=doc("Free-space voxel size, metres."))
    pixel_stride: int = field(default=8, metadata=doc(
        "Cast a ray through every n-th pixel in both image directions (8: 80×60 rays at 640×480)."))
    min_depth_m: float = field(default=0.1, metadata=doc("Depth readings below this cast no ray, metres."))
    max_depth_m: float = field(default=4.0, metadata=doc(
        "Depth readings beyond this cast no ray (far depth is noisy), metres."))
    surface_margin_m: float = field(default=0.1, metadata=doc(
        "A ray marks voxels free only up to this distance (along the optical axis) before its "
        "hit, so the surface's own voxel is not marked, metres."))
    max_voxels: int = field(default=50_000_000, metadata=doc(
        "Cap on the dense voxel box (one byte per voxel); rays beyond a box that cannot grow are "
        "dropped."))
    grow_margin_m: float = field(default=2.0, metadata=doc(
        "When a ray leaves the box, the box grows by this much beyond it on each side, metres."))


class FreeSpaceGrid:
    """Frames-seen-free count per world voxel (see the module docstring)."""

    def __init__(self, config: FreeSpaceConfig | None = None) -> None:
        self.config = config or FreeSpaceConfig()
        self.voxel_size_m = float(self.config.voxel_size_m)
        self.origin = np.zeros(3, np.int64)  # voxel index of counts[0, 0, 0]
        self.counts = np.zeros((0, 0, 0), np.uint8)
        self.num_frames = 0
        self.dropped_samples = 0
        self._ray_cache: tuple[tuple, np.ndarray] | None = None

    # -- integration ----------------------------------------------------------------------

    def _rays(self, frame: RGBDFrame, shape: tuple[int, int]) -> np.ndarray:
        K = frame.intrinsics
        s = max(1, int(self.config.pixel_stride))
        key = (shape, s, float(K.fx), float(K.fy), float(K.cx), float(K.cy))
        if self._ray_cache is None or self._ray_cache[0] != key:
            v, u = np.mgrid[s // 2:shape[0]:s, s // 2:shape[1]:s]
            rays = np.stack([(u - K.cx) / K.fx, (v - K.cy) / K.fy, np.ones(u.shape)], -1)
            self._ray_cache = (key, rays.reshape(-1, 3).astype(np.float32))
        return self._ray_cache[1]

    def _ensure(self, lo: np.ndarray, hi: np.ndarray) -> bool:
        """Grow the box to hold voxel indices [lo, hi]; False when that exceeds max_voxels."""
        cur_lo = self.origin
        cur_hi = self.origin + np.asarray(self.counts.shape) - 1
        if self.counts.size and (lo >= cur_lo).all() and (hi <= cur_hi).all():
            return True
        pad = max(1, int(round(self.config.grow_margin_m / self.voxel_size_m)))
        if self.counts.size:
            new_lo = np.minimum(cur_lo, lo - pad)
            new_hi = np.maximum(cur_hi, hi + pad)
        else:
            new_lo, new_hi = lo - pad, hi + pad
        shape = new_hi - new_lo + 1
        if int(np.prod(shape)) > self.config.max_voxels:
            return False
        grown = np.zeros(tuple(int(v) for v in shape), np.uint8)
        if self.counts.size:
            o = cur_lo - new_lo
            n = self.counts.shape
            grown[o[0]:o[0] + n[0], o[1]:o[1] + n[1], o[2]:o[2] + n[2]] = self.counts
        self.origin, self.counts = new_lo, grown
        return True

    def integrate(self, frame: RGBDFrame) -> int:
        """Mark the voxels this frame's (subsampled) rays crossed. Returns the voxels touched."""
        cfg = self.config
        s = max(1, int(cfg.pixel_stride))
        depth = np.asarray(frame.depth_m)[s // 2::s, s // 2::s]
        rays = self._rays(frame, np.asarray(frame.depth_m).shape)
        d = depth.reshape(-1)
        ok = (d >= cfg.min_depth_m) & (d <= cfg.max_depth_m)
        reach = d[ok] - cfg.surface_margin_m  # free up to this depth along z
        if reach.size == 0 or reach.max() <= 0:
            return 0
        vs = self.voxel_size_m
        T = np.asarray(frame.T_world_cam, dtype=np.float64)
        o = T[:3, 3] / vs
        # per-axis contiguous arrays: (3, rays) directions in voxel units per metre of depth
        dirs = np.ascontiguousarray(((T[:3, :3] / vs) @ rays[ok].T.astype(np.float64)).astype(np.float32))
        steps = np.arange(vs * 0.5, float(reach.max()), vs, dtype=np.float32)
        ri, si = np.nonzero(steps[None, :] < reach[:, None])  # (ray, step) samples before the hit
        st = steps[si]
        ids = []
        for k in range(3):
            q = dirs[k][ri]
            q *= st
            q += np.float32(o[k])
            ids.append(np.floor(q, out=q).astype(np.int64))
        lo = np.array([int(i.min()) for i in ids])
        hi = np.array([int(i.max()) for i in ids])
        if not self._ensure(lo, hi):
            if self.counts.size == 0:
                self.dropped_samples += int(ri.size)
                return 0
            n = np.asarray(self.counts.shape)
            inside = np.ones(ri.size, bool)
            for k in range(3):
                inside &= (ids[k] >= self.origin[k]) & (ids[k] < self.origin[k] + n[k])
            self.dropped_samples += int((~inside).sum())
            ids = [i[inside] for i in ids]
        n = self.counts.shape
        flat = ids[0] - self.origin[0]
        flat *= n[1]
        flat += ids[1] - self.origin[1]
        flat *= n[2]
        flat += ids[2] - self.origin[2]
        c = self.counts.reshape(-1)
        vals = c[flat]
        c[flat] = np.minimum(vals, 254) + 1  # repeated indices: one increment per frame
        self.num_frames += 1
        return int(flat.size)

    # -- queries ----------------------------------------------------------------------------

    def count_at(self, points_xyz: np.ndarray) -> np.ndarray:
        """(N, 3) world points → (N,) frames in which their voxel was seen free (0 outside)."""
        p = np.asarray(points_xyz, dtype=np.float64).reshape(-1, 3)
        out = np.zeros(p.shape[0], np.int32)
        if self.counts.size == 0 or p.shape[0] == 0:
            return out
        rel = np.floor(p / self.voxel_size_m).astype(np.int64) - self.origin
        inside = ((rel >= 0) & (rel < np.asarray(self.counts.shape))).all(axis=1)
        r = rel[inside]
        out[inside] = self.counts[r[:, 0], r[:, 1], r[:, 2]]
        return out

    def free_voxel_count(self, min_hits: int = 1) -> int:
        return int(np.count_nonzero(self.counts >= min_hits))

    @property
    def nbytes(self) -> int:
        return int(self.counts.nbytes)
