"""Free-space accumulator (rays seen through) and free-space floor in the places grid."""

from __future__ import annotations

import time

import numpy as np

from daaam_cli.core.types import CameraIntrinsics, RGBDFrame
from daaam_cli.mapping.freespace import FreeSpaceConfig, FreeSpaceGrid
from daaam_cli.mapping.places import PlacesConfig, extract_places

INTR = CameraIntrinsics(fx=525.0, fy=525.0, cx=319.5, cy=239.5, width=640, height=480)


def _wall_frame(index: int, depth_m: float = 2.0, position=(0.0, 0.0, 0.0)) -> RGBDFrame:
    """Camera looking along +z (identity rotation) at a fronto-parallel wall ``depth_m`` away."""
    T = np.eye(4)
    T[:3, 3] = position
    depth = np.full((480, 640), depth_m, np.float32)
    return RGBDFrame(index, index, T, INTR, np.zeros((480, 640, 3), np.uint8), depth)


def test_rays_mark_free_before_the_wall_not_behind():
    g = FreeSpaceGrid(FreeSpaceConfig(voxel_size_m=0.1, pixel_stride=8))
    g.integrate(_wall_frame(0))
    c = g.count_at(np.array([[0.05, 0.05, 1.0], [0.05, 0.05, 0.3], [0.05, 0.05, 1.95],
                             [0.05, 0.05, 2.5], [0.05, 0.05, -0.5], [0.55, 0.35, 1.5]]))
    assert c.tolist() == [1, 1, 0, 0, 0, 1]
    # outside the frustum (x/z > 320/525 ≈ 0.61) nothing is seen
    assert g.count_at(np.array([[1.5, 0.0, 1.0]]))[0] == 0
    # counts are frames, not samples: near the camera many rays share a voxel
    g.integrate(_wall_frame(1))
    assert g.count_at(np.array([[0.05, 0.05, 0.2], [0.05, 0.05, 1.5]])).tolist() == [2, 2]
    # the box grows for a camera elsewhere and keeps what it had
    g.integrate(_wall_frame(2, position=(6.0, 0.0, 0.0)))
    assert g.count_at(np.array([[6.05, 0.05, 1.0], [0.05, 0.05, 1.0]])).tolist() == [1, 2]
    assert g.num_frames == 3 and g.dropped_samples == 0


def test_box_is_capped():
    g = FreeSpaceGrid(FreeSpaceConfig(max_voxels=400_000))
    g.integrate(_wall_frame(0))
    g.integrate(_wall_frame(1, position=(50.0, 0.0, 0.0)))  # would need a far larger box
    assert g.counts.size <= 400_000 and g.dropped_samples > 0
    assert g.count_at(np.array([[0.05, 0.05, 1.0]]))[0] == 1


def test_integrate_is_cheap():
    g = FreeSpaceGrid()
    frames = [_wall_frame(i, depth_m=2.0 + 0.5 * (i % 3)) for i in range(20)]
    g.integrate(frames[0])
    t = time.perf_counter()
    for f in frames:
        g.integrate(f)
    per_frame_ms = (time.perf_counter() - t) / len(frames) * 1e3
    assert per_frame_ms < 30  # ~2-3 ms on one core; generous for loaded CI machines


class _FakeFreeSpace:
    """Free everywhere in the box except inside the leg and, over ``low_unseen``, below 0.6 m."""

    voxel_size_m = 0.1

    def count_at(self, p: np.ndarray) -> np.ndarray:
        p = np.asarray(p)
        free = (p[:, 0] > -1) & (p[:, 0] < 9) & (p[:, 1] > -1) & (p[:, 1] < 4) & (p[:, 2] >= 0) & (p[:, 2] < 2.5)
        leg = (np.abs(p[:, 0] - 2.0) < 0.1) & (np.abs(p[:, 1] - 1.5) < 0.1)
        low_unseen = (p[:, 0] >= 1.5) & (p[:, 0] < 2.5) & (p[:, 1] >= 2.2) & (p[:, 2] < 0.6)
        return np.where(free & ~leg & ~low_unseen, 5, 0)


def _strip_scene():
    """Floor x∈[0,4) y∈[0,3) seen except the strip x∈[1.5,2.5); a leg in the strip; a wall at x=8."""
    xs, ys = np.meshgrid(np.arange(0.025, 4.0, 0.05), np.arange(0.025, 3.0, 0.05), indexing="ij")
    keep = (xs < 1.5) | (xs >= 2.5)
    floor = np.stack([xs[keep], ys[keep], np.zeros(keep.sum())], 1)
    wy, wz = np.meshgrid(np.arange(0.0, 3.0, 0.05), np.arange(0.2, 2.0, 0.05), indexing="ij")
    wall = np.stack([np.full(wy.size, 8.0), wy.ravel(), wz.ravel()], 1)
    leg = np.stack([np.full(20, 2.0), np.full(20, 1.5), np.linspace(0.15, 0.7, 20)], 1)
    pts = np.concatenate([floor, wall])
    normals = np.concatenate([np.tile([0.0, 0.0, 1.0], (len(floor), 1)), np.tile([-1.0, 0.0, 0.0], (len(wall), 1))])
    return pts, normals, leg


def _cell(r, x: float, y: float) -> tuple[int, int]:
    ab, _ = r.grid.world_to_ab(np.array([[x, y, 0.0]]))
    i, j = r.grid.cell_of(ab)[0]
    return int(i), int(j)


def test_seen_through_strip_becomes_traversable():
    pts, normals, leg = _strip_scene()
    up = np.array([0.0, 0.0, 1.0])
    cfg = PlacesConfig(robot_radius_m=0.2, trajectory_as_floor=False)
    r = extract_places(pts, normals, up_world=up, obstacle_points_xyz=leg, config=cfg, free_space=_FakeFreeSpace())
    without = extract_places(pts, normals, up_world=up, obstacle_points_xyz=leg, config=cfg)
    off = extract_places(pts, normals, up_world=up, obstacle_points_xyz=leg,
                         config=PlacesConfig(robot_radius_m=0.2, trajectory_as_floor=False, free_space=False),
                         free_space=_FakeFreeSpace())
    g = r.grid
    strip = _cell(r, 2.0, 0.55)
    assert g.traversable[strip] and g.floor_from_free_space[strip]
    assert not without.grid.traversable[_cell(without, 2.0, 0.55)]
    assert not off.grid.traversable[_cell(off, 2.0, 0.55)] and not off.grid.floor_from_free_space.any()
    # the leg's cell holds an obstacle: never floor
    assert not g.floor[_cell(r, 2.0, 1.5)] and not g.traversable[_cell(r, 2.0, 1.38)]
    # the column is not seen free near the floor: not floor
    assert not g.floor[_cell(r, 2.0, 2.6)]
    # free space far from any observed floor (over a void) is not floor
    assert not g.floor[_cell(r, 6.5, 1.5)] and not g.floor[_cell(r, 4.7, 1.5)]
    assert g.floor[_cell(r, 4.3, 1.5)]  # within free_max_gap_m of the observed floor
    # the seen-through strip joins the two floor halves into more traversable area
    assert g.traversable.sum() > without.grid.traversable.sum() + 50
    assert sum(p.area_m2 for p in r.places) > sum(p.area_m2 for p in without.places)
