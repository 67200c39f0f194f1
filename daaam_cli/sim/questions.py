"""``questions.json``: OC-NaVQA-style questions whose answers follow from ``ground_truth.json`` alone.

Layout as in OC-NaVQA's ``human_qa_fullseq_v2_seconds.json`` (version + ``data[]``; every
question's context runs from the start of the recording to ``current_time``; times in Unix
seconds). Answer structures per type:

- ``binary``: ``{"text": ["yes", "yes"]}``
- ``position``: ``{"position": [x, y, z], "timestamp_with_answer": <unix>}`` -- the object's
  position (bounding-box centre) at the last frame it was visible at or before ``current_time``
- ``time``: ``{"text": ["1.25 minutes ago"], "time": 1.25, "time_s_from_start": 12.3}``
- ``duration``: ``{"text": ["0.4 minutes"], "duration": 0.4, "duration_s": 24.0}``
- ``text`` (counting): ``{"text": ["3"], "count": 3}``; ``text`` (colour): ``{"text": ["red"]}``

Ids carry the length bucket, ``SHORT_`` (< 2 min of context), ``MEDIUM_`` (< 7 min) or ``LONG_``.
"""

from __future__ import annotations

import uuid
from typing import Any

import numpy as np

from daaam_cli.sim.ground_truth import article
from daaam_cli.sim.objects import ABSENT_CLASSES, PALETTE

VERSION = 0.1
SHORT_MAX_S = 120.0
MEDIUM_MAX_S = 420.0
PLURALS = {"box": "boxes", "shelf": "shelves", "person": "people", "bench": "benches"}


def plural(cls: str) -> str:
    return PLURALS.get(cls, cls + "s")


def length_bucket(length_s: float) -> str:
    return "SHORT" if length_s < SHORT_MAX_S else "MEDIUM" if length_s < MEDIUM_MAX_S else "LONG"


def last_seen(obj: dict, t_s: float) -> float | None:
    """Time of the last frame at or before ``t_s`` in which ``obj`` was visible, or None."""
    best = None
    for a, b in obj["visible_intervals_s"]:
        if a <= t_s:
            best = min(b, t_s)
    return best


def first_seen(obj: dict) -> float | None:
    return obj["visible_intervals_s"][0][0] if obj["visible_intervals_s"] else None


def position_at(obj: dict, t_s: float) -> list[float] | None:
    """Bounding-box centre of ``obj`` at ``t_s`` (placements, or the trajectory of a moving agent)."""
    if obj.get("trajectory"):
        times = [row[0] for row in obj["trajectory"]]
        i = int(np.argmin(np.abs(np.asarray(times) - t_s)))
        return list(obj["trajectory"][i][1:4])
    for p in obj["placements"]:
        if p["start_s"] <= t_s and (p["end_s"] is None or t_s < p["end_s"]):
            return list(p["position_xyz"])
    return None


def room_time_s(agent: list[dict], room: str, t_s: float) -> float:
    """Seconds spent in ``room`` up to ``t_s``: each frame interval [t_i, t_i+1) counts for the room of frame i."""
    total = 0.0
    for a, b in zip(agent, agent[1:], strict=False):
        if a["t_s"] >= t_s:
            break
        if a["room"] == room:
            total += min(b["t_s"], t_s) - a["t_s"]
    return total


def _name(obj: dict) -> str:
    if obj["class"] == "person":
        return f"the person in the {obj['color']} shirt"
    return f"the {obj['color']} {obj['class']}"


class _Builder:
    def __init__(self, gt: dict, rng: np.random.Generator):
        self.gt = gt
        self.rng = rng
        self.origin = gt["time_origin_ns"] / 1e9
        self.agent = gt["agent"]
        self.times = [a["t_s"] for a in self.agent]
        self.end = self.times[-1]
        self.items: list[dict] = []

    def unix(self, t_s: float) -> float:
        return round(self.origin + t_s, 6)

    def pick_time(self, not_before: float, at_end: bool = False) -> float:
        """A frame time at or after ``not_before``: the last frame, or a random later frame."""
        if at_end or self.rng.random() < 0.4:
            return self.end
        cands = [t for t in self.times if t >= not_before]
        return cands[int(self.rng.integers(len(cands)))] if cands else self.end

    def add(self, qtype: str, t_s: float, question: str, answers: dict) -> None:
        i = int(np.searchsorted(self.times, t_s))
        pos = self.agent[min(i, len(self.agent) - 1)]["position_xyz"]
        length = t_s - self.times[0]
        uid = uuid.UUID(bytes=self.rng.bytes(16), version=4)
        prefix = (f"The current time is {t_s:.2f} seconds from start and you are located at "
                  f"[{pos[0]:.2f}, {pos[1]:.2f}, {pos[2]:.2f}]. \n ")
        start = self.unix(self.times[0])
        self.items.append({
            "id": f"{length_bucket(length)}_{uid}",
            "length_category": "FULL_SEQUENCE",
            "length": round(length, 6),
            "start_time": start,
            "end_time": self.unix(t_s),
            "file_info": {"qa_start_filename": f"{start:.6f}", "qa_end_filename": f"{self.unix(self.end):.6f}",
                          "context_start_filename": f"{start:.6f}",
                          "context_end_filename": f"{self.unix(self.end):.6f}"},
            "question": prefix + question,
            "type": qtype,
            "current_time": self.unix(t_s),
            "answers": answers,
        })


def generate_questions(gt: dict, per_type: int, seed: int) -> dict:
    """The question set for ``gt`` (a ground-truth dict), deterministic for ``seed``."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 7]))
    b = _Builder(gt, rng)
    if not b.agent:
        return {"version": VERSION, "data": []}
    objects = gt["objects"]
    seen = [o for o in objects if o["visible_intervals_s"]]
    combos = {(o["class"], o["color"]) for o in objects}
    unique_seen = [o for o in seen if sum(1 for p in objects if (p["class"], p["color"]) == (o["class"], o["color"])) == 1]

    def pick(items: list[Any], n: int) -> list[Any]:
        if len(items) <= n:
            return list(items)
        return [items[int(i)] for i in sorted(rng.choice(len(items), size=n, replace=False))]

    # binary: seen (yes), absent class (no), colour never used for a present class (no), not yet seen (no)
    binary: list[tuple[float, str, str]] = []
    for o in pick(seen, max(1, per_type // 2)):
        t = b.pick_time(first_seen(o))
        what = "a person" if o["class"] == "person" else f"{article(o['color'])} {o['color']} {o['class']}"
        binary.append((t, f"Did you see {what}?", "yes"))
    negatives: list[tuple[float, str, str]] = []
    for cls in pick(list(ABSENT_CLASSES), 2):
        negatives.append((b.pick_time(0.0, at_end=True), f"Did you see {article(cls)} {cls}?", "no"))
    present = sorted({o["class"] for o in objects if o["class"] != "person"})
    for cls in pick(present, 2):
        free = [c for c in PALETTE if (cls, c) not in combos]
        if free:
            color = free[int(rng.integers(len(free)))]
            negatives.append((b.pick_time(0.0, at_end=True), f"Did you see {article(color)} {color} {cls}?", "no"))
    for o in unique_seen:
        t0 = first_seen(o)
        if o["class"] != "person" and t0 is not None and t0 > b.times[0]:
            earlier = [t for t in b.times if t < t0]
            t = earlier[int(rng.integers(len(earlier)))]
            negatives.append((t, f"Did you see {article(o['color'])} {o['color']} {o['class']}?", "no"))
            break
    binary += pick(negatives, max(1, per_type - len(binary)))
    for t, q, ans in binary[:per_type]:
        b.add("binary", t, q, {"text": [ans, ans]})

    # position and time of the last sighting (moved objects asked at the end, after the move)
    moved = [o for o in unique_seen if len(o["placements"]) > 1]
    others = [o for o in unique_seen if len(o["placements"]) <= 1]
    for o in (moved + pick(others, per_type))[:per_type]:
        t = b.pick_time(first_seen(o), at_end=len(o["placements"]) > 1)
        seen_t = last_seen(o, t)
        b.add("position", t, f"Where did you last see {_name(o)}?",
              {"position": position_at(o, seen_t), "timestamp_with_answer": b.unix(seen_t)})
    for o in pick(unique_seen, per_type):
        # a moment when the object has been out of sight for a while, if there is one
        away = [t for t in b.times if (s := last_seen(o, t)) is not None and t - s >= 2.0]
        t = away[int(rng.integers(len(away)))] if away else b.pick_time(first_seen(o))
        seen_t = last_seen(o, t)
        minutes = round((t - seen_t) / 60.0, 2)
        b.add("time", t, f"When did you last see {_name(o)}?",
              {"text": [f"{minutes} minutes ago"], "time": minutes, "time_s_from_start": round(seen_t, 6)})

    # duration: time spent in a room up to now
    rooms = sorted({a["room"] for a in b.agent if a["room"] is not None})
    for room in pick(rooms, per_type):
        entered = next(a["t_s"] for a in b.agent if a["room"] == room)
        t = b.pick_time(entered + 1.0)
        secs = room_time_s(b.agent, room, t)
        minutes = round(secs / 60.0, 2)
        b.add("duration", t, f"How long were you in the {room}?",
              {"text": [f"{minutes} minutes"], "duration": minutes, "duration_s": round(secs, 6)})

    # counting (type "text" as in OC-NaVQA): distinct objects of a class seen so far
    classes = sorted({o["class"] for o in seen})
    classes.sort(key=lambda c: -sum(1 for o in seen if o["class"] == c))
    for cls in classes[:per_type]:
        t = b.pick_time(0.0, at_end=True)
        n = sum(1 for o in seen if o["class"] == cls and first_seen(o) <= t)
        b.add("text", t, f"How many {plural(cls)} did you see?", {"text": [str(n)], "count": n})

    # colour of the only object of a class in a room
    pairs: dict[tuple[str, str], list[dict]] = {}
    for o in objects:
        for room in sorted({p["room"] for p in o["placements"]}):
            pairs.setdefault((o["class"], room), []).append(o)
    single = [v[0] for k, v in sorted(pairs.items()) if len(v) == 1 and v[0]["visible_intervals_s"]
              and len(v[0]["placements"]) == 1]
    for o in pick(single, per_type):
        t = b.pick_time(first_seen(o), at_end=True)
        b.add("text", t, f"What color is the {o['class']} in the {o['placements'][0]['room']}?",
              {"text": [o["color"]]})
    return {"version": VERSION, "data": b.items}
