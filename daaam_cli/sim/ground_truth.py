"""``ground_truth.json`` (format ``daaam.sim.ground_truth``): the simulated world, documented in
``docs/sim_ground_truth.md``. Visibility is measured on the rendered instance images.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from daaam_cli.sim.events import Person
from daaam_cli.sim.objects import PERSON_CLASS, person_rest_bounds
from daaam_cli.sim.scene import Scene

FORMAT = "daaam.sim.ground_truth"
SCHEMA_VERSION = "1.0"

VISIBILITY_RULE = (
    "An object is visible in a frame when at least {n} pixels of the instance image carry its id. "
    "Consecutive visible frames form one interval [time of the first, time of the last]; a single "
    "visible frame gives [t, t]. visible_pixels_total sums the object's pixels over all frames."
)


class VisibilityTracker:
    """Per-frame pixel counts of every instance id."""

    def __init__(self, max_id: int, min_pixels: int):
        self.max_id = max_id
        self.min_pixels = min_pixels
        self.counts: list[np.ndarray] = []
        self.times: list[float] = []

    def add(self, t_s: float, instance: np.ndarray) -> np.ndarray:
        counts = np.bincount(instance.ravel(), minlength=self.max_id + 1)[: self.max_id + 1].astype(np.int64)
        self.counts.append(counts)
        self.times.append(t_s)
        return counts

    def intervals(self, object_id: int) -> list[list[float]]:
        out: list[list[float]] = []
        prev = False
        for t, c in zip(self.times, self.counts, strict=True):
            vis = bool(c[object_id] >= self.min_pixels)
            if vis and prev:
                out[-1][1] = t
            elif vis:
                out.append([t, t])
            prev = vis
        return out

    def total_pixels(self, object_id: int) -> int:
        return int(sum(int(c[object_id]) for c in self.counts))

    def visible_frames(self, object_id: int) -> int:
        return int(sum(1 for c in self.counts if c[object_id] >= self.min_pixels))


def _r(x: float, nd: int = 4) -> float:
    return round(float(x), nd)


def _xyz(v: Any, nd: int = 4) -> list[float]:
    return [_r(a, nd) for a in v]


def article(word: str) -> str:
    return "an" if word[:1].lower() in "aeiou" else "a"


def describe(cls: str, color: str, height_m: float, room: str, support: tuple[str, str] | None) -> str:
    """A reference sentence, e.g. "a red chair about 0.9 m tall in the kitchen"."""
    on = f" on the {support[0]} {support[1]}" if support else ""
    tall = f"{height_m * 100:.0f} cm" if height_m < 0.25 else f"{height_m:.1f} m"
    return f"{article(color)} {color} {cls} about {tall} tall{on} in the {room}"


def build_ground_truth(*, scene: Scene, person: Person | None, agent: list[dict], frame_times: list[float],
                       visibility: VisibilityTracker, events: list[dict], intrinsics: dict, camera: dict,
                       topics: dict, seed: int, time_origin_ns: int, rate_hz: float, producer: dict,
                       config_hash: str) -> dict:
    objects = []
    for obj in scene.objects:
        placements = []
        for i, p in enumerate(obj.placements):
            lo, hi = obj.bounds(i)
            placements.append({"position_xyz": _xyz(0.5 * (lo + hi)), "start_s": _r(p.start_s, 6),
                               "end_s": None if p.end_s is None else _r(p.end_s, 6), "room": p.room,
                               "support_id": p.support_id, "yaw": _r(p.yaw)})
        lo, hi = obj.bounds(0)
        size = hi - lo
        first = obj.placements[0]
        support = scene.object(first.support_id) if first.support_id is not None else None
        objects.append({
            "id": obj.id, "class": obj.cls, "color": obj.color, "color_rgb": list(obj.rgb),
            "description": describe(obj.cls, obj.color, float(size[2]), first.room,
                                    (support.color, support.cls) if support else None),
            "size_xyz": _xyz(size), "room": first.room, "placements": placements,
            "visible_intervals_s": [[_r(a, 6), _r(b, 6)] for a, b in visibility.intervals(obj.id)],
            "visible_frames": visibility.visible_frames(obj.id),
            "visible_pixels_total": visibility.total_pixels(obj.id),
        })
    if person is not None:
        lo, hi = person_rest_bounds()
        traj = []
        for t in frame_times:
            pose = person.pose(t)
            if pose is not None:  # x, y where it walks; z the centre height of the standing person's box
                traj.append([_r(t, 6), _r(pose[0]), _r(pose[1]), _r(0.5 * (lo[2] + hi[2]))])
        first_room = scene.room_at(traj[0][1], traj[0][2]) if traj else None
    if person is not None and traj:  # a recording cut short (sim.max_frames) may end before the walk
        objects.append({
            "id": person.id, "class": PERSON_CLASS, "color": person.color, "color_rgb": list(person.rgb),
            "description": f"a person in {article(person.color)} {person.color} shirt walking through the "
                           f"{first_room.name if first_room else 'house'}",
            "size_xyz": _xyz(hi - lo),
            "room": first_room.name if first_room else None, "placements": [], "trajectory": traj,
            "visible_intervals_s": [[_r(a, 6), _r(b, 6)] for a, b in visibility.intervals(person.id)],
            "visible_frames": visibility.visible_frames(person.id),
            "visible_pixels_total": visibility.total_pixels(person.id),
        })
    by_id = {o["id"]: o for o in objects}
    event_records = []
    for e in events:
        rec = dict(e)
        if e["type"] == "moved":
            o = by_id[e["object_id"]]
            rec["from_xyz"] = o["placements"][-2]["position_xyz"]
            rec["to_xyz"] = o["placements"][-1]["position_xyz"]
        elif e["type"] in ("removed", "appeared"):
            rec["position_xyz"] = by_id[e["object_id"]]["placements"][0]["position_xyz"]
        event_records.append(rec)
    if person is not None:
        for w in person.walks:
            room = scene.room_at(*w.points_xy[len(w.points_xy) // 2])
            event_records.append({"type": "walk", "object_id": person.id, "start_s": _r(w.t0, 6),
                                  "end_s": _r(w.t1, 6), "room": room.name if room else None,
                                  "path_xy": [_xyz(p) for p in w.points_xy]})
    event_records.sort(key=lambda e: (e.get("t_s", e.get("start_s", 0.0)), e["object_id"]))
    if frame_times:  # a recording cut short (sim.max_frames) shows only the events before its end
        event_records = [e for e in event_records if e.get("t_s", e.get("start_s", 0.0)) <= frame_times[-1]]
    return {
        "format": FORMAT,
        "schema_version": SCHEMA_VERSION,
        "producer": producer,
        "config_hash": config_hash,
        "seed": seed,
        "time_origin_ns": time_origin_ns,
        "rate_hz": rate_hz,
        "num_frames": len(frame_times),
        "duration_s": _r(frame_times[-1], 6) if frame_times else 0.0,
        "world_frame": {"name": "world", "up": [0.0, 0.0, 1.0]},
        "intrinsics": intrinsics,
        "camera": camera,
        "topics": topics,
        "visibility_rule": VISIBILITY_RULE.format(n=visibility.min_pixels),
        "visibility_min_pixels": visibility.min_pixels,
        "rooms": [{"name": r.name, "polygon_xy": [_xyz(p) for p in r.polygon_xy]} for r in scene.rooms],
        "doors": [{"center_xy": _xyz(d.center_xy), "width_m": d.width,
                   "rooms": [scene.rooms[d.rooms[0]].name, scene.rooms[d.rooms[1]].name]} for d in scene.doors],
        "objects": objects,
        "agent": agent,
        "events": event_records,
    }
