"""Everything together: :func:`extract_places` runs the steps in order (up and floor, the
traversability field, the tessellation, the places and their edges) on the background surface
and returns a :class:`~daaam_cli.mapping.places.types.PlacesResult` with per-step timings.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from daaam_cli.mapping.places.config import PlacesConfig
from daaam_cli.mapping.places.edges import corridor_edges, touching_edges
from daaam_cli.mapping.places.floor import _unit, estimate_floor_height, estimate_up_world, refine_floor_plane
from daaam_cli.mapping.places.grid import build_traversability_grid
from daaam_cli.mapping.places.rectangles import side_labels, tessellate
from daaam_cli.mapping.places.types import Place, PlaceEdge, PlacesResult


def extract_places(surface_points_xyz: np.ndarray, surface_normals_xyz: np.ndarray | None = None,
                   T_world_cams: np.ndarray | None = None, up_world: np.ndarray | None = None,
                   obstacle_points_xyz: np.ndarray | None = None,
                   config: PlacesConfig | None = None, free_space: Any = None) -> PlacesResult:
    """Places and their graph from the background surface.

    ``surface_points_xyz`` / ``surface_normals_xyz``: (N, 3) world background surface (e.g.
    :meth:`BackgroundVolume.extract_points`). ``T_world_cams``: (K, 4, 4) camera poses of the
    window (up estimate, floor search below the cameras, trajectory floor). ``up_world``: the
    source's up direction (−gravity) when known. ``obstacle_points_xyz``: static fragment
    points; fragments are cut out of the background volume, so they must be passed here to
    block the robot. ``free_space``: the free-space accumulator
    (:class:`~daaam_cli.mapping.freespace.FreeSpaceGrid`) for ``config.free_space``.
    """
    cfg = config or PlacesConfig()
    t0 = time.perf_counter()
    pts = np.asarray(surface_points_xyz, dtype=np.float64).reshape(-1, 3)
    normals = None if surface_normals_xyz is None else np.asarray(surface_normals_xyz, dtype=np.float64).reshape(-1, 3)
    if normals is not None and normals.shape[0] != pts.shape[0]:
        raise ValueError(f"{normals.shape[0]} normals for {pts.shape[0]} surface points")
    T = None if T_world_cams is None else np.asarray(T_world_cams, dtype=np.float64).reshape(-1, 4, 4)
    if up_world is not None:
        up, source = _unit(up_world), "given"
    elif T is not None and T.shape[0]:
        up, source = estimate_up_world(pts, normals, T, cfg)
    else:
        raise ValueError("extract_places needs up_world or camera poses (T_world_cams) to find up")
    t_up = time.perf_counter()
    cam_pos = None if T is None else T[:, :3, 3]
    below = None if cam_pos is None or cam_pos.shape[0] == 0 else float(np.median(cam_pos @ up))
    floor_h = estimate_floor_height(pts, normals, up, cfg, below_height_m=below)
    up_prior = up
    if floor_h is not None:
        refit = refine_floor_plane(pts, normals, up, floor_h, cfg)
        if refit is not None:
            up, floor_h = refit
            source += "+floor"
    t_floor = time.perf_counter()
    timings = {"up_ms": 1e3 * (t_up - t0), "floor_ms": 1e3 * (t_floor - t_up)}
    if floor_h is None:
        return PlacesResult(up, source, float("nan"), False, [], [], None, up_prior_world=up_prior,
                            note=f"no horizontal plane of ≥ {cfg.floor_min_points} up-facing surface points "
                                 "below the cameras: the floor was not seen", timings_ms=timings)
    grid = build_traversability_grid(pts, normals, up, floor_h, cam_pos, obstacle_points_xyz, cfg, free_space)
    t_grid = time.perf_counter()
    cell = cfg.cell_size_m
    min_cells = max(1, int(math.ceil(cfg.min_side_m / cell - 1e-9)))
    max_cells = max(min_cells, int(math.floor(cfg.max_side_m / cell + 1e-9)))
    rects = tessellate(grid.traversable, min_cells, max_cells)
    rects.sort(key=lambda r: (r[0], r[1]))
    t_tess = time.perf_counter()
    places = []
    for pid, (i0, j0, i1, j1) in enumerate(rects):
        a0 = grid.origin_ab[0] + i0 * cell
        b0 = grid.origin_ab[1] + j0 * cell
        a1 = grid.origin_ab[0] + (i1 + 1) * cell
        b1 = grid.origin_ab[1] + (j1 + 1) * cell
        centre_ab = np.array([(a0 + a1) / 2, (b0 + b1) / 2])
        corners = grid.ab_to_world(np.array([[a0, b0], [a1, b0], [a1, b1], [a0, b1]]))
        ci, cj = (i0 + i1) / 2.0, (j0 + j1) / 2.0
        core = grid.floor_offset_m[int(math.floor(ci)):int(math.ceil(ci)) + 1,
                                   int(math.floor(cj)):int(math.ceil(cj)) + 1]
        vals = core[np.isfinite(core)]
        if vals.size == 0:
            whole = grid.floor_offset_m[i0:i1 + 1, j0:j1 + 1]
            vals = whole[np.isfinite(whole)]
        dh = float(np.median(vals)) if vals.size else 0.0
        places.append(Place(
            place_id=pid,
            centre_xyz=grid.ab_to_world(centre_ab)[0],
            floor_xyz=grid.ab_to_world(centre_ab, dh)[0],
            corners_xyz=corners,
            size_m=(float(a1 - a0), float(b1 - b0)),
            side_labels=side_labels(grid.label, (i0, j0, i1, j1)),
            cell_box=(int(i0), int(j0), int(i1), int(j1)),
        ))
    min_overlap = max(1, int(math.ceil(cfg.min_edge_overlap_m / cell - 1e-9)))
    edges = [PlaceEdge(a, b, n * cell, "side", float(np.linalg.norm(places[a].centre_xyz - places[b].centre_xyz)))
             for a, b, n in touching_edges(rects, min_overlap)]
    if cfg.corridor_edges:
        linked = {(e.place_a, e.place_b) for e in edges}
        edges += [PlaceEdge(a, b, 0.0, "corridor", n * cell) for a, b, n in corridor_edges(grid.traversable, rects, linked)]
        edges.sort(key=lambda e: (e.place_a, e.place_b))
    t_end = time.perf_counter()
    timings.update(grid_ms=1e3 * (t_grid - t_floor), tessellate_ms=1e3 * (t_tess - t_grid),
                   places_ms=1e3 * (t_end - t_tess), total_ms=1e3 * (t_end - t0))
    return PlacesResult(up, source, float(floor_h), True, places, edges, grid, up_prior_world=up_prior,
                        timings_ms=timings, footprint_radius_m=float(cfg.robot_radius_m))
