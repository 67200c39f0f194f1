"""One mask of one frame lifted to world-frame voxels: the part of lifting that needs no track.

:func:`lift_mask` scans the mask's depth, drops the background seen past the object's outline,
back-projects the rest into the world frame and sums it per voxel. It depends on the mask, the
frame and the lift config alone, so the map's prepare process does it for every segment (see
:mod:`daaam_cli.mapping.prepare`); :meth:`FragmentAccumulator.add
<daaam_cli.mapping.lift.FragmentAccumulator.add>` only adds the result to its track.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from daaam_cli.core.camera import backproject_pixels
from daaam_cli.core.types import RGBDFrame
from daaam_cli.mapping.config import LiftConfig

_KEY_OFFSET = 1 << 20  # voxel indices in [-2^20, 2^20) per axis: ±21 km at 2 cm
_KEY_MASK = (1 << 21) - 1


@dataclass
class LiftedMask:
    """A mask's observation and its voxels (``keys`` None when it had too few usable depth readings)."""

    area_px: int
    box: tuple[int, int, int, int]  # inclusive pixel box of the mask; (0, 0, -1, -1) when empty
    num_valid: int  # depth readings kept
    centroid_xyz: np.ndarray  # (3,) world, NaN when too few readings
    extent_m: float  # largest 5-95 % extent of the points, NaN when too few
    keys: np.ndarray | None = None  # (K,) int64 packed voxel indices
    sums_xyz: np.ndarray | None = None  # (K, 3) float64
    sums_rgb: np.ndarray | None = None  # (K, 3) float64
    counts: np.ndarray | None = None  # (K,) int64


def pack_keys(points: np.ndarray, voxel_size: float) -> np.ndarray:
    """(N,) int64: each point's voxel index, three 21-bit fields in one integer."""
    idx = np.floor(points / voxel_size).astype(np.int64) + _KEY_OFFSET
    np.clip(idx, 0, _KEY_MASK, out=idx)
    return (idx[:, 0] << 42) | (idx[:, 1] << 21) | idx[:, 2]


def unpack_keys(keys: np.ndarray) -> np.ndarray:
    """(N, 3) int64 voxel grid indices (offset, not centred) of :func:`pack_keys`' keys."""
    return np.stack([(keys >> 42) & _KEY_MASK, (keys >> 21) & _KEY_MASK, keys & _KEY_MASK], axis=1)


# the key offsets of 13 of the 26 neighbours of a voxel, one of each opposite pair: a neighbour's key
# is the key plus the offset (away from the clipped border of the grid)
HALF_NEIGHBOUR_KEY_OFFSETS = tuple((di << 42) + (dj << 21) + dk for di in (-1, 0, 1) for dj in (-1, 0, 1)
                                   for dk in (-1, 0, 1) if (di, dj, dk) > (0, 0, 0))


def lift_mask(cfg: LiftConfig, mask: np.ndarray, frame: RGBDFrame,
              bbox_xyxy: tuple[int, int, int, int] | None = None) -> LiftedMask:
    """``mask`` ((H, W) bool in ``frame``'s image) lifted with ``cfg``; ``bbox_xyxy`` (optional,
    inclusive pixel box that contains the mask) only speeds up the mask scan."""
    depth = frame.depth_m
    H, W = depth.shape
    if mask.shape != (H, W):
        raise ValueError(f"mask shape {mask.shape} does not match the frame's depth {depth.shape}")
    if bbox_xyxy is not None:
        x0, y0, x1, y1 = (int(v) for v in bbox_xyxy)
        x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, W - 1), min(y1, H - 1)
        sub = np.flatnonzero(mask[y0:y1 + 1, x0:x1 + 1])  # 1-D nonzero: ~10x faster than 2-D
        w_sub = x1 - x0 + 1
        flat = (sub // w_sub + y0) * W + (sub % w_sub + x0)
    else:
        flat = np.flatnonzero(mask)
    area = int(flat.size)
    if area:
        cols = flat % W
        box = (int(cols.min()), int(flat[0] // W), int(cols.max()), int(flat[-1] // W))
    else:
        box = (0, 0, -1, -1)
    d = depth.reshape(-1)[flat]
    ok = (d >= cfg.depth_min_m) & (d <= cfg.depth_max_m)  # NaN fails both
    flat = flat[ok]
    if flat.size > cfg.max_pixels_per_observation:
        step = flat.size / cfg.max_pixels_per_observation
        flat = flat[(np.arange(cfg.max_pixels_per_observation) * step).astype(np.int64)]
    num_valid = 0
    if flat.size >= cfg.min_valid_pixels:
        flat = depth_inliers(cfg, depth.reshape(-1), flat, box, float(frame.intrinsics.fx))
        num_valid = int(flat.size)
    if num_valid < cfg.min_valid_pixels:
        return LiftedMask(area, box, num_valid, np.full(3, np.nan), float("nan"))
    pts_cam = backproject_pixels(depth, frame.intrinsics, flat)
    T = np.asarray(frame.T_world_cam, dtype=np.float64)
    pts = pts_cam.astype(np.float64) @ T[:3, :3].T + T[:3, 3]
    # 5 / 50 / 95 % per axis by nearest rank: one partition instead of np.percentile's
    # interpolating path (3x cheaper; sub-millimetre apart for the ≥ 20 points used here)
    n_pts = pts.shape[0]
    ranks = [int(round(q * (n_pts - 1))) for q in (0.05, 0.5, 0.95)]
    lo, centroid, hi = np.partition(pts, ranks, axis=0)[ranks]
    rgb = frame.rgb.reshape(-1, 3)[flat].astype(np.float64)
    keys = pack_keys(pts, cfg.voxel_size_m)
    uniq, inverse = np.unique(keys, return_inverse=True)
    n = uniq.size
    sums_xyz = np.empty((n, 3))
    sums_rgb = np.empty((n, 3))
    for a in range(3):
        sums_xyz[:, a] = np.bincount(inverse, weights=pts[:, a], minlength=n)
        sums_rgb[:, a] = np.bincount(inverse, weights=rgb[:, a], minlength=n)
    counts = np.bincount(inverse, minlength=n).astype(np.int64)
    return LiftedMask(area, box, num_valid, centroid, float(np.max(hi - lo)), uniq, sums_xyz, sums_rgb, counts)


def depth_inliers(cfg: LiftConfig, depth_flat: np.ndarray, flat: np.ndarray, box: tuple[int, int, int, int],
                  fx: float) -> np.ndarray:
    """Drop mask pixels whose depth belongs to background seen past the object's outline."""
    order = np.argsort(depth_flat[flat], kind="stable")
    flat = flat[order]
    d = depth_flat[flat]
    m = d.size // 2
    med = float(d[m])
    gap = max(cfg.depth_gap_m, cfg.depth_gap_rel * med)
    jumps = np.flatnonzero(np.diff(d) > gap)  # a jump at k separates d[k] and d[k + 1]
    lo = int(jumps[jumps < m].max()) + 1 if np.any(jumps < m) else 0
    hi = int(jumps[jumps >= m].min()) + 1 if np.any(jumps >= m) else d.size
    lateral_m = (max(box[2] - box[0], box[3] - box[1]) + 1) * med / fx
    band = max(cfg.depth_band_min_m, min(cfg.depth_band_rel * med, lateral_m))
    keep = np.zeros(d.size, dtype=bool)
    keep[lo:hi] = True
    keep &= np.abs(d - med) <= band
    return np.sort(flat[keep])
