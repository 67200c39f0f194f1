"""Cost of ``optimize`` and ``cluster`` against the number of nodes (1k and 10k objects).

Synthetic inputs at constant density (the area grows with the number of objects): N objects
in a square of rooms of 6 m × 6 m (45 objects per room), 1.2 N fragments (a fifth of the objects
seen twice, as two fragments in disjoint frames with near-equal features), about N / 5 places (a
3 × 3 grid of 2 m squares per room, 4-neighbour edges, features = the room's prototype + noise),
a 2000-pose trajectory along the middle of every row of rooms, and 5 observations per fragment
from its nearest poses. Timed, each with the pure functions the stages
call:

- optimize: ``factor_graph.optimize`` (batch Levenberg–Marquardt: pose priors and
  between-factors, Huber bearing-range factors) and ``reconcile.reconcile``;
- cluster: ``regions.trajectory_edges``, ``regions.place_regions`` (Louvain),
  ``cluster.stage.absorb_small_regions``, objects → nearest place (``regions.nearest_index``),
  ``regions.region_visits`` and ``regions.farthest_point_sampling`` of ≤ 20 objects per region.

Prints one row per part with the median milliseconds of 3 calls at each size and the growth ratio 10k / 1k, next to
the 10× of linear growth in the number of objects (the pose count is fixed, so the factor
graph's variables grow less than 10×). Usage: ``python benchmarks/bench_optimize_cluster.py
[--sizes 1000,10000] [--poses 2000]``; about 30 s on one core.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402

DIM = 384
ROOM_M = 6.0
OBJECTS_PER_ROOM = 45
PLACE_SPACING_M = 2.0
RATE_HZ = 10.0
OBS_PER_FRAGMENT = 5
UP = np.array([0.0, 0.0, 1.0])


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def camera_pose(position_xyz: np.ndarray, forward_xyz: np.ndarray) -> np.ndarray:
    """T_world_cam of a level camera (OpenCV axes: z forward, y down) at ``position_xyz``."""
    z = _unit(np.asarray(forward_xyz, dtype=np.float64))
    y = -UP
    x = np.cross(y, z)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, z], axis=1)
    T[:3, 3] = position_xyz
    return T


def make_world(num_objects: int, num_poses: int, rng: np.random.Generator) -> dict:
    """Every synthetic input of both stages for ``num_objects`` objects."""
    rooms_side = max(1, int(np.ceil(np.sqrt(num_objects / OBJECTS_PER_ROOM))))
    side_m = rooms_side * ROOM_M
    # objects: positions, sizes, features (one shared colour-of-room direction + own)
    obj_xy = rng.uniform(0.3, side_m - 0.3, (num_objects, 2))
    obj_xyz = np.c_[obj_xy, rng.uniform(0.05, 1.5, num_objects)]
    extent = rng.uniform(0.1, 1.0, (num_objects, 3))
    obj_feat = _unit(rng.standard_normal((num_objects, DIM)))
    # trajectory: along the middle of each row of rooms, back and forth, resampled to num_poses
    rows = np.arange(ROOM_M / 2, side_m, ROOM_M)
    corners = []
    for k, y in enumerate(rows):
        xs = (0.3, side_m - 0.3) if k % 2 == 0 else (side_m - 0.3, 0.3)
        corners += [(xs[0], y), (xs[1], y)]
    corners = np.asarray(corners)
    seg = np.linalg.norm(np.diff(corners, axis=0), axis=1)
    s = np.r_[0, np.cumsum(seg)]
    u = np.linspace(0, s[-1], num_poses)
    path_xy = np.c_[np.interp(u, s, corners[:, 0]), np.interp(u, s, corners[:, 1])]
    agent_xyz = np.c_[path_xy, np.full(num_poses, 1.2)]
    fwd = np.gradient(agent_xyz, axis=0)
    fwd[:, 2] = 0
    fwd[np.linalg.norm(fwd, axis=1) < 1e-9] = (1.0, 0, 0)
    T_world_cam = np.stack([camera_pose(p, f) for p, f in zip(agent_xyz, fwd, strict=True)])
    agent_t = np.arange(num_poses) / RATE_HZ
    # fragments: every object once, a fifth of them a second time (disjoint frames)
    from scipy.spatial import cKDTree

    pose_tree = cKDTree(agent_xyz)
    twice = rng.choice(num_objects, num_objects // 5, replace=False)
    frag_obj = np.r_[np.arange(num_objects), twice]
    _, near = pose_tree.query(obj_xyz[frag_obj], k=OBS_PER_FRAGMENT)
    second = np.arange(len(frag_obj)) >= num_objects
    near[second] = (near[second] + num_poses // 2) % num_poses  # seen again much later
    frag_xyz = obj_xyz[frag_obj] + rng.normal(0, 0.03, (len(frag_obj), 3))
    frag_feat = _unit(obj_feat[frag_obj] + rng.normal(0, 0.01, (len(frag_obj), DIM)))
    # observations: the fragment centre in the observing camera, 2 cm noise
    from daaam_cli.optimize.factor_graph import Observation

    T_cam_world = np.linalg.inv(T_world_cam)
    observations = []
    for j, poses in enumerate(near):
        for i in poses:
            p_cam = T_cam_world[i, :3, :3] @ frag_xyz[j] + T_cam_world[i, :3, 3]
            observations.append(Observation(int(i), j, p_cam + rng.normal(0, 0.02, 3)))
    # places: a grid over the floor, features = the room's prototype + noise
    g = np.arange(PLACE_SPACING_M / 2, side_m, PLACE_SPACING_M)
    gx, gy = np.meshgrid(g, g, indexing="ij")
    place_xy = np.c_[gx.ravel(), gy.ravel()]
    place_xyz = np.c_[place_xy, np.zeros(len(place_xy))]
    room_of = (place_xy[:, 0] // ROOM_M).astype(int) * rooms_side + (place_xy[:, 1] // ROOM_M).astype(int)
    prototypes = _unit(rng.standard_normal((rooms_side * rooms_side, DIM)))
    place_feat = _unit(prototypes[room_of] + rng.normal(0, 0.005, (len(place_xy), DIM)))
    place_ids = list(range(len(place_xy)))
    ptree = cKDTree(place_xy)
    edges = sorted((int(a), int(b)) for a, b in ptree.query_pairs(PLACE_SPACING_M * 1.01))
    return {"T_world_cam": T_world_cam, "agent_t": agent_t, "agent_xyz": agent_xyz, "frag_xyz": frag_xyz,
            "frag_extent": extent[frag_obj], "frag_feat": frag_feat, "frag_frames": near, "observations": observations,
            "place_ids": place_ids, "place_xyz": place_xyz, "place_feat": place_feat, "place_size": np.full(
                (len(place_ids), 2), PLACE_SPACING_M), "edges": edges, "rooms": rooms_side ** 2, "obj_feat": obj_feat,
            "obj_xyz": obj_xyz}


REPEATS = 3


def timed(fn):  # -> (result, median ms of REPEATS calls)
    times = []
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        out = fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return out, float(np.median(times))


def run_size(num_objects: int, num_poses: int, seed: int) -> tuple[dict[str, float], dict[str, object]]:
    from daaam_cli.cluster.regions import (
        farthest_point_sampling,
        nearest_index,
        place_regions,
        region_visits,
        trajectory_edges,
    )
    from daaam_cli.cluster.stage import absorb_small_regions
    from daaam_cli.optimize.factor_graph import optimize
    from daaam_cli.optimize.reconcile import FragmentRecord, reconcile

    rng = np.random.default_rng(seed)
    w = make_world(num_objects, num_poses, rng)
    ms: dict[str, float] = {}
    info: dict[str, object] = {}

    init = w["frag_xyz"] + rng.normal(0, 0.05, w["frag_xyz"].shape)
    res, ms["factor graph (LM)"] = timed(lambda: optimize(w["T_world_cam"], init, w["observations"]))
    info["poses"], info["landmarks"], info["factors"] = len(w["T_world_cam"]), len(init), res.num_factors
    info["LM iterations"] = res.iterations
    info["LM ms/iteration"] = f"{ms['factor graph (LM)'] / max(res.iterations, 1):.1f}"
    corrected = res.landmarks_xyz
    info["landmark error before/after (m)"] = (
        f"{np.median(np.linalg.norm(init - w['frag_xyz'], axis=1)):.3f} / "
        f"{np.median(np.linalg.norm(corrected - w['frag_xyz'], axis=1)):.3f}")

    records = [FragmentRecord(
        fragment_id=j, centroid_xyz=corrected[j], bbox_min_xyz=corrected[j] - w["frag_extent"][j] / 2,
        bbox_max_xyz=corrected[j] + w["frag_extent"][j] / 2, frames=np.sort(w["frag_frames"][j]),
        feature=w["frag_feat"][j], descriptions=[(f"object {j}", 0.0, 1.0)], timeline=[(0.0, 1.0)],
        num_observations=OBS_PER_FRAGMENT) for j in range(len(corrected))]
    merged, ms["reconcile"] = timed(lambda: reconcile(records))
    info["fragments → objects"] = f"{len(records)} → {len(merged)} (true {num_objects})"

    traversed, ms["trajectory edges"] = timed(lambda: trajectory_edges(
        w["agent_xyz"], w["place_ids"], w["place_xyz"], UP, 3.0))
    edges = sorted(set(w["edges"]) | set(traversed))
    (mapping, _), ms["place regions (Louvain)"] = timed(lambda: place_regions(
        w["place_ids"], w["place_xyz"], w["place_feat"], edges, seed=0, temperature=0.05))
    area = {p: float(np.prod(w["place_size"][k])) for k, p in enumerate(w["place_ids"])}
    positions = {p: w["place_xyz"][k] for k, p in enumerate(w["place_ids"])}
    mapping, ms["absorb small regions"] = timed(lambda: absorb_small_regions(mapping, edges, area, 6.0, positions))
    info["places / edges / regions"] = f"{len(w['place_ids'])} / {len(edges)} / {len(set(mapping.values()))} " \
                                       f"(true rooms {w['rooms']})"
    place_region = np.asarray([mapping[p] for p in w["place_ids"]])
    obj_xyz = np.stack([o.centroid_xyz for o in merged])
    obj_feat = np.stack([o.feature for o in merged])
    near, ms["objects → regions"] = timed(lambda: nearest_index(obj_xyz, w["place_xyz"], UP))
    obj_region = place_region[near]
    visits, ms["region visits"] = timed(lambda: region_visits(
        w["agent_t"], w["agent_xyz"], w["place_xyz"], place_region, UP, 2.0))
    info["visits"] = sum(len(v) for v in visits.values())

    def fps_all() -> int:
        picked = 0
        for r in np.unique(obj_region):
            picked += len(farthest_point_sampling(obj_feat[obj_region == r], 20))
        return picked

    _, ms["FPS summaries (≤ 20 / region)"] = timed(fps_all)
    return ms, info


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", default="1000,10000", help="Object counts, comma-separated.")
    parser.add_argument("--poses", type=int, default=2000, help="Trajectory poses (factor-graph pose variables).")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    from importlib.metadata import version

    print(f"numpy {np.__version__}, gtsam {version('gtsam')}, networkx {version('networkx')}, "
          f"{os.cpu_count()} CPUs, OMP/OPENBLAS threads {os.environ.get('OMP_NUM_THREADS')}; "
          f"{args.poses} poses, {OBS_PER_FRAGMENT} observations per fragment, places = objects / 5")
    run_size(100, 200, args.seed)  # warm-up: first calls pay imports and networkx's dispatch set-up
    results = []
    for n in sizes:
        t0 = time.perf_counter()
        ms, info = run_size(n, args.poses, args.seed)
        results.append((n, ms, info))
        print(f"  {n} objects done in {time.perf_counter() - t0:.1f} s (including input generation)")
    parts = list(results[0][1])
    head = f"{'part':<30}" + "".join(f"{f'{n} obj (ms)':>16}" for n, _, _ in results)
    if len(results) >= 2:
        head += f"{f'{sizes[-1] // sizes[0]}x objects: ratio':>24}"
    print()
    print(head)
    print("-" * len(head))
    totals = [0.0] * len(results)
    groups = {"factor graph (LM)": "optimize", "reconcile": "optimize"}
    for part in parts:
        row = f"{part:<30}" + "".join(f"{ms[part]:>16.1f}" for _, ms, _ in results)
        if len(results) >= 2:
            row += f"{results[-1][1][part] / max(results[0][1][part], 1e-9):>23.1f}x"
        print(row)
        for k, (_, ms, _) in enumerate(results):
            totals[k] += ms[part]
    for stage in ("optimize", "cluster"):
        vals = [sum(v for p, v in ms.items() if groups.get(p, "cluster") == stage) for _, ms, _ in results]
        row = f"{'= ' + stage + ' total':<30}" + "".join(f"{v:>16.1f}" for v in vals)
        if len(results) >= 2:
            row += f"{vals[-1] / max(vals[0], 1e-9):>23.1f}x"
        print(row)
    if len(results) >= 2:
        print(f"(linear growth in the number of objects would be {sizes[-1] / sizes[0]:.0f}x)")
    print()
    for n, _, info in results:
        print(f"{n} objects: " + "; ".join(f"{k} {v}" for k, v in info.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
