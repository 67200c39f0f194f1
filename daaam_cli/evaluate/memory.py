"""Memory metrics that need no LLM: a scene graph against simulator ground truth.

Protocol (``daaam eval memory``):

- **Ground-truth objects considered**: those visible for at least ``min_visible_s`` in total
  (sum of ``visible_intervals_s``).
- **Matching**: one-to-one (Hungarian, on distance) between considered ground-truth objects
  and graph objects; a pair counts when its distance is at most ``match_radius_m``. The
  distance accepts any placement of a moved object (the nearest of the ground-truth
  placements to any of the graph object's positions: ``position_xyz``, its placements and
  trajectory); for a moving agent (a ground-truth ``trajectory``) a graph position is
  compared with where the agent was at that position's time.
- **recall** = matched / considered ground-truth objects; **precision** = matched / graph
  objects.
- **position error** (m): the matched distances; **first/last-seen error** (s):
  ``|first_seen_s − first visible|``, ``|last_seen_s − last visible|`` of matched pairs
  (median, mean and 90th percentile).
- **counting** per class of the considered objects: a graph object counts as the class its
  detector ``class_name`` names (the simulator's classes map to COCO names where one exists:
  mug → cup, table → dining table, sofa → couch, monitor → tv, ...; :data:`SIM_TO_COCO`);
  an object without a class counts as the ground-truth class word its description mentions
  (or its plural) before any other (so "a red mug on the pink table" counts as a mug, not a
  table); against the number of considered ground-truth objects of that class; accuracy =
  classes counted exactly.
- **classes**: how many graph objects have a class, and for matched objects of a class with
  a COCO name, how many have that class (``class_accuracy``).
- **size error** (m): for matched objects, the mean over the three axes of
  ``|graph box extent − ground-truth size_xyz|``.
- **retrieval top-k** (paper Table 4 protocol on the scene graph): for each considered
  ground-truth object, ``semantic_search`` with its reference ``description`` over the whole
  graph; a hit at k when its matched graph object is among the first k results (an
  unmatched object is a miss).

File reading lives here too; nothing here imports the CLI.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from daaam_cli.core.scene_graph import ObjectNode, SceneGraph
from daaam_cli.errors import InputError
from daaam_cli.query.tools import EmbedFn, FeatureIndex

METRIC_FORMAT = "daaam.eval.memory"
METRIC_SCHEMA_VERSION = 1
RETRIEVAL_K: tuple[int, ...] = (1, 5, 10)
_PLURALS = {"box": "boxes", "shelf": "shelves", "person": "people", "bench": "benches", "glass": "glasses"}
_MAX_TRAJ = 400
SIM_TO_COCO: dict[str, str] = {
    "table": "dining table", "chair": "chair", "sofa": "couch", "bed": "bed", "plant": "potted plant",
    "mug": "cup", "bottle": "bottle", "monitor": "tv", "laptop": "laptop", "book": "book", "vase": "vase",
    "person": "person",
}
"""Simulator class → the COCO-80 name a detector gives it (classes without one: shelf, cabinet, lamp, bin, box)."""


@dataclass(frozen=True)
class GroundTruthObject:
    """One ground-truth object: placements (static or moved) or a trajectory (moving agent)."""

    id: int | str
    cls: str
    color: str
    description: str
    placements_xyz: np.ndarray  # (P, 3) bounding-box centres, world frame, m
    trajectory: np.ndarray  # (T, 4) rows of t_s, x, y, z (empty for objects with placements)
    visible_intervals_s: tuple[tuple[float, float], ...]
    size_xyz: np.ndarray | None = None  # (3,) world-axis-aligned extent, m (first placement)

    @property
    def visible_s(self) -> float:
        return float(sum(b - a for a, b in self.visible_intervals_s))

    @property
    def first_visible_s(self) -> float | None:
        return min((a for a, _ in self.visible_intervals_s), default=None)

    @property
    def last_visible_s(self) -> float | None:
        return max((b for _, b in self.visible_intervals_s), default=None)

    def position_at(self, t_s: np.ndarray) -> np.ndarray:
        """Trajectory position (linear interpolation) at each of ``t_s``, shape (N, 3)."""
        traj = self.trajectory
        return np.stack([np.interp(t_s, traj[:, 0], traj[:, i]) for i in (1, 2, 3)], axis=1)


def load_ground_truth(path: Path) -> list[GroundTruthObject]:
    """Read the objects of a simulator ``ground_truth.json`` (``docs/sim_ground_truth.md``)."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"ground-truth file '{path}' does not exist; `daaam sim` writes one as "
                         "<out>/ground_truth.json") from None
    except json.JSONDecodeError as exc:
        raise InputError(f"ground-truth file '{path}' is not valid JSON: {exc.msg} at line {exc.lineno}") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("objects"), list):
        raise InputError(f"ground-truth file '{path}' has no 'objects' list; expected a simulator ground_truth.json")
    return [_gt_object(item, i, path) for i, item in enumerate(doc["objects"])]


def _gt_object(item: Any, index: int, path: Path) -> GroundTruthObject:
    where = f"ground truth '{path}': objects[{index}]"
    if not isinstance(item, dict) or "id" not in item:
        raise InputError(f"{where} has no 'id'")
    where += f" (id {item['id']})"
    cls = item.get("class")
    if not isinstance(cls, str) or not cls:
        raise InputError(f"{where} has no string 'class'")
    color = item.get("color") if isinstance(item.get("color"), str) else ""
    description = item.get("description") if isinstance(item.get("description"), str) else ""
    try:
        placements = np.array([[float(x) for x in p["position_xyz"]] for p in item.get("placements") or []],
                              dtype=np.float64).reshape(-1, 3)
        trajectory = np.array([[float(x) for x in row] for row in item.get("trajectory") or []],
                              dtype=np.float64).reshape(-1, 4)
        intervals = tuple((float(a), float(b)) for a, b in item.get("visible_intervals_s") or [])
        size = None if item.get("size_xyz") is None else np.asarray([float(x) for x in item["size_xyz"]]).reshape(3)
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{where}: placements need position_xyz [x, y, z], trajectory rows [t_s, x, y, z] and "
                         f"visible_intervals_s [[start_s, end_s], …] ({type(exc).__name__}: {exc})") from None
    if len(placements) == 0 and len(trajectory) == 0:
        raise InputError(f"{where} has neither 'placements' nor a 'trajectory'")
    if len(trajectory):
        trajectory = trajectory[np.argsort(trajectory[:, 0], kind="stable")]
    return GroundTruthObject(item["id"], cls, color, description.strip() or f"a {color} {cls}".replace("  ", " "),
                             placements, trajectory, intervals, size)


def _graph_candidates(o: ObjectNode) -> tuple[np.ndarray, np.ndarray]:
    """(times (N,), positions (N, 3)) at which the graph places ``o``."""
    times = [o.last_seen_s]
    points = [np.asarray(o.position_xyz, dtype=np.float64)]
    for p in o.placements:
        times.append(0.5 * (p.start_s + p.end_s))
        points.append(np.asarray(p.position_xyz, dtype=np.float64))
    traj = list(o.trajectory)[:: max(1, len(o.trajectory) // _MAX_TRAJ)]
    for row in traj:
        times.append(float(row[0]))
        points.append(np.asarray(row[1:4], dtype=np.float64))
    return np.asarray(times), np.stack(points)


def distance_m(gt: GroundTruthObject, o: ObjectNode) -> float:
    """Distance used for matching (see the module docstring)."""
    times, points = _graph_candidates(o)
    if len(gt.trajectory):
        d = np.linalg.norm(points - gt.position_at(times), axis=1)
        return float(d.min())
    d = np.linalg.norm(points[:, None, :] - gt.placements_xyz[None, :, :], axis=2)
    return float(d.min())


def match_objects(gt: Sequence[GroundTruthObject], objects: Sequence[ObjectNode],
                  radius_m: float) -> list[tuple[int, int, float]]:
    """One-to-one matches (gt index, graph index, distance m) within ``radius_m``, Hungarian on distance."""
    if not gt or not objects:
        return []
    from scipy.optimize import linear_sum_assignment

    dist = np.array([[distance_m(g, o) for o in objects] for g in gt])
    big = 1e6
    cost = np.where(dist <= radius_m, dist, big)
    rows, cols = linear_sum_assignment(cost)
    return [(int(r), int(c), float(dist[r, c])) for r, c in zip(rows, cols, strict=True) if dist[r, c] <= radius_m]


def _class_pattern(cls: str) -> re.Pattern[str]:
    words = {cls, _PLURALS.get(cls, cls + "s")}
    return re.compile(r"\b(?:" + "|".join(re.escape(w) for w in sorted(words)) + r")\b", re.IGNORECASE)


def mentions(description: str, cls: str) -> bool:
    """Whether ``description`` names the class ``cls`` (singular or plural, whole words)."""
    return _class_pattern(cls).search(description) is not None


def head_class(description: str, classes: Sequence[str]) -> str | None:
    """The class of ``classes`` that ``description`` names first (None: it names none)."""
    best: tuple[int, int, str] | None = None
    for cls in classes:
        m = _class_pattern(cls).search(description)
        if m is not None and (best is None or (m.start(), -len(cls)) < best[:2]):
            best = (m.start(), -len(cls), cls)
    return None if best is None else best[2]


def stat_of(values: list[float], fn: str) -> float | None:
    """``median``, ``mean`` or ``p90`` (90th percentile) of ``values``; None when there are none."""
    if not values:
        return None
    if fn == "p90":
        return float(np.percentile(values, 90))
    return float(np.median(values)) if fn == "median" else math.fsum(values) / len(values)


def evaluate_memory(graph: SceneGraph, gt_objects: Sequence[GroundTruthObject], embed: EmbedFn | None, *,
                    match_radius_m: float = 0.5, min_visible_s: float = 1.0,
                    retrieval_k: Sequence[int] = RETRIEVAL_K) -> dict[str, Any]:
    """All metrics of the module docstring; ``embed`` None skips retrieval (its metrics are None)."""
    if match_radius_m <= 0:
        raise InputError(f"match radius must be positive, found {match_radius_m}")
    considered = [g for g in gt_objects if g.visible_s >= min_visible_s]
    objects = list(graph.objects)
    matches = match_objects(considered, objects, match_radius_m)
    by_gt = {gi: (oi, d) for gi, oi, d in matches}

    pos_err = [d for _, _, d in matches]
    first_err: list[float] = []
    last_err: list[float] = []
    rows: list[dict[str, Any]] = []
    colour_hits: list[bool] = []
    size_err: list[float] = []
    class_hits: list[bool] = []
    for gi, g in enumerate(considered):
        row: dict[str, Any] = {"gt_id": g.id, "class": g.cls, "description": g.description,
                               "visible_s": round(g.visible_s, 3), "graph_id": None}
        if gi in by_gt:
            oi, d = by_gt[gi]
            o = objects[oi]
            fe = abs(o.first_seen_s - g.first_visible_s) if g.first_visible_s is not None else None
            le = abs(o.last_seen_s - g.last_visible_s) if g.last_visible_s is not None else None
            if fe is not None:
                first_err.append(fe)
            if le is not None:
                last_err.append(le)
            texts = [o.description] + [h.description for h in o.history]
            colour_ok = bool(g.color) and any(_class_pattern(g.color).search(t.lower()) for t in texts)
            colour_hits.append(colour_ok)
            if g.size_xyz is not None and not len(g.trajectory):
                extent = np.asarray(o.bbox_max_xyz, dtype=np.float64) - np.asarray(o.bbox_min_xyz, dtype=np.float64)
                size_err.append(float(np.abs(extent - g.size_xyz).mean()))
                row["size_error_m"] = round(size_err[-1], 4)
            if g.cls in SIM_TO_COCO:
                class_hits.append(o.class_name == SIM_TO_COCO[g.cls])
            row["graph_class"] = o.class_name
            row.update(graph_id=o.id, graph_description=o.description, distance_m=round(d, 4),
                       colour_named=colour_ok,
                       first_seen_error_s=None if fe is None else round(fe, 3),
                       last_seen_error_s=None if le is None else round(le, 3))
        rows.append(row)

    counting: dict[str, dict[str, Any]] = {}
    all_classes = sorted({g.cls for g in gt_objects})
    coco_to_sim = {c: s for s, c in SIM_TO_COCO.items() if s in all_classes}
    heads = [coco_to_sim.get(o.class_name or "") if o.class_name else head_class(o.description, all_classes)
             for o in objects]
    for cls in sorted({g.cls for g in considered}):
        gt_n = sum(1 for g in considered if g.cls == cls)
        pred_n = sum(1 for h in heads if h == cls)
        counting[cls] = {"ground_truth": gt_n, "predicted": pred_n, "correct": pred_n == gt_n,
                         "abs_error": abs(pred_n - gt_n)}

    retrieval: dict[str, Any] = {f"top{k}": None for k in retrieval_k}
    retrieval_matched: dict[str, Any] = {f"top{k}": None for k in retrieval_k}
    if embed is not None and considered:
        index = FeatureIndex(objects)
        kmax = max(retrieval_k)
        queries = embed([g.description for g in considered])
        ranks: list[int | None] = []
        for gi in range(len(considered)):
            rank = None
            if gi in by_gt and len(index):
                target = objects[by_gt[gi][0]].id
                hits = index.search(queries[gi], kmax, query_text=considered[gi].description)
                rank = next((r + 1 for r, (o, _) in enumerate(hits) if o.id == target), None)
            ranks.append(rank)
            rows[gi]["retrieval_rank"] = rank
        matched_ranks = [r for gi, r in enumerate(ranks) if gi in by_gt]
        for k in retrieval_k:
            retrieval[f"top{k}"] = sum(1 for r in ranks if r is not None and r <= k) / len(ranks)
            if matched_ranks:
                retrieval_matched[f"top{k}"] = sum(1 for r in matched_ranks if r is not None and r <= k) \
                    / len(matched_ranks)

    n_gt, n_graph, n_match = len(considered), len(objects), len(matches)
    recall = n_match / n_gt if n_gt else None
    precision = n_match / n_graph if n_graph else None
    f1 = (2 * recall * precision / (recall + precision)) if recall and precision else (
        0.0 if recall is not None and precision is not None else None)
    metrics: dict[str, Any] = {
        "recall": recall, "precision": precision, "f1": f1,
        "position_error_median_m": stat_of(pos_err, "median"), "position_error_mean_m": stat_of(pos_err, "mean"),
        "first_seen_error_median_s": stat_of(first_err, "median"), "first_seen_error_mean_s": stat_of(first_err, "mean"),
        "last_seen_error_median_s": stat_of(last_err, "median"), "last_seen_error_mean_s": stat_of(last_err, "mean"),
        "first_seen_error_p90_s": stat_of(first_err, "p90"), "last_seen_error_p90_s": stat_of(last_err, "p90"),
        "colour_accuracy": (sum(colour_hits) / len(colour_hits)) if colour_hits else None,
        "size_error_median_m": stat_of(size_err, "median"),
        "objects_with_class": sum(1 for o in objects if o.class_name),
        "objects_with_class_share": (sum(1 for o in objects if o.class_name) / n_graph) if n_graph else None,
        "class_accuracy": (sum(class_hits) / len(class_hits)) if class_hits else None,
        "counting_accuracy": (sum(1 for c in counting.values() if c["correct"]) / len(counting)) if counting else None,
        "counting_mean_abs_error": stat_of([float(c["abs_error"]) for c in counting.values()], "mean"),
        **{f"retrieval_top{k}": retrieval[f"top{k}"] for k in retrieval_k},
        **{f"retrieval_top{k}_matched": retrieval_matched[f"top{k}"] for k in retrieval_k},
        "num_gt_objects": len(gt_objects), "num_gt_considered": n_gt, "num_graph_objects": n_graph,
        "num_matched": n_match, "num_retrieval_queries": n_gt if embed is not None else 0,
    }
    return {
        "format": METRIC_FORMAT,
        "schema_version": METRIC_SCHEMA_VERSION,
        "settings": {"match_radius_m": match_radius_m, "min_visible_s": min_visible_s,
                     "retrieval_k": list(retrieval_k), "retrieval_over": "whole graph (no temporal filter)",
                     "text_model": graph.feature_models.get("text") if isinstance(graph.feature_models, dict)
                     else None},
        "metrics": metrics,
        "counting": counting,
        "objects": rows,
        "unmatched_graph_ids": sorted(objects[i].id for i in set(range(n_graph)) - {oi for _, oi, _ in matches}),
    }


def load_rooms(path: Path) -> list[tuple[str, np.ndarray]]:
    """(name, (K, 2) polygon) of the rooms of a simulator ground_truth.json (may be empty)."""
    doc = json.loads(Path(path).read_text(encoding="utf-8"))
    rooms = []
    for k, r in enumerate(doc.get("rooms") or []):
        try:
            rooms.append((str(r["name"]), np.asarray(r["polygon_xy"], dtype=np.float64).reshape(-1, 2)))
        except (KeyError, TypeError, ValueError):
            raise InputError(f"ground-truth file '{path}': rooms[{k}] needs 'name' and 'polygon_xy'") from None
    return rooms


def _room_of(xy: np.ndarray, rooms: list[tuple[str, np.ndarray]]) -> str | None:
    from matplotlib.path import Path as PolyPath

    for name, poly in rooms:
        if PolyPath(poly).contains_point((float(xy[0]), float(xy[1]))):
            return name
    return None


def region_metrics(graph: SceneGraph, rooms: list[tuple[str, np.ndarray]]) -> dict[str, Any]:
    """Region purity against the ground-truth rooms (world z-up, as the simulator writes).

    ``purity``: share of places whose region's majority room is their own room;
    ``rooms_recovered``: rooms that are the majority room of at least one region.
    """
    if not rooms or not graph.regions:
        return {"purity": None, "regions": len(graph.regions), "rooms": len(rooms), "rooms_recovered": 0,
                "per_region": []}
    room_of_place = {p.id: _room_of(np.asarray(p.position_xyz)[:2], rooms) for p in graph.places}
    total = agree = 0
    per_region = []
    majority_rooms = set()
    for r in graph.regions:
        names = [room_of_place.get(pid) for pid in r.place_ids]
        names = [n for n in names if n is not None]
        if not names:
            continue
        top = max(set(names), key=names.count)
        majority_rooms.add(top)
        total += len(names)
        agree += names.count(top)
        per_region.append({"region_id": r.id, "name": r.name, "majority_room": top,
                           "purity": round(names.count(top) / len(names), 4), "places": len(names)})
    return {"purity": agree / total if total else None, "regions": len(graph.regions), "rooms": len(rooms),
            "rooms_recovered": len(majority_rooms), "per_region": per_region}


def moved_object_metrics(graph: SceneGraph, gt_objects: Sequence[GroundTruthObject],
                         radius_m: float = 0.5) -> list[dict[str, Any]]:
    """For each ground-truth object with several placements: the nearest graph object to each
    placement, and whether one lies within ``radius_m`` (was each position remembered?)."""
    out = []
    pos = np.asarray([o.position_xyz for o in graph.objects], dtype=np.float64).reshape(-1, 3)
    for g in gt_objects:
        if len(g.placements_xyz) < 2:
            continue
        found = []
        for xyz in np.asarray(g.placements_xyz, dtype=np.float64):
            if len(pos) == 0:
                found.append({"position_xyz": xyz.tolist(), "nearest_graph_id": None, "distance_m": None})
                continue
            d = np.linalg.norm(pos - xyz, axis=1)
            k = int(np.argmin(d))
            found.append({"position_xyz": [round(float(v), 3) for v in xyz], "nearest_graph_id": graph.objects[k].id,
                          "distance_m": round(float(d[k]), 3), "found": bool(d[k] <= radius_m),
                          "graph_seen_s": [round(graph.objects[k].first_seen_s, 2),
                                           round(graph.objects[k].last_seen_s, 2)]})
        out.append({"gt_id": g.id, "class": g.cls, "placements": found})
    return out
