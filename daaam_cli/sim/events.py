"""Dynamic events at known times: objects moved, removed and appearing, and a walking person.

Object events happen while the robot is in another room, between two visits of the room
concerned, so the robot sees the state before and after. Event times are frame midpoints
(``(k + 0.5) / rate``), so no frame is ambiguous about which state it shows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from daaam_cli.sim.objects import PALETTE, PERSON_CLASS, build_model
from daaam_cli.sim.scene import Placement, Scene, SceneObject, footprint_rect, pick_color, place_on_support
from daaam_cli.sim.trajectory import Walk

APPEARING_CLASSES = ("box", "bottle", "mug", "book", "vase")


@dataclass
class Person:
    id: int
    color: str
    walks: list[Walk]

    @property
    def rgb(self) -> tuple[int, int, int]:
        return PALETTE[self.color]

    def pose(self, t_s: float) -> tuple[float, float, float, float] | None:
        for w in self.walks:
            p = w.pose(t_s)
            if p is not None:
                return p
        return None


def _frame_mid(t: float, rate: float) -> float:
    return (math.floor(t * rate) + 0.5) / rate


def room_gaps(frame_rooms: list[int], frame_times: list[float]) -> list[tuple[int, float, float]]:
    """(room, leave time, return time) for each time the robot leaves a room and later comes back."""
    runs: list[tuple[int, float, float]] = []
    for r, t in zip(frame_rooms, frame_times, strict=True):
        if runs and runs[-1][0] == r:
            runs[-1] = (r, runs[-1][1], t)
        else:
            runs.append((r, t, t))
    gaps = []
    for i, (room, _, end) in enumerate(runs):
        if room < 0:
            continue
        for later in runs[i + 1:]:
            if later[0] == room:
                if later[1] - end > 1.0:
                    gaps.append((room, end, later[1]))
                break
    return gaps


def _visited_after(frame_rooms: list[int], frame_times: list[float], t: float) -> set[int]:
    return {r for r, ft in zip(frame_rooms, frame_times, strict=True) if ft > t and r >= 0}


def _room_at_time(frame_rooms: list[int], frame_times: list[float], t: float) -> int:
    i = int(np.searchsorted(frame_times, t, side="right")) - 1
    return frame_rooms[max(i, 0)]


def _taken_on(scene: Scene, support_id: int) -> list[tuple[float, float, float, float]]:
    out = []
    for o in scene.objects:
        for p in o.placements:
            if p.support_id == support_id:
                out.append(footprint_rect(o.model, p.base_xyz, p.yaw))
    return out


def _one_event(kind: str, k: int, gap: tuple[int, float, float] | None, slot: int, n_events: int, n_gaps: int,
               scene: Scene, frame_rooms: list[int], frame_times: list[float], rate: float,
               supports: list[SceneObject], room_index: dict[str, int], touched: set[int],
               rng: np.random.Generator) -> dict | None:
    """Apply one event of ``kind`` (mutating ``scene``) and return its record, or None if it does not fit."""
    if gap is not None:
        room_i, g0, g1 = gap
        per_gap = math.ceil(n_events / n_gaps)
        t = _frame_mid(g0 + (g1 - g0) * (slot + 1) / (per_gap + 1), rate)
        if any(abs(t - e) < 1e-9 for e in _event_times(scene)):
            t = _frame_mid(t + 1.0 / rate, rate)
    else:  # no revisit: the middle of the recording, in a room the robot is not in
        t = _frame_mid(frame_times[-1] * (k + 1) / (n_events + 1), rate)
        here = _room_at_time(frame_rooms, frame_times, t)
        others = [i for i in range(len(scene.rooms)) if i != here]
        if not others:
            return None
        room_i = others[int(rng.integers(len(others)))]
    here = _room_at_time(frame_rooms, frame_times, t)
    later = _visited_after(frame_rooms, frame_times, t) - {here}
    if kind in ("moved", "removed"):
        cands = [o for o in scene.objects if not o.on_floor and o.id not in touched and len(o.placements) == 1
                 and o.placements[0].end_s is None and o.placements[0].start_s == 0.0
                 and room_index[o.placements[0].room] == room_i]
        if not cands:
            return None
        obj = cands[int(rng.integers(len(cands)))]
        old = obj.placements[0]
        if kind == "removed":
            old.end_s = t
            touched.add(obj.id)
            return {"type": "removed", "t_s": t, "object_id": obj.id, "room": old.room}
        dest_rooms = sorted(later - {room_i}) or sorted(later & {room_i})
        for dest in dest_rooms + [r for r in sorted(later) if r not in dest_rooms]:
            spots = [s for s in supports if room_index[s.placements[0].room] == dest and s.id != old.support_id]
            for j in rng.permutation(len(spots)):
                support = spots[int(j)]
                pose = place_on_support(obj.model, support, _taken_on(scene, support.id), rng)
                if pose is None:
                    continue
                old.end_s = t
                new = Placement(pose[0], pose[1], t, None, support.placements[0].room, support.id)
                obj.placements.append(new)
                touched.add(obj.id)
                return {"type": "moved", "t_s": t, "object_id": obj.id, "from_room": old.room,
                        "to_room": new.room, "to_support_id": support.id}
        return None
    # appeared: a new small object on furniture of a room the robot visits afterwards
    dest_list = sorted(later) or [room_i]
    used: dict[str, list[str]] = {}
    for o in scene.objects:
        used.setdefault(o.cls, []).append(o.color)
    for dest in [d for d in dest_list if d == room_i] + [d for d in dest_list if d != room_i]:
        spots = [s for s in supports if room_index[s.placements[0].room] == dest]
        if not spots:
            continue
        cls = APPEARING_CLASSES[int(rng.integers(len(APPEARING_CLASSES)))]
        model = build_model(cls, rng, "small" if cls == "box" else "")
        for j in rng.permutation(len(spots)):
            support = spots[int(j)]
            pose = place_on_support(model, support, _taken_on(scene, support.id), rng)
            if pose is None:
                continue
            color = pick_color(cls, used, rng, avoid=(support.color,))
            obj = SceneObject(len(scene.objects) + 1, cls, color, model,
                              [Placement(pose[0], pose[1], t, None, support.placements[0].room, support.id)],
                              on_floor=False)
            scene.objects.append(obj)
            touched.add(obj.id)
            return {"type": "appeared", "t_s": t, "object_id": obj.id, "room": obj.placements[0].room}
    return None


def _event_times(scene: Scene) -> list[float]:
    out = []
    for o in scene.objects:
        for p in o.placements:
            out.append(p.start_s)
            if p.end_s is not None:
                out.append(p.end_s)
    return [t for t in out if t > 0.0]


def schedule_object_events(scene: Scene, frame_rooms: list[int], frame_times: list[float], rate: float,
                           n_moved: int, n_removed: int, n_appeared: int, rng: np.random.Generator) -> list[dict]:
    """Mutate ``scene.objects`` (placements, new objects) and return the event records."""
    gaps = room_gaps(frame_rooms, frame_times)
    kinds = ["moved"] * n_moved + ["removed"] * n_removed + ["appeared"] * n_appeared
    if not kinds:
        return []
    room_index = {r.name: i for i, r in enumerate(scene.rooms)}
    supports = [o for o in scene.objects if o.model.support_rect is not None and o.on_floor]
    events: list[dict] = []
    touched: set[int] = set()
    order = [kinds[i] for i in rng.permutation(len(kinds))]
    for k, kind in enumerate(order):
        # the k-th event prefers the k-th gap (spreading events out), else the next gap where it fits
        tries = [(gaps[(k + j) % len(gaps)], k // len(gaps)) for j in range(len(gaps))] if gaps else [(None, 0)]
        for gap, slot in tries:
            record = _one_event(kind, k, gap, slot, len(order), len(gaps), scene, frame_rooms, frame_times, rate,
                                supports, room_index, touched, rng)
            if record is not None:
                events.append(record)
                break
    events.sort(key=lambda e: (e["t_s"], e["object_id"]))
    return events


def make_person(scene: Scene, walks: list[Walk], rng: np.random.Generator) -> Person | None:
    if not walks:
        return None
    used = [o.color for o in scene.objects if o.cls == PERSON_CLASS]
    names = [n for n in PALETTE if n not in used and n not in ("white", "black")]
    return Person(len(scene.objects) + 1, names[int(rng.integers(len(names)))], walks)
