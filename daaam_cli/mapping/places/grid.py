"""Step 2 of the places: the traversability field. :func:`build_traversability_grid` lays a
gravity-aligned 2D grid on the floor (axes along the dominant wall direction), counts floor and
obstacle surface points per cell, adds the floor under the camera path and under columns seen
free by the depth rays, and grows obstacles by the robot footprint into the traversable,
unknown and non-traversable labels of a :class:`~daaam_cli.mapping.places.types.TraversabilityGrid`.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from itertools import chain
from typing import Any

import numpy as np

from daaam_cli.mapping.places.config import PlacesConfig
from daaam_cli.mapping.places.floor import _unit
from daaam_cli.mapping.places.types import NON_TRAVERSABLE, TRAVERSABLE, UNKNOWN, TraversabilityGrid

_CHUNK_POINTS = 1 << 20  # obstacle points handled at a time (memory stays flat however many there are)


def _grid_axes(up: np.ndarray, points_xyz: np.ndarray, normals_xyz: np.ndarray | None,
               align_to_walls: bool) -> tuple[np.ndarray, np.ndarray]:
    world_axes = np.eye(3)
    seed = world_axes[int(np.argmin(np.abs(world_axes @ up)))]
    b1 = _unit(seed - (seed @ up) * up)
    b2 = np.cross(up, b1)
    if align_to_walls and normals_xyz is not None and len(normals_xyz) == len(points_xyz) and len(normals_xyz):
        n = np.asarray(normals_xyz, dtype=np.float64)
        vertical = np.abs(n @ up) < 0.3
        if vertical.sum() >= 50:
            nv = n[vertical]
            theta = np.arctan2(nv @ b2, nv @ b1)
            # walls of a room meet at right angles: the dominant direction mod 90°
            z = np.exp(4j * theta).mean()
            if abs(z) > 0.2:
                phi = float(np.angle(z)) / 4.0
                a = math.cos(phi) * b1 + math.sin(phi) * b2
                return _unit(a), _unit(np.cross(up, a))
    return b1, b2


def _disk(radius_cells: float) -> np.ndarray:
    r = int(math.floor(radius_cells))
    y, x = np.mgrid[-r:r + 1, -r:r + 1]
    return (x * x + y * y) <= radius_cells * radius_cells + 1e-9


def _rasterise_path(ab: np.ndarray, origin: np.ndarray, cell: float, shape: tuple[int, int],
                    radius_m: float, max_jump_m: float = 1.0) -> np.ndarray:
    out = np.zeros(shape, dtype=bool)
    if ab.shape[0] == 0:
        return out
    samples = [ab[:1]]
    for p, q in zip(ab[:-1], ab[1:], strict=True):
        d = float(np.linalg.norm(q - p))
        if d > max_jump_m:
            samples.append(q[None])
            continue
        k = max(1, int(math.ceil(d / (0.5 * cell))))
        samples.append(p + (q - p) * (np.arange(1, k + 1)[:, None] / k))
    pts = np.concatenate(samples)
    idx = np.floor((pts - origin) / cell).astype(np.int64)
    ok = (idx[:, 0] >= 0) & (idx[:, 0] < shape[0]) & (idx[:, 1] >= 0) & (idx[:, 1] < shape[1])
    out[idx[ok, 0], idx[ok, 1]] = True
    if radius_m > 0:
        from scipy.ndimage import binary_dilation

        out = binary_dilation(out, structure=_disk(radius_m / cell))
    return out


def build_traversability_grid(points_xyz: np.ndarray, normals_xyz: np.ndarray | None, up_world: np.ndarray,
                              floor_height_m: float, camera_positions_xyz: np.ndarray | None = None,
                              obstacle_points_xyz: np.ndarray | None = None,
                              config: PlacesConfig | None = None, free_space: Any = None) -> TraversabilityGrid:
    """The 2D traversability field from background surface points (+ static fragment points as
    extra obstacles; + ``free_space``, a :class:`~daaam_cli.mapping.freespace.FreeSpaceGrid` or
    anything with ``count_at(points_xyz)`` and ``voxel_size_m``). See the module docstring."""
    from scipy.ndimage import binary_closing, binary_dilation, distance_transform_edt

    cfg = config or PlacesConfig()
    up = _unit(up_world)
    cell = float(cfg.cell_size_m)
    pts = np.asarray(points_xyz, dtype=np.float64).reshape(-1, 3)
    normals = None if normals_xyz is None else np.asarray(normals_xyz, dtype=np.float64).reshape(-1, 3)
    axis_a, axis_b = _grid_axes(up, pts, normals, cfg.align_to_walls)
    basis = np.stack([axis_a, axis_b])

    def ab_h(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return p @ basis.T, p @ up - floor_height_m

    ab, h = ab_h(pts)
    relevant = (h >= -cfg.step_height_m) & (h <= cfg.robot_height_m)
    extra = np.zeros((0, 3)) if obstacle_points_xyz is None else np.asarray(obstacle_points_xyz).reshape(-1, 3)

    def extra_chunks() -> Iterator[tuple[np.ndarray, np.ndarray]]:  # by chunks: millions of points after a long run
        for start in range(0, len(extra), _CHUNK_POINTS):
            yield ab_h(np.asarray(extra[start:start + _CHUNK_POINTS], dtype=np.float64))

    def extra_obstacles() -> Iterator[np.ndarray]:  # the fragments' points between step and robot height
        for chunk_ab, chunk_h in extra_chunks():
            yield chunk_ab[(chunk_h > cfg.step_height_m) & (chunk_h <= cfg.robot_height_m)]

    extra_floor_ab = np.zeros((0, 2))
    extra_floor_h = np.zeros(0)
    if cfg.fragment_floor and len(extra):
        floor_parts = [(a[np.abs(h) <= cfg.step_height_m], h[np.abs(h) <= cfg.step_height_m])
                       for a, h in extra_chunks()]
        extra_floor_ab = np.concatenate([a for a, _ in floor_parts])
        extra_floor_h = np.concatenate([h for _, h in floor_parts])
    cam_ab = np.zeros((0, 2))
    if camera_positions_xyz is not None and len(camera_positions_xyz) and cfg.trajectory_as_floor:
        cam_ab_all, cam_h = ab_h(np.asarray(camera_positions_xyz, dtype=np.float64).reshape(-1, 3))
        cam_ab = cam_ab_all[(cam_h > 0) & (cam_h <= cfg.trajectory_max_height_m)]
    bounds = [(q.min(axis=0), q.max(axis=0)) for q in chain([ab[relevant]], extra_obstacles(), [cam_ab]) if len(q)]
    if not bounds:
        bounds = [(np.zeros(2), np.zeros(2))]
    margin = 2 * cell
    lo = np.floor((np.min([b[0] for b in bounds], axis=0) - margin) / cell) * cell
    hi = np.max([b[1] for b in bounds], axis=0) + margin
    shape = tuple(int(v) for v in np.maximum(1, np.ceil((hi - lo) / cell)).astype(int))
    if shape[0] * shape[1] > cfg.max_grid_cells:
        raise ValueError(f"traversability grid of {shape[0]}x{shape[1]} cells at {cell} m exceeds "
                         f"max_grid_cells={cfg.max_grid_cells}; check up_world and outlying points")

    def cells(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        idx = np.floor((q - lo) / cell).astype(np.int64)
        ok = (idx[:, 0] >= 0) & (idx[:, 0] < shape[0]) & (idx[:, 1] >= 0) & (idx[:, 1] < shape[1])
        return idx[:, 0] * shape[1] + idx[:, 1], ok

    ncell = shape[0] * shape[1]
    up_facing = (np.ones(len(pts), bool) if normals is None or len(normals) != len(pts)
                 else normals @ up >= math.cos(math.radians(cfg.floor_normal_max_angle_deg)))
    is_floor = (np.abs(h) <= cfg.step_height_m) & up_facing
    is_obst = (h > cfg.step_height_m) & (h <= cfg.robot_height_m)
    flat_f, ok_f = cells(np.concatenate([ab[is_floor], extra_floor_ab]))
    hf = np.concatenate([h[is_floor], extra_floor_h])[ok_f]
    flat_f = flat_f[ok_f]
    floor_count = np.bincount(flat_f, minlength=ncell)
    floor_sum = np.bincount(flat_f, weights=hf, minlength=ncell)
    obstacle_count = np.zeros(ncell, np.int64)
    for q in chain([ab[is_obst]], extra_obstacles()):
        flat_o, ok_o = cells(q)
        obstacle_count += np.bincount(flat_o[ok_o], minlength=ncell)
    floor_count = floor_count.reshape(shape).astype(np.int32)
    obstacle_count = obstacle_count.reshape(shape).astype(np.int32)
    with np.errstate(invalid="ignore", divide="ignore"):
        floor_offset = np.where(floor_count > 0, floor_sum.reshape(shape) / np.maximum(floor_count, 1), np.nan)

    obstacle = obstacle_count >= cfg.obstacle_min_points
    floor = floor_count > 0
    if cfg.close_floor_holes:
        floor = binary_closing(floor, structure=np.ones((3, 3), bool), border_value=0) | floor
    from_traj = np.zeros(shape, dtype=bool)
    path = np.zeros(shape, dtype=bool)
    if cam_ab.shape[0]:
        path = _rasterise_path(cam_ab, lo, cell, shape, cfg.trajectory_radius_m)
        from_traj = path & ~floor & ~obstacle
        floor = floor | from_traj
    from_free = np.zeros(shape, dtype=bool)
    seed = floor | path
    if cfg.free_space and free_space is not None and seed.any():
        cand = ~floor & ~obstacle & (obstacle_count == 0)
        if cfg.free_max_gap_m >= 0:
            cand &= distance_transform_edt(~seed) * cell <= cfg.free_max_gap_m + 1e-9
        from_free = _free_columns(free_space, cand, lo, cell, axis_a, axis_b, up, floor_height_m, cfg)
        floor = floor | from_free
    floor &= ~obstacle
    blocked = binary_dilation(obstacle, structure=_disk(cfg.robot_radius_m / cell)) if obstacle.any() else obstacle
    traversable = floor & ~blocked
    label = np.full(shape, UNKNOWN, dtype=np.int8)
    label[blocked] = NON_TRAVERSABLE
    label[traversable] = TRAVERSABLE
    return TraversabilityGrid(
        origin_ab=lo, cell_size_m=cell, axis_a_world=axis_a, axis_b_world=axis_b, up_world=up,
        floor_height_m=float(floor_height_m), floor_count=floor_count, obstacle_count=obstacle_count,
        floor_offset_m=floor_offset.astype(np.float32), floor_from_trajectory=from_traj, floor=floor,
        traversable=traversable, label=label, floor_from_free_space=from_free)


def _free_columns(free_space: Any, candidates: np.ndarray, origin: np.ndarray, cell: float,
                  axis_a: np.ndarray, axis_b: np.ndarray, up: np.ndarray, floor_height_m: float,
                  cfg: PlacesConfig) -> np.ndarray:
    """Candidate cells whose centre column is seen free (≥ free_min_hits frames) at every
    free-space voxel step from free_min_height_m to below robot_height_m above the floor."""
    out = candidates.copy()
    step = float(getattr(free_space, "voxel_size_m", cell))
    heights = np.arange(cfg.free_min_height_m, cfg.robot_height_m - 1e-9, step)
    if heights.size == 0:
        return np.zeros_like(candidates)
    for h in heights:
        ii, jj = np.nonzero(out)
        if ii.size == 0:
            break
        a = origin[0] + (ii + 0.5) * cell
        b = origin[1] + (jj + 0.5) * cell
        pts = a[:, None] * axis_a + b[:, None] * axis_b + (floor_height_m + h) * up
        seen = np.asarray(free_space.count_at(pts)) >= cfg.free_min_hits
        out[ii[~seen], jj[~seen]] = False
    return out
