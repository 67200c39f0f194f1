"""Traversability places: up and floor, the 2D field, rectangles and the places graph.

Synthetic rooms are checked exactly, in a z-up world and in a yawed y-down world (like
7-Scenes), with the up vector given and estimated; the real 7-Scenes frames check realism.
"""

from __future__ import annotations

import itertools
import math
import time

import networkx as nx
import numpy as np
import pytest
from conftest import shared_data
from synth_room import ROOM_HALF_XY, cached_sequence

from daaam_cli.mapping.background import BackgroundConfig, BackgroundVolume
from daaam_cli.mapping.lift import FragmentAccumulator
from daaam_cli.mapping.places import (
    PlacesConfig,
    camera_up_world,
    corridor_edges,
    extract_places,
    largest_rectangle,
    resolve_platform,
    tessellate,
    touching_edges,
)

CFG = PlacesConfig()


def _map_room(kind: str):
    seq = cached_sequence(kind, n_frames=48)
    acc = FragmentAccumulator()
    vol = BackgroundVolume(BackgroundConfig(depth_max_m=6.0))
    for f, inst in zip(seq.frames, seq.instance_ids, strict=True):
        for box in seq.boxes:
            m = inst == box.instance_id
            if m.sum() >= 30:
                acc.add(f.index, f.stamp_ns, box.instance_id, m, f)
        vol.integrate(f, inst > 0)
    frags = acc.finalize()
    surf = vol.extract_points()
    obstacles = np.concatenate([fr.points_xyz for fr in frags if not fr.is_dynamic])
    T = np.stack([f.T_world_cam for f in seq.frames])
    return seq, surf, obstacles, T, frags


@pytest.fixture(scope="module", params=["z_up", "y_down"])
def mapped(request):
    return _map_room(request.param)


@pytest.fixture(scope="module", params=["given", "estimated"])
def places(request, mapped):
    seq, surf, obstacles, T, frags = mapped
    up = seq.up_world if request.param == "given" else None
    r = extract_places(surf.points_xyz, surf.normals_xyz, T, up_world=up, obstacle_points_xyz=obstacles)
    assert r.up_source.split("+")[0] == request.param
    return seq, r


def _rect_scene_polygon(seq, place) -> np.ndarray:
    """(4, 2) corners of a place in the scene's floor plane."""
    return seq.to_scene(place.corners_xyz)[:, :2]


def _samples_in_rects(seq, result, step: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Lattice points of the scene floor and a bool: inside any place rectangle."""
    hx, hy = ROOM_HALF_XY
    xs, ys = np.meshgrid(np.arange(-hx, hx, step) + step / 2, np.arange(-hy, hy, step) + step / 2)
    pts = np.stack([xs.ravel(), ys.ravel()], 1)
    inside = np.zeros(len(pts), bool)
    for p in result.places:
        c = _rect_scene_polygon(seq, p)
        o, e1, e2 = c[0], c[1] - c[0], c[3] - c[0]
        s = (pts - o) @ e1 / (e1 @ e1)
        t = (pts - o) @ e2 / (e2 @ e2)
        inside |= (s >= 0) & (s <= 1) & (t >= 0) & (t <= 1)
    return pts, inside


def _dist_to_footprints(seq, pts: np.ndarray) -> np.ndarray:
    """Distance (m) from scene floor points to the nearest static object footprint or wall."""
    hx, hy = ROOM_HALF_XY
    d = np.minimum.reduce([hx - np.abs(pts[:, 0]), hy - np.abs(pts[:, 1])])
    for box in seq.boxes:
        if box.path_end_xyz is not None:
            continue
        c, half = np.asarray(box.centre_xyz[:2]), np.asarray(box.size_xyz[:2]) / 2
        q = np.maximum(np.abs(pts - c) - half, 0.0)
        d = np.minimum(d, np.linalg.norm(q, axis=1))
    return d


def test_up_and_floor_are_found_in_any_world_frame(places):
    seq, r = places
    assert r.floor_found
    angle = math.degrees(math.acos(min(1.0, float(r.up_world @ seq.up_world))))
    assert angle < 1.0
    assert abs(r.floor_height_m - seq.floor_height_m) < 0.02
    for p in r.places:  # floor_xyz is on the floor; centre_xyz on the floor plane
        assert abs(p.floor_xyz @ seq.up_world - seq.floor_height_m) < 0.03
        assert abs(p.centre_xyz @ r.up_world - r.floor_height_m) < 1e-6


def test_camera_up_vector_follows_opencv_y_down():
    for kind, up in (("z_up", [0, 0, 1]), ("y_down", [0, -1, 0])):
        seq = cached_sequence(kind, n_frames=48)
        T = np.stack([f.T_world_cam for f in seq.frames])
        assert camera_up_world(T) @ np.asarray(up, float) > math.cos(math.radians(40))


def test_rectangles_cover_the_free_floor(places):
    seq, r = places
    pts, inside = _samples_in_rects(seq, r)
    free = _dist_to_footprints(seq, pts) > CFG.robot_radius_m + CFG.cell_size_m  # true free space, one cell in
    coverage = inside[free].mean()
    assert coverage >= 0.8, coverage


def test_rectangles_avoid_obstacles_by_the_robot_radius(places):
    seq, r = places
    pts, inside = _samples_in_rects(seq, r, step=0.02)
    d = _dist_to_footprints(seq, pts[inside])
    # obstacles are rasterised into 0.1 m cells, so the clearance is exact to one cell
    assert d.min() >= CFG.robot_radius_m - CFG.cell_size_m, d.min()
    assert len(r.places) >= 6


def test_rectangle_sizes_and_disjointness(places):
    _, r = places
    for p in r.places:
        assert all(CFG.min_side_m - 1e-9 <= s <= CFG.max_side_m + 1e-9 for s in p.size_m), p.size_m
        assert set(p.side_labels) <= {"traversable", "unknown", "non_traversable"}
    for a, b in itertools.combinations(r.places, 2):
        ai0, aj0, ai1, aj1 = a.cell_box
        bi0, bj0, bi1, bj1 = b.cell_box
        assert ai1 < bi0 or bi1 < ai0 or aj1 < bj0 or bj1 < aj0, (a.cell_box, b.cell_box)
    labels = [lab for p in r.places for lab in p.side_labels]
    assert "non_traversable" in labels and "traversable" in labels  # walls / table vs neighbours


def test_places_graph_is_connected_and_edges_join_touching_rectangles(places):
    _, r = places
    g = r.to_networkx()
    assert g.number_of_nodes() == len(r.places) and nx.is_connected(g)
    by_id = {p.place_id: p for p in r.places}
    for e in r.edges:
        a, b = by_id[e.place_a], by_id[e.place_b]
        ai0, aj0, ai1, aj1 = a.cell_box
        bi0, bj0, bi1, bj1 = b.cell_box
        touch_i = (ai1 + 1 == bi0 or bi1 + 1 == ai0) and min(aj1, bj1) - max(aj0, bj0) + 1 >= 2
        touch_j = (aj1 + 1 == bj0 or bj1 + 1 == aj0) and min(ai1, bi1) - max(ai0, bi0) + 1 >= 2
        assert touch_i or touch_j
        assert e.overlap_m >= CFG.min_edge_overlap_m - 1e-9
        # in the world the two rectangles share a side: the nearest corners are on it
        gap = min(np.linalg.norm(pa - pb) for pa in a.corners_xyz for pb in b.corners_xyz)
        assert gap <= max(a.size_m + b.size_m) + 1e-6


def test_rectangles_follow_the_walls(places):
    """The grid axes are aligned with the room's walls, even in the yawed world."""
    seq, r = places
    axis_scene = seq.T_world_scene[:3, :3].T @ r.grid.axis_a_world
    angle = math.degrees(math.atan2(axis_scene[1], axis_scene[0])) % 90.0
    assert min(angle, 90.0 - angle) < 2.0


def test_no_floor_gives_an_empty_result_with_a_reason():
    rng = np.random.default_rng(0)
    wall = np.c_[rng.uniform(0, 3, 2000), np.zeros(2000), rng.uniform(0, 2, 2000)]  # one vertical wall
    normals = np.tile([0.0, 1.0, 0.0], (2000, 1))
    r = extract_places(wall, normals, up_world=np.array([0.0, 0.0, 1.0]))
    assert not r.floor_found and r.places == [] and "floor" in r.note
    with pytest.raises(ValueError, match="up_world or camera poses"):
        extract_places(wall, normals)


def test_floor_cut_out_as_a_fragment_still_counts_as_floor():
    """A floor patch the segmenter lifted into a fragment is missing from the background volume;
    its points at floor height are floor, but a cell that also holds a fragment point above the
    step (a chair leg on a rug) stays an obstacle."""
    rng = np.random.default_rng(1)
    floor = np.c_[rng.uniform(0, 4, 40000), rng.uniform(0, 4, 40000), np.zeros(40000)]
    hole = (floor[:, 0] > 1.0) & (floor[:, 0] < 3.0) & (floor[:, 1] > 1.0) & (floor[:, 1] < 3.0)
    rug = floor[hole] + [0.0, 0.0, 0.01]
    leg = np.c_[np.full(50, 2.0), np.full(50, 2.0), np.linspace(0.0, 0.5, 50)]
    bg, normals = floor[~hole], np.tile([0.0, 0.0, 1.0], ((~hole).sum(), 1))
    up = np.array([0.0, 0.0, 1.0])
    cfg = PlacesConfig(robot_radius_m=0.1, trajectory_as_floor=False)
    with_rug = extract_places(bg, normals, up_world=up, obstacle_points_xyz=np.r_[rug, leg], config=cfg)
    without = extract_places(bg, normals, up_world=up, obstacle_points_xyz=np.r_[rug, leg],
                             config=PlacesConfig(robot_radius_m=0.1, trajectory_as_floor=False,
                                                 fragment_floor=False))
    g = with_rug.grid
    centre = g.cell_of(np.array([[1.5, 1.5]]))[0]
    leg_cell = g.cell_of(np.array([[2.0, 2.0]]))[0]
    assert g.traversable[tuple(centre)] and not without.grid.traversable[tuple(centre)]
    assert not g.traversable[tuple(leg_cell)] and g.obstacle_count[tuple(leg_cell)] > 0
    assert sum(p.area_m2 for p in with_rug.places) > sum(p.area_m2 for p in without.places) + 2.0


# -- tessellation unit checks ------------------------------------------------------------------

def _brute_largest(free: np.ndarray, min_cells: int) -> int:
    H, W = free.shape
    best = 0
    for i0 in range(H):
        for i1 in range(i0 + min_cells - 1, H):
            for j0 in range(W):
                for j1 in range(j0 + min_cells - 1, W):
                    if free[i0:i1 + 1, j0:j1 + 1].all():
                        best = max(best, (i1 - i0 + 1) * (j1 - j0 + 1))
    return best


def test_largest_rectangle_matches_brute_force():
    rng = np.random.default_rng(1)
    for _trial in range(25):
        free = rng.random((9, 11)) < 0.8
        for min_cells in (1, 2, 3):
            r = largest_rectangle(free, min_cells)
            best = _brute_largest(free, min_cells)
            if r is None:
                assert best == 0
                continue
            i0, j0, i1, j1 = r
            assert free[i0:i1 + 1, j0:j1 + 1].all() and min(i1 - i0, j1 - j0) + 1 >= min_cells
            assert (i1 - i0 + 1) * (j1 - j0 + 1) == best


def test_tessellation_caps_sides_and_connects_an_l_shaped_corridor():
    free = np.zeros((60, 60), bool)
    free[5:55, 5:15] = True  # 5 m long, 1 m wide
    free[45:55, 5:55] = True  # the foot of the L
    rects = tessellate(free, min_cells=4, max_cells=20)
    covered = np.zeros_like(free)
    for i0, j0, i1, j1 in rects:
        assert 4 <= i1 - i0 + 1 <= 20 and 4 <= j1 - j0 + 1 <= 20
        assert free[i0:i1 + 1, j0:j1 + 1].all() and not covered[i0:i1 + 1, j0:j1 + 1].any()
        covered[i0:i1 + 1, j0:j1 + 1] = True
    assert covered.sum() == free.sum()
    g = nx.Graph()
    g.add_nodes_from(range(len(rects)))
    g.add_edges_from((a, b) for a, b, _ in touching_edges(rects, 2))
    assert nx.is_connected(g)


def test_rooms_joined_by_a_passage_narrower_than_a_rectangle_get_a_corridor_edge():
    free = np.zeros((30, 50), bool)
    free[5:15, 2:12] = True  # room A: 1 m x 1 m
    free[5:15, 38:48] = True  # room B
    free[9:11, 12:38] = True  # 2 cells (0.2 m) wide, 2.6 m long: too thin for a 0.4 m rectangle
    rects = tessellate(free, min_cells=4, max_cells=20)
    assert len(rects) == 2 and touching_edges(rects, 2) == []
    edges = corridor_edges(free, rects)
    assert [(a, b) for a, b, _ in edges] == [(0, 1)]
    # walking distance centre to centre: 36 cells along b plus the step across
    assert 36 <= edges[0][2] <= 40
    # cut the passage: no edge
    cut = free.copy()
    cut[9:11, 25] = False
    assert corridor_edges(cut, rects) == []
    # already connected pairs (touching rectangles) keep their side edge only
    assert corridor_edges(free, rects, connected={(0, 1)}) == []


def test_corridor_edges_join_a_chain_not_all_pairs():
    free = np.zeros((12, 80), bool)
    for j in (2, 32, 62):
        free[2:10, j:j + 8] = True  # three rooms in a row
    free[5:7, 10:62] = True  # one thin passage along all of them
    rects = sorted(tessellate(free, min_cells=4, max_cells=20), key=lambda r: r[1])
    pairs = [(a, b) for a, b, _ in corridor_edges(free, rects)]
    assert pairs == [(0, 1), (1, 2)]


def test_platform_sets_the_footprint():
    cfg = PlacesConfig()
    assert resolve_platform(cfg, "handheld") == (
        PlacesConfig(robot_radius_m=cfg.handheld_radius_m, trajectory_radius_m=cfg.handheld_trajectory_radius_m),
        "handheld")
    for hint in ("robot", "unknown", None):
        assert resolve_platform(cfg, hint) == (cfg, "robot")
    forced = PlacesConfig(platform="robot")
    assert resolve_platform(forced, "handheld") == (forced, "robot")
    person = PlacesConfig(platform="handheld", handheld_radius_m=0.12)
    assert resolve_platform(person, None)[0].robot_radius_m == 0.12


# -- the real 7-Scenes frames ------------------------------------------------------------------

@pytest.fixture(scope="module")
def kitchen():
    from frames_7scenes import load_frames, up_world_7scenes

    root = shared_data("7scenes_redkitchen_tsdf")
    frames = load_frames(root, range(0, 500, 5))
    vol = BackgroundVolume()
    times = []
    for f in frames:
        t0 = time.perf_counter()
        vol.integrate(f)
        times.append(time.perf_counter() - t0)
    T = np.stack([f.T_world_cam for f in frames])
    return vol, T, up_world_7scenes(root), float(np.median(times))


def test_7scenes_background_volume_is_not_empty(kitchen):
    vol, _, _, median_s = kitchen
    assert vol.num_frames == 100 and vol.num_blocks > 100
    assert len(vol.extract_mesh().triangles) > 10000 and len(vol.extract_points()) > 5000
    assert median_s < 0.1  # ≈ 6 ms on one free core; loose for a loaded machine


@pytest.mark.parametrize("up_from", ["gravity", "estimated"])
def test_7scenes_places_on_the_floor(kitchen, up_from):
    vol, T, up_gravity, _ = kitchen
    surf = vol.extract_points()
    r = extract_places(surf.points_xyz, surf.normals_xyz, T, up_world=up_gravity if up_from == "gravity" else None)
    assert r.floor_found and r.up_world @ up_gravity > math.cos(math.radians(3.0))
    cam_height = float(np.mean(T[:, :3, 3] @ r.up_world)) - r.floor_height_m
    assert 1.0 <= cam_height <= 1.6, cam_height
    assert len(r.places) >= 1
    for p in r.places:
        assert abs(p.floor_xyz @ r.up_world - r.floor_height_m) < 0.05
        # near where the camera went (the kitchen is about 4 m across)
        assert np.min(np.linalg.norm(T[:, :3, 3] - p.centre_xyz, axis=1)) < 3.0
    assert r.grid.traversable.sum() * r.grid.cell_size_m ** 2 > 0.5


def test_place_views_are_read_in_frame_order_and_each_place_takes_its_floor_s_colour():
    from daaam_cli.core.types import CameraIntrinsics, RGBDFrame
    from daaam_cli.describe.places import describe_places
    from daaam_cli.models.registry import make_describer

    w, h = 64, 48
    intr = CameraIntrinsics(40.0, 40.0, 32.0, 24.0, w, h)
    down = np.diag([1.0, -1.0, -1.0])  # camera looking straight down at the floor (z = 0)
    poses, frames = [], {}
    for k in range(90):  # a pass over a red floor (x < 2) and then a blue one
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = down, [0.05 * k, 0.0, 1.5]
        rgb = np.zeros((h, w, 3), np.uint8)
        rgb[:] = (200, 30, 30) if 0.05 * k < 2.0 else (30, 30, 200)
        frames[k] = RGBDFrame(k, k * 10**8, T, intr, rgb, np.full((h, w), 1.5, np.float32), {})
        poses.append(T)
    asked = []

    def get_frame(index):
        asked.append(index)
        return frames[index]

    out = describe_places([5, 9], np.array([[3.2, 0.0, 0.0], [1.0, 0.0, 0.0]]), np.array([[1.0, 1.0]] * 2),
                          np.arange(90), np.stack(poses), intr.K, (w, h), get_frame, make_describer(),
                          np.array([0.0, 0.0, 1.0]), views=3, radius_m=0.3)
    assert asked == sorted(asked) and len(asked) == 6  # both places' views, in file order
    assert [p.place_id for p in out] == [5, 9]
    assert "blue" in out[0].text and "red" in out[1].text and [p.votes for p in out] == [3, 3]
