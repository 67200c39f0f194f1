"""Long-term memory metrics: one node per object, timelines, and what the memory knows after
each event (``daaam eval memory``, block ``longterm``).

Protocol, for simulator ground truth:

- **Nodes per object**: for every static ground-truth object (one placement, no trajectory)
  visible for at least ``min_visible_s``, the graph objects with a position (``position_xyz``
  or a placement) within ``max(min_reach_m, half its largest side)`` of it. ``found``: at least
  one; ``duplicated``: two or more. ``nodes_per_found_object`` is the mean count over the found
  ones, ``duplicated_share`` the share of found objects with duplicates.
- That count also takes in the nodes of *other* objects within reach (a mug on a table lies
  within the table's reach), so even a perfect memory scores above 1. Two figures go with it:
  ``ground_truth_*``, the same count with the ground truth's own objects as the graph (one node
  per considered object, at each of its placements: what a perfect memory scores), and
  ``*_assigned``, where each graph object counts only for the considered ground-truth object
  nearest to it (at any placement), so a neighbour is not a duplicate and a perfect memory
  scores 1.
- **Timelines**: for the nearest of those nodes, ``|first_seen_s − first visible|`` and
  ``|last_seen_s − last visible|``; median and 90th percentile.
- **Events**: for every ``removed`` and ``moved`` event, the memory as it stands at the end of
  the recording (:meth:`SceneGraph.at`; the simulator's robot passes every room again after
  its events). A graph object *can be* the event's object when its largest side is within a
  factor ``size_factor`` of the ground truth's (a mug is not the table it stood on); it is
  *present* at a position when one of its placements (or, with no placements, its position)
  lies within the object's reach of it, started by then, and is not marked gone
  (``absent_since_s``). A removal is *known* when no such object is present at the removed
  object's place; a move when none is present at its old place and one is at its new place.
- That count too takes in neighbours of a similar size (the bottle beside a removed box is
  "present" at the box's place), so two figures go with it: ``events_known_assigned``, where
  only graph objects whose nearest ground-truth object (of any visibility) is the event's object count
  (before, at the old place and at the new one), and ``events_known_by_ground_truth``, how many
  events a perfect memory knows under the first count (none of the other static objects of a
  fitting size lies within reach of the old place).

Nothing here imports the CLI.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from daaam_cli.core.scene_graph import ObjectNode, SceneGraph
from daaam_cli.errors import InputError
from daaam_cli.evaluate.memory import GroundTruthObject, stat_of

EVENT_TYPES = ("removed", "moved")


def load_events(path: Path) -> tuple[list[dict[str, Any]], float | None]:
    """(the ``removed`` and ``moved`` events in time order, the recording's ``duration_s``, None
    when the file has none) of a simulator ``ground_truth.json``."""
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise InputError(f"ground-truth file '{path}' cannot be read: {exc}") from None
    events = []
    for k, ev in enumerate(doc.get("events") or []):
        if not isinstance(ev, dict) or ev.get("type") not in EVENT_TYPES:
            continue
        where = "position_xyz" if ev["type"] == "removed" else "from_xyz"
        try:
            events.append({**ev, "t_s": float(ev["t_s"]), where: [float(x) for x in ev[where]]})
        except (KeyError, TypeError, ValueError):
            raise InputError(f"ground-truth file '{path}': events[{k}] ({ev['type']}) needs t_s and {where}") from None
    duration = doc.get("duration_s")
    if duration is not None and not isinstance(duration, (int, float)):
        raise InputError(f"ground-truth file '{path}': 'duration_s' is not a number")
    return sorted(events, key=lambda e: e["t_s"]), None if duration is None else float(duration)


def _positions(o: ObjectNode) -> np.ndarray:
    """(N, 3): the object's position and the positions of its placements."""
    return np.stack([np.asarray(o.position_xyz, np.float64)]
                    + [np.asarray(p.position_xyz, np.float64) for p in o.placements])


def present_at(o: ObjectNode, xyz: np.ndarray, t_s: float, radius_m: float) -> bool:
    """Whether the memory shows ``o`` at ``xyz`` at ``t_s`` (see the module docstring)."""
    if o.dynamic:
        return False
    xyz = np.asarray(xyz, np.float64)
    if not o.placements:
        return o.first_seen_s <= t_s and float(np.linalg.norm(np.asarray(o.position_xyz) - xyz)) <= radius_m
    return any(p.present_at(t_s) and float(np.linalg.norm(np.asarray(p.position_xyz) - xyz)) <= radius_m
               for p in o.placements)


def _distances(positions: Sequence[np.ndarray], xyz: np.ndarray) -> np.ndarray:
    """For each (N, 3) set of positions, its distance to ``xyz`` (the nearest of its points)."""
    return np.array([float(np.linalg.norm(p - xyz, axis=1).min()) for p in positions]) if positions else np.zeros(0)


def _nearest(positions: Sequence[np.ndarray], places: Sequence[np.ndarray]) -> list[int]:
    """For each graph object (its positions), the index of the nearest of ``places`` (each a
    ground-truth object's placements); -1 when there are none."""
    if not places:
        return [-1] * len(positions)
    return [int(np.argmin([np.linalg.norm(p[:, None, :] - q[None, :, :], axis=2).min() for q in places]))
            for p in positions]


def _share_duplicated(counts: Sequence[int]) -> float | None:
    return sum(1 for c in counts if c >= 2) / len(counts) if counts else None


def _largest_side(o: ObjectNode) -> float:
    return float(np.max(np.asarray(o.bbox_max_xyz, np.float64) - np.asarray(o.bbox_min_xyz, np.float64)))


def longterm_metrics(graph: SceneGraph, gt_objects: Sequence[GroundTruthObject], events: Sequence[dict[str, Any]],
                     end_s: float, *, min_visible_s: float = 1.0, min_reach_m: float = 0.3,
                     size_factor: float = 2.5) -> dict[str, Any]:
    """Nodes per object, timeline errors and event knowledge (see the module docstring)."""
    objects = [o for o in graph.objects if not o.dynamic]
    positions = [_positions(o) for o in objects]

    def reach_of(g: GroundTruthObject | None) -> float:
        return max(min_reach_m, 0.5 * float(np.max(g.size_xyz))) if g is not None and g.size_xyz is not None \
            else min_reach_m

    considered = [g for g in gt_objects if g.visible_s >= min_visible_s and len(g.placements_xyz)]
    truth = [g.placements_xyz for g in considered]  # a perfect memory: one node per object, at its placements
    owner = _nearest(positions, truth)
    static = [(gi, g) for gi, g in enumerate(considered) if not len(g.trajectory) and len(g.placements_xyz) == 1]
    rows, counts, assigned_counts, floor, first_err, last_err = [], [], [], [], [], []
    for gi, g in static:
        xyz = g.placements_xyz[0]
        reach = reach_of(g)
        dist = _distances(positions, xyz)
        near = np.flatnonzero(dist <= reach)
        mine = [k for k in near if owner[k] == gi]
        floor.append(int(np.count_nonzero(_distances(truth, xyz) <= reach)))
        row: dict[str, Any] = {"gt_id": g.id, "class": g.cls, "nodes": int(near.size), "nodes_assigned": len(mine),
                               "graph_ids": sorted(objects[k].id for k in near)}
        if mine:
            assigned_counts.append(len(mine))
        if near.size:
            counts.append(int(near.size))
            o = objects[int(near[np.argmin(dist[near])])]
            if g.first_visible_s is not None and g.last_visible_s is not None:
                first_err.append(abs(o.first_seen_s - g.first_visible_s))
                last_err.append(abs(o.last_seen_s - g.last_visible_s))
                row.update(first_seen_error_s=round(first_err[-1], 3), last_seen_error_s=round(last_err[-1], 3))
        rows.append(row)

    at_end = graph.at(end_s)
    by_id = {g.id: g for g in gt_objects}
    placed = [g for g in gt_objects if len(g.placements_xyz)]  # an event's object may be seen too briefly
    owner_of = {objects[k].id: placed[i].id for k, i in enumerate(_nearest(positions, [g.placements_xyz for g in placed]))
                if i >= 0}
    in_events = {ev.get("object_id") for ev in events}
    bystanders = [g for g in considered if g.id not in in_events and not len(g.trajectory)
                  and len(g.placements_xyz) == 1 and g.size_xyz is not None]
    event_rows = []
    for ev in events:
        g = by_id.get(ev.get("object_id"))
        reach = reach_of(g)
        side = float(np.max(g.size_xyz)) if g is not None and g.size_xyz is not None else None

        def fits_side(s: float, side: float | None = side) -> bool:
            return side is None or side / size_factor <= s <= side * size_factor

        def fits(o: ObjectNode) -> bool:
            return fits_side(_largest_side(o))

        could_be = [o for o in at_end.objects if fits(o)]
        old = np.asarray(ev["position_xyz"] if ev["type"] == "removed" else ev["from_xyz"], np.float64)
        still = [o.id for o in could_be if present_at(o, old, end_s, reach)]
        before = [o.id for o in graph.at(ev["t_s"]).objects if fits(o) and present_at(o, old, ev["t_s"], reach)]
        row: dict[str, Any] = {"type": ev["type"], "t_s": ev["t_s"], "object_id": ev.get("object_id"),
                               "remembered_before": before, "present_at_old_place": still}
        known: bool | None = not still
        mine = {o.id for o in graph.objects if owner_of.get(o.id) == ev.get("object_id")}
        known_mine: bool | None = not [i for i in still if i in mine]
        if ev["type"] == "moved":
            new = [o.id for o in could_be if present_at(o, np.asarray(ev["to_xyz"], np.float64), end_s, reach)]
            row["present_at_new_place"] = new
            known = known and bool(new)
            known_mine = known_mine and any(i in mine for i in new)
        row["known"] = known if before else None  # never in memory: nothing to know
        row["known_assigned"] = known_mine if any(i in mine for i in before) else None
        row["knowable"] = not any(fits_side(float(np.max(b.size_xyz)))
                                  and float(np.linalg.norm(b.placements_xyz[0] - old)) <= reach for b in bystanders)
        event_rows.append(row)

    found = len(counts)
    duplicated = sum(1 for c in counts if c >= 2)
    return {
        "static_objects": len(static), "found": found, "duplicated": duplicated,
        "duplicated_share": duplicated / found if found else None,
        "nodes_per_found_object": float(np.mean(counts)) if counts else None,
        "ground_truth_duplicated_share": _share_duplicated(floor),
        "ground_truth_nodes_per_found_object": float(np.mean(floor)) if floor else None,
        "found_assigned": len(assigned_counts), "duplicated_share_assigned": _share_duplicated(assigned_counts),
        "nodes_per_found_object_assigned": float(np.mean(assigned_counts)) if assigned_counts else None,
        "first_seen_error_median_s": stat_of(first_err, "median"), "first_seen_error_p90_s": stat_of(first_err, "p90"),
        "last_seen_error_median_s": stat_of(last_err, "median"), "last_seen_error_p90_s": stat_of(last_err, "p90"),
        "events": len(event_rows), "events_known": sum(1 for r in event_rows if r["known"]),
        "events_never_remembered": sum(1 for r in event_rows if r["known"] is None),
        "events_known_assigned": sum(1 for r in event_rows if r["known_assigned"]),
        "events_never_remembered_assigned": sum(1 for r in event_rows if r["known_assigned"] is None),
        "events_known_by_ground_truth": sum(1 for r in event_rows if r["knowable"]),
        "evaluated_at_s": end_s, "objects": rows, "event_rows": event_rows,
    }
