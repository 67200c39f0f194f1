"""3D context of fragments for the describer, in a gravity-aligned frame (pure).

The world of a source need not be z-up (7-Scenes is y-down), so sizes and heights are
measured along ``up_world`` (the map stage's floor normal) and across it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from daaam_cli.core.geometry import align_to_up  # noqa: F401 - the describer's callers import it here


@dataclass
class FragmentGeometry:
    size_xyz_m: np.ndarray  # extent across, across, along up
    bottom_m: float  # height of the lowest point above the floor
    top_m: float
    footprint_min: np.ndarray  # (2,) aligned horizontal box
    footprint_max: np.ndarray
    centroid_xyz: np.ndarray


def main_cluster(points_xyz: np.ndarray, voxel_m: float = 0.03, min_share: float = 0.6) -> np.ndarray:
    """The points of the largest 26-connected cluster of ``voxel_m`` voxels, when it holds at least
    ``min_share`` of them (a blob that leaked off the object, or depth bleeding at its silhouette,
    is not part of its size); otherwise all points."""
    from scipy import ndimage

    pts = np.asarray(points_xyz, dtype=np.float64).reshape(-1, 3)
    if len(pts) < 20:
        return pts
    ijk = np.floor((pts - pts.min(axis=0)) / voxel_m).astype(np.int64)
    shape = ijk.max(axis=0) + 1
    if int(np.prod(shape)) > 8_000_000:  # a huge sparse fragment: not worth a dense grid
        return pts
    grid = np.zeros(shape, bool)
    grid[tuple(ijk.T)] = True
    labels, n = ndimage.label(grid, structure=np.ones((3, 3, 3), bool))
    if n <= 1:
        return pts
    point_label = labels[tuple(ijk.T)]
    counts = np.bincount(point_label, minlength=n + 1)
    best = int(np.argmax(counts[1:])) + 1
    if counts[best] < min_share * len(pts):
        return pts
    return pts[point_label == best]


def fragment_geometry(points_xyz: np.ndarray, centroid_xyz: np.ndarray, R_align: np.ndarray,
                      floor_height_m: float) -> FragmentGeometry:
    """Robust (2–98 %) extent of a fragment's own points (its main cluster, :func:`main_cluster`)
    in the gravity-aligned frame."""
    pts = main_cluster(points_xyz)
    if len(pts) == 0:
        pts = np.asarray(centroid_xyz, dtype=np.float64).reshape(1, 3)
    a = pts @ R_align.T
    lo = np.percentile(a, 2, axis=0)
    hi = np.percentile(a, 98, axis=0)
    return FragmentGeometry(np.maximum(hi - lo, 0.0), float(lo[2] - floor_height_m), float(hi[2] - floor_height_m),
                            lo[:2], hi[:2], np.asarray(centroid_xyz, dtype=np.float64))


FLOOR = -1
"""What :func:`supporter_of` returns for a fragment standing on the floor."""


def supporter_of(k: int, geoms: list[FragmentGeometry], on_floor_m: float = 0.08, gap_m: float = 0.12) -> int | None:
    """What fragment ``k`` stands on: :data:`FLOOR`, the index of a larger fragment whose top it
    rests on, or None (unknown)."""
    g = geoms[k]
    if g.bottom_m <= on_floor_m:
        return FLOOR
    centre = (g.footprint_min + g.footprint_max) / 2
    for j, other in enumerate(geoms):
        if j == k or other.size_xyz_m[:2].prod() <= g.size_xyz_m[:2].prod():
            continue
        inside = np.all(centre >= other.footprint_min - 0.05) and np.all(centre <= other.footprint_max + 0.05)
        if inside and abs(g.bottom_m - other.top_m) <= gap_m:
            return j
    return None


def support_of(k: int, geoms: list[FragmentGeometry], on_floor_m: float = 0.08, gap_m: float = 0.12) -> str | None:
    """What fragment ``k`` stands on: 'the floor', 'another object', or None (unknown)."""
    j = supporter_of(k, geoms, on_floor_m, gap_m)
    return None if j is None else ("the floor" if j == FLOOR else "another object")
