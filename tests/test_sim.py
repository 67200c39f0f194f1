"""`daaam sim`: the recording, its ground truth and its questions, checked against each other.

The `small` preset is run once through the CLI at its true settings; every consistency check
reads that output back with readers that share no code with the writer (mcap + mcap_ros2's
decoder, rosbags' AnyReader) and recomputes what it checks from the raw frames or from
ground_truth.json alone.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import shared_data

from daaam_cli.cli.main import main

OPTICAL = "camera_color_optical_frame"
TOPICS = {
    "/camera/color/image_raw": "sensor_msgs/msg/Image",
    "/camera/depth/image_rect_raw": "sensor_msgs/msg/Image",
    "/camera/color/camera_info": "sensor_msgs/msg/CameraInfo",
    "/camera/instance/image_raw": "sensor_msgs/msg/Image",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/tf_static": "tf2_msgs/msg/TFMessage",
}


def _sha(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _T(tr) -> np.ndarray:  # geometry_msgs/Transform → 4x4
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    q = tr.rotation
    T[:3, :3] = Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()
    T[:3, 3] = [tr.translation.x, tr.translation.y, tr.translation.z]
    return T


class Recording:
    """Everything in recording.mcap, decoded with mcap_ros2's decoder (not the writer's code)."""

    def __init__(self, path: Path):
        from mcap.reader import make_reader
        from mcap_ros2.decoder import DecoderFactory

        self.rgb: list[np.ndarray] = []
        self.depth_mm: list[np.ndarray] = []
        self.instance: list[np.ndarray] = []
        self.stamps: list[int] = []
        self.T_world_base: list[np.ndarray] = []
        self.static: dict[tuple[str, str], np.ndarray] = {}
        self.info = None
        self.log_times_match = True
        self.frame_ids: set[str] = set()
        self.encodings: dict[str, set[str]] = {}
        with open(path, "rb") as fh:
            reader = make_reader(fh, decoder_factories=[DecoderFactory()])
            header = reader.get_header()
            self.profile = header.profile
            self.summary = reader.get_summary()
            for _schema, channel, message, msg in reader.iter_decoded_messages():
                topic = channel.topic
                if topic == "/tf_static":
                    for t in msg.transforms:
                        self.static[(t.header.frame_id, t.child_frame_id)] = _T(t.transform)
                    continue
                stamp = msg.transforms[0].header.stamp if topic == "/tf" else msg.header.stamp
                ns = stamp.sec * 1_000_000_000 + stamp.nanosec
                self.log_times_match &= message.log_time == ns == message.publish_time
                if topic == "/tf":
                    (t,) = msg.transforms
                    assert (t.header.frame_id, t.child_frame_id) == ("world", "base_link")
                    self.T_world_base.append(_T(t.transform))
                    self.stamps.append(ns)
                    continue
                self.frame_ids.add(msg.header.frame_id)
                if topic == "/camera/color/camera_info":
                    self.info = msg
                    continue
                self.encodings.setdefault(topic, set()).add(msg.encoding)
                h, w = msg.height, msg.width
                if topic == "/camera/color/image_raw":
                    self.rgb.append(np.frombuffer(msg.data, np.uint8).reshape(h, w, 3))
                elif topic == "/camera/depth/image_rect_raw":
                    self.depth_mm.append(np.frombuffer(msg.data, "<u2").reshape(h, w))
                elif topic == "/camera/instance/image_raw":
                    self.instance.append(np.frombuffer(msg.data, "<u2").reshape(h, w))

    def T_base_cam(self) -> np.ndarray:
        return self.static[("base_link", "camera_link")] @ self.static[("camera_link", OPTICAL)]

    def K(self) -> np.ndarray:
        return np.asarray(self.info.k, dtype=np.float64).reshape(3, 3)


@pytest.fixture(scope="module")
def small(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("sim") / "small"
    t0 = time.perf_counter()
    rc = main(["sim", "--out", str(out), "--seed", "1", "--preset", "small"])
    seconds = time.perf_counter() - t0
    assert rc == 0
    gt = json.loads((out / "ground_truth.json").read_text())
    questions = json.loads((out / "questions.json").read_text())
    return {"out": out, "seconds": seconds, "gt": gt, "questions": questions,
            "rec": Recording(out / "recording.mcap")}


def _position_at(obj: dict, t: float) -> list[float] | None:
    if obj["class"] == "person":
        rows = [r for r in obj["trajectory"] if abs(r[0] - t) < 1e-6]
        return rows[0][1:] if rows else None
    for p in obj["placements"]:
        if p["start_s"] <= t and (p["end_s"] is None or t < p["end_s"]):
            return p["position_xyz"]
    return None


# -- the small preset at its true settings ----------------------------------------------------

def test_small_preset_meets_its_promises(small) -> None:
    gt, rec = small["gt"], small["rec"]
    assert small["seconds"] < 60
    assert gt["format"] == "daaam.sim.ground_truth" and gt["schema_version"].startswith("1.")
    assert gt["rate_hz"] == 10.0 and gt["num_frames"] >= 200 and gt["duration_s"] >= 20.0
    assert len(gt["rooms"]) >= 2 and len({r["name"] for r in gt["rooms"]}) == len(gt["rooms"])
    things = [o for o in gt["objects"] if o["class"] != "person"]
    assert len(things) >= 10 and len({o["class"] for o in things}) >= 8
    kinds = {e["type"] for e in gt["events"]}
    assert kinds >= {"moved", "removed", "appeared", "walk"}
    moved = [o for o in things if len(o["placements"]) > 1]
    assert moved, "a moved object has several placements"
    for o in moved:  # seen at both places
        (p0, p1) = o["placements"][:2]
        assert p0["end_s"] == p1["start_s"]
        assert np.linalg.norm(np.subtract(p0["position_xyz"], p1["position_xyz"])) > 0.3
        assert any(a < p0["end_s"] for a, _ in o["visible_intervals_s"])
        assert any(b > p1["start_s"] for _, b in o["visible_intervals_s"])
    person = [o for o in gt["objects"] if o["class"] == "person"]
    assert len(person) == 1 and person[0]["placements"] == [] and person[0]["visible_intervals_s"]
    assert all(len(row) == 4 for row in person[0]["trajectory"])
    # small objects stand on furniture; several chairs (for counting)
    assert sum(1 for o in things if o["placements"][0]["support_id"] is not None) >= 4
    assert sum(1 for o in things if o["class"] == "chair") >= 2
    # the robot starts in the first room, visits another and comes back, turning all the way round
    rooms = [a["room"] for a in gt["agent"]]
    runs = [r for i, r in enumerate(rooms) if i == 0 or r != rooms[i - 1]]
    assert runs[0] == gt["rooms"][0]["name"] and runs.count(runs[0]) >= 2 and len(set(runs)) >= 2
    yaw = np.unwrap([a["yaw"] for a in gt["agent"]])
    assert yaw.max() - yaw.min() > 2 * math.pi
    assert len(rec.rgb) == len(rec.depth_mm) == len(rec.instance) == len(rec.T_world_base) == gt["num_frames"]


def test_recording_layout_with_mcap_reader(small) -> None:
    rec, gt = small["rec"], small["gt"]
    assert rec.profile == "ros2"
    channels = {c.topic: rec.summary.schemas[c.schema_id].name for c in rec.summary.channels.values()}
    assert channels == TOPICS
    assert all(s.encoding == "ros2msg" for s in rec.summary.schemas.values())
    assert all(c.message_encoding == "cdr" for c in rec.summary.channels.values())
    assert rec.encodings == {"/camera/color/image_raw": {"rgb8"}, "/camera/depth/image_rect_raw": {"16UC1"},
                             "/camera/instance/image_raw": {"16UC1"}}
    assert rec.frame_ids == {OPTICAL}
    assert rec.log_times_match
    origin = gt["time_origin_ns"]
    assert rec.stamps[0] == origin
    np.testing.assert_allclose(np.diff(rec.stamps), 1e9 / gt["rate_hz"], atol=1)
    intr = gt["intrinsics"]
    np.testing.assert_allclose(rec.K(), [[intr["fx"], 0, intr["cx"]], [0, intr["fy"], intr["cy"]], [0, 0, 1]])
    assert (rec.info.width, rec.info.height) == (intr["width"], intr["height"])
    assert rec.info.distortion_model == "plumb_bob" and len(rec.info.d) == 5
    np.testing.assert_allclose(np.asarray(rec.info.p).reshape(3, 4)[:, :3], rec.K())
    # optical frame: z forward and pitched down, x to the right (-y of the base), y down
    T_bc = rec.T_base_cam()
    np.testing.assert_allclose(T_bc, gt["camera"]["T_base_cam"], atol=1e-6)
    z_axis, x_axis, y_axis = T_bc[:3, 2], T_bc[:3, 0], T_bc[:3, 1]
    pitch = math.radians(gt["camera"]["pitch_deg"])
    np.testing.assert_allclose(z_axis, [math.cos(pitch), 0, -math.sin(pitch)], atol=1e-9)
    np.testing.assert_allclose(x_axis, [0, -1, 0], atol=1e-9)
    assert y_axis[2] < -0.9
    assert 1.0 <= T_bc[2, 3] <= 1.4


def test_recording_opens_with_rosbags_anyreader(small) -> None:
    from rosbags.highlevel import AnyReader
    from rosbags.interfaces import QosDurability

    path = small["out"] / "recording.mcap"
    with AnyReader([path]) as reader:
        conns = {c.topic: c for c in reader.connections}
        assert {t: c.msgtype for t, c in conns.items()} == TOPICS
        assert conns["/tf_static"].msgcount == 1
        assert conns["/tf_static"].ext.offered_qos_profiles[0].durability == QosDurability.TRANSIENT_LOCAL
        assert conns["/camera/color/image_raw"].msgcount == small["gt"]["num_frames"]
        seen = set()
        for conn, _stamp, raw in reader.messages(connections=list(conns.values())):
            if conn.topic in seen:
                continue
            msg = reader.deserialize(raw, conn.msgtype)
            seen.add(conn.topic)
            if conn.msgtype == "sensor_msgs/msg/Image":
                ref = {"/camera/color/image_raw": small["rec"].rgb, "/camera/depth/image_rect_raw": small["rec"].depth_mm,
                       "/camera/instance/image_raw": small["rec"].instance}[conn.topic][0]
                assert msg.step * msg.height == ref.nbytes
                np.testing.assert_array_equal(np.asarray(msg.data), ref.reshape(-1).view(np.uint8))
            if len(seen) == len(conns):
                break
        assert seen == set(TOPICS)


def test_ground_truth_is_consistent_with_the_frames(small) -> None:
    gt, rec = small["gt"], small["rec"]
    K = rec.K()
    T_bc = rec.T_base_cam()
    min_px = gt["visibility_min_pixels"]
    objects = {o["id"]: o for o in gt["objects"]}
    times = [a["t_s"] for a in gt["agent"]]
    counts = {oid: [] for oid in objects}
    near, checked, inside, depth_checked, on_pixels = 0, 0, 0, 0, 0
    for i, inst in enumerate(rec.instance):
        a = gt["agent"][i]
        T_wb = rec.T_world_base[i]
        # the /tf pose is the ground-truth agent pose
        np.testing.assert_allclose(T_wb[:3, 3], a["position_xyz"], atol=1e-3)
        assert abs(math.remainder(math.atan2(T_wb[1, 0], T_wb[0, 0]) - a["yaw"], 2 * math.pi)) < 1e-4
        T_wc = T_wb @ T_bc
        T_cw = np.linalg.inv(T_wc)
        ids, n = np.unique(inst, return_counts=True)
        pix = dict(zip(ids.tolist(), n.tolist(), strict=True))
        for oid in objects:
            counts[oid].append(pix.get(oid, 0))
        depth_m = rec.depth_mm[i].astype(np.float64) / 1000.0
        for oid, npx in pix.items():
            if oid == 0 or npx < min_px:
                continue
            obj = objects[oid]
            pos = _position_at(obj, times[i])
            assert pos is not None, f"object {oid} visible at {times[i]} s outside its placements"
            p = T_cw[:3, :3] @ np.asarray(pos) + T_cw[:3, 3]
            if p[2] > 0.2:
                u, v = (K @ (p / p[2]))[:2]
                iu, iv = int(round(u)), int(round(v))
                if 0 <= iu < inst.shape[1] and 0 <= iv < inst.shape[0] and rec.depth_mm[i][iv, iu] > 0:
                    # the centre lands on the object's pixels, behind a nearer object (occluded),
                    # or - for open shapes such as tables - on what is seen through the object's box
                    ys, xs = np.nonzero(inst == oid)
                    d = depth_m[iv, iu]
                    win = inst[max(iv - 1, 0):iv + 2, max(iu - 1, 0):iu + 2]
                    on = bool((win == oid).any())
                    occluded = inst[iv, iu] != oid and d < p[2]
                    through = inst[iv, iu] == 0 and d > p[2] - 0.05 and xs.min() <= u <= xs.max() and ys.min() <= v <= ys.max()
                    checked += 1
                    near += on or occluded or through
                    on_pixels += on
            if obj["class"] == "person":
                continue
            # back-projected depth of the object's pixels lies inside its ground-truth box
            ys, xs = np.nonzero((inst == oid) & (rec.depth_mm[i] > 0))
            z = depth_m[ys, xs]
            cam = np.stack([(xs - K[0, 2]) / K[0, 0] * z, (ys - K[1, 2]) / K[1, 1] * z, z], axis=1)
            world = cam @ T_wc[:3, :3].T + T_wc[:3, 3]
            half = np.asarray(obj["size_xyz"]) / 2 + 0.03 + 0.005 * z[:, None] ** 2
            ok = np.all(np.abs(world - np.asarray(pos)) <= half, axis=1)
            inside += int(ok.sum())
            depth_checked += len(ok)
    assert checked > 300 and near / checked > 0.99 and on_pixels / checked > 0.75, (near, on_pixels, checked)
    assert depth_checked > 10000 and inside / depth_checked > 0.97, (inside, depth_checked)
    # visible intervals and pixel totals, recomputed from the instance images
    for oid, obj in objects.items():
        vis = [c >= min_px for c in counts[oid]]
        intervals = []
        for i, flag in enumerate(vis):
            if flag and i > 0 and vis[i - 1]:
                intervals[-1][1] = times[i]
            elif flag:
                intervals.append([times[i], times[i]])
        assert obj["visible_intervals_s"] == intervals, oid
        assert obj["visible_pixels_total"] == sum(counts[oid])
        assert obj["visible_frames"] == sum(vis)
    # nothing but known ids in the images
    known = set(objects) | {0}
    assert set(np.unique(np.concatenate([x.ravel() for x in rec.instance[::10]])).tolist()) <= known


def test_colours_are_recoverable_by_nearest_cielab_name(small) -> None:
    import cv2

    gt, rec = small["gt"], small["rec"]
    palette = {o["color"]: o["color_rgb"] for o in gt["objects"]}
    names = sorted(palette)
    def to_lab(rgb8: np.ndarray) -> np.ndarray:  # true CIELAB (float input), not OpenCV's 8-bit scaling
        return cv2.cvtColor(np.asarray(rgb8, np.float32)[None] / 255.0, cv2.COLOR_RGB2LAB)[0].astype(float)

    lab = to_lab(np.asarray([palette[n] for n in names]))
    right = total = 0
    for obj in gt["objects"]:
        if obj["class"] == "person" or not obj["visible_intervals_s"]:
            continue
        best = max(range(len(rec.instance)), key=lambda i: int((rec.instance[i] == obj["id"]).sum()))
        mask = rec.instance[best] == obj["id"]
        pix = to_lab(rec.rgb[best][mask])
        got = names[int(np.argmin(((np.median(pix, axis=0)[None] - lab) ** 2).sum(axis=1)))]
        right += got == obj["color"]
        total += 1
    assert total >= 15 and right == total


def test_robot_keeps_clear_of_walls_and_furniture(small) -> None:
    gt = small["gt"]
    radius = 0.3 - 0.06  # robot radius minus the 5 cm planning grid
    boxes = []
    for room in gt["rooms"]:
        (x0, y0), (x1, _), (_, y1) = room["polygon_xy"][0], room["polygon_xy"][1], room["polygon_xy"][2]
        for axis, fixed, a, b in (("x", y0, x0, x1), ("x", y1, x0, x1), ("y", x0, y0, y1), ("y", x1, y0, y1)):
            cuts = sorted((d["center_xy"][0] if axis == "x" else d["center_xy"][1], d["width_m"]) for d in gt["doors"]
                          if abs((d["center_xy"][1] if axis == "x" else d["center_xy"][0]) - fixed) < 1e-3
                          and a < (d["center_xy"][0] if axis == "x" else d["center_xy"][1]) < b)
            start = a - 0.05
            for c, w in cuts + [(b + 0.05 + 1e9, 0.0)]:
                end = min(c - w / 2, b + 0.05)
                if end > start:
                    boxes.append((start, end, fixed - 0.05, fixed + 0.05) if axis == "x"
                                 else (fixed - 0.05, fixed + 0.05, start, end))
                start = c + w / 2
    for o in gt["objects"]:
        if o["class"] == "person":
            continue
        p, s = o["placements"][0]["position_xyz"], o["size_xyz"]
        if abs(p[2] - s[2] / 2) < 0.01:  # stands on the floor
            boxes.append((p[0] - s[0] / 2, p[0] + s[0] / 2, p[1] - s[1] / 2, p[1] + s[1] / 2))
    B = np.asarray(boxes)
    P = np.asarray([a["position_xyz"][:2] for a in gt["agent"]])
    dx = np.maximum(np.maximum(B[None, :, 0] - P[:, None, 0], P[:, None, 0] - B[None, :, 1]), 0)
    dy = np.maximum(np.maximum(B[None, :, 2] - P[:, None, 1], P[:, None, 1] - B[None, :, 3]), 0)
    assert np.hypot(dx, dy).min() >= radius
    # smooth: bounded speed and turn rate (smoothstep peaks at 1.5x the cruise values)
    dt = 1.0 / gt["rate_hz"]
    assert np.linalg.norm(np.diff(P, axis=0), axis=1).max() <= 1.5 * 0.8 * dt + 1e-3
    dyaw = np.abs(np.diff(np.unwrap([a["yaw"] for a in gt["agent"]])))
    assert dyaw.max() <= 1.5 * math.radians(90) * dt + 1e-3


# -- questions --------------------------------------------------------------------------------

PREFIX = re.compile(r"^The current time is (\d+\.\d\d) seconds from start and you are located at "
                    r"\[(-?\d+\.\d\d), (-?\d+\.\d\d), (-?\d+\.\d\d)\]\. \n (.+)$", re.S)
ITEM_KEYS = {"id", "length_category", "length", "start_time", "end_time", "file_info", "question", "type",
             "current_time", "answers"}


def _last_seen(obj: dict, t: float) -> float | None:
    out = None
    for a, b in obj["visible_intervals_s"]:
        if a <= t:
            out = b if b <= t else t
    return out


def _in_polygon(x: float, y: float, poly: list) -> bool:
    inside = False
    for (x0, y0), (x1, y1) in zip(poly, poly[1:] + poly[:1], strict=True):
        if (y0 > y) != (y1 > y) and x < x0 + (y - y0) * (x1 - x0) / (y1 - y0):
            inside = not inside
    return inside


def test_questions_follow_from_ground_truth(small) -> None:
    gt, qs = small["gt"], small["questions"]
    assert qs["version"] == 0.1
    origin = gt["time_origin_ns"] / 1e9
    agent = gt["agent"]
    times = [a["t_s"] for a in agent]
    objs = gt["objects"]

    def find(phrase: str) -> list[dict]:
        m = re.fullmatch(r"person in the (\w+) shirt", phrase)
        if m:
            return [o for o in objs if o["class"] == "person" and o["color"] == m.group(1)]
        if phrase == "person":
            return [o for o in objs if o["class"] == "person"]
        words = phrase.split(" ")
        if len(words) == 2:
            return [o for o in objs if (o["color"], o["class"]) == tuple(words)]
        return [o for o in objs if o["class"] == phrase]

    plural = {}
    for o in objs:
        plural[{"box": "boxes", "shelf": "shelves", "person": "people"}.get(o["class"], o["class"] + "s")] = o["class"]
    by_type: dict[str, int] = {}
    answers_no = 0
    for item in qs["data"]:
        assert set(item) == ITEM_KEYS
        assert re.fullmatch(r"(SHORT|MEDIUM|LONG)_[0-9a-f]{8}-[0-9a-f]{4}-4[0-9a-f]{3}-[0-9a-f]{4}-[0-9a-f]{12}", item["id"])
        assert item["length_category"] == "FULL_SEQUENCE"
        m = PREFIX.match(item["question"])
        assert m, item["question"]
        t = float(m.group(1))
        k = int(np.argmin(np.abs(np.asarray(times) - t)))
        assert abs(times[k] - t) < 0.006
        t = times[k]
        pos = [float(m.group(i)) for i in (2, 3, 4)]
        np.testing.assert_allclose(pos, agent[k]["position_xyz"], atol=0.006)
        assert item["start_time"] == pytest.approx(origin, abs=1e-6)
        assert item["current_time"] == pytest.approx(origin + t, abs=1e-5) == item["end_time"]
        assert item["length"] == pytest.approx(t, abs=1e-5)
        text, qtype, ans = m.group(5), item["type"], item["answers"]
        by_type[qtype] = by_type.get(qtype, 0) + 1
        if qtype == "binary":
            (phrase,) = re.fullmatch(r"Did you see an? (.+)\?", text).groups()
            seen = any(_last_seen(o, t) is not None for o in find(phrase))
            want = "yes" if seen else "no"
            answers_no += want == "no"
            assert ans == {"text": [want, want]}, text
        elif qtype in ("position", "time"):
            pat = r"Where did you last see the (.+)\?" if qtype == "position" else r"When did you last see the (.+)\?"
            (phrase,) = re.fullmatch(pat, text).groups()
            (obj,) = find(phrase)
            seen_t = _last_seen(obj, t)
            assert seen_t is not None
            if qtype == "position":
                assert set(ans) == {"position", "timestamp_with_answer"}
                np.testing.assert_allclose(ans["position"], _position_at(obj, seen_t), atol=1e-9)
                assert ans["timestamp_with_answer"] == pytest.approx(origin + seen_t, abs=1e-5)
            else:
                minutes = round((t - seen_t) / 60, 2)
                assert ans == {"text": [f"{minutes} minutes ago"], "time": minutes,
                               "time_s_from_start": pytest.approx(seen_t, abs=1e-6)}
        elif qtype == "duration":
            (room,) = re.fullmatch(r"How long were you in the (.+)\?", text).groups()
            poly = next(r["polygon_xy"] for r in gt["rooms"] if r["name"] == room)
            secs = sum(times[i + 1] - times[i] for i in range(len(times) - 1)
                       if times[i] < t and _in_polygon(*agent[i]["position_xyz"][:2], poly))
            assert ans["duration_s"] == pytest.approx(secs, abs=1e-6)
            assert ans["duration"] == round(secs / 60, 2) and ans["text"] == [f"{round(secs / 60, 2)} minutes"]
        elif qtype == "text":
            mc = re.fullmatch(r"How many (.+) did you see\?", text)
            if mc:
                cls = plural[mc.group(1)]
                n = sum(1 for o in objs if o["class"] == cls and o["visible_intervals_s"]
                        and o["visible_intervals_s"][0][0] <= t)
                assert ans == {"text": [str(n)], "count": n}
            else:
                cls, room = re.fullmatch(r"What color is the (.+) in the (.+)\?", text).groups()
                cands = [o for o in objs if o["class"] == cls and any(p["room"] == room for p in o["placements"])]
                assert len(cands) == 1 and _last_seen(cands[0], t) is not None
                assert ans == {"text": [cands[0]["color"]]}
        else:
            raise AssertionError(f"unexpected type {qtype}")
    assert set(by_type) == {"binary", "position", "time", "duration", "text"}
    assert answers_no >= 1, "binary questions include true negatives"


def test_question_layout_matches_oc_navqa() -> None:
    real = json.loads(next(shared_data("oc_navqa/questions").glob("*/human_qa_fullseq_v2_seconds.json")).read_text())
    item = real["data"][0]
    assert set(item) == ITEM_KEYS
    assert set(item["file_info"]) == {"qa_start_filename", "qa_end_filename", "context_start_filename",
                                      "context_end_filename"}


# -- determinism, CLI, presets ----------------------------------------------------------------

def test_same_seed_same_bytes_other_seed_other_bytes(tmp_path, daaam) -> None:
    args = ["--preset", "small", "--duration", "6", "--width", "64", "--height", "48",
            "--set", "sim.questions_per_type=2"]
    outs = {}
    for name, seed in (("a", 5), ("b", 5), ("c", 6)):
        rc, _, err = daaam("sim", "--out", tmp_path / name, "--seed", seed, *args)
        assert rc == 0, err
        outs[name] = tmp_path / name
    # and in another process with another string-hash seed (no set-order leaks into the outputs)
    env = {**os.environ, "PYTHONHASHSEED": "123"}
    subprocess.run([sys.executable, "-m", "daaam_cli", "sim", "--out", str(tmp_path / "d"), "--seed", "5", *args],
                   check=True, env=env, capture_output=True)
    outs["d"] = tmp_path / "d"
    for f in ("recording.mcap", "ground_truth.json", "questions.json"):
        assert _sha(outs["a"] / f) == _sha(outs["b"] / f) == _sha(outs["d"] / f), f
    assert _sha(outs["a"] / "recording.mcap") != _sha(outs["c"] / "recording.mcap")
    gt = json.loads((outs["a"] / "ground_truth.json").read_text())
    assert gt["intrinsics"]["width"] == 64 and gt["num_frames"] == 60  # flags over the preset
    cfg = (outs["a"] / "sim_config.yaml").read_text()
    assert "questions_per_type: 2" in cfg and "robot_speed_mps: 0.8" in cfg  # --set and preset values
    rc, _, err = daaam("sim", "--out", outs["a"], "--seed", 5, *args)
    assert rc == 0 and "up to date" in err


def test_unknown_preset_lists_the_presets(tmp_path, daaam) -> None:
    rc, _, err = daaam("sim", "--out", tmp_path / "x", "--preset", "tiny")
    assert rc == 2
    assert "unknown sim preset 'tiny'" in err and "apartment" in err and "small" in err and "long" in err
    rc, _, err = daaam("sim", "--out", tmp_path / "x", "--set", "sim.rooms=[kitchen, garage]")
    assert rc == 2 and "unknown room 'garage'" in err


def test_presets_load_and_describe_real_tours() -> None:
    from daaam_cli.configuration import load_config
    from daaam_cli.sim.stage import known_presets, load_preset

    assert {"small", "apartment", "long"} <= set(known_presets())
    for name in known_presets():
        cfg = load_config(None, [], base=load_preset(name))
        assert cfg.sim.rate_hz > 0
    assert load_config(None, [], base=load_preset("long")).sim.duration_s >= 1800
    assert len(load_config(None, [], base=load_preset("apartment")).sim.rooms) >= 4


def test_depth_is_z_depth_not_ray_length() -> None:
    from daaam_cli.core.types import CameraIntrinsics
    from daaam_cli.sim.primitives import box
    from daaam_cli.sim.render import GeometrySet, pixel_directions, render

    intr = CameraIntrinsics(100.0, 100.0, 79.5, 59.5, 160, 120)
    wall = box((20.0, 20.0, 0.1), (0.0, 0.0, 3.05), (200, 30, 30))  # front face at z = 3 in the camera frame
    geo = GeometrySet([(wall, 7)])
    view = render(geo, np.eye(4), intr, pixel_directions(intr))
    np.testing.assert_allclose(view.depth_m, 3.0, atol=1e-5)
    assert (view.instance == 7).all()
    # a face seen head-on and lit from the light direction is bright; hue is kept
    r, g, b = view.rgb[60, 80]
    assert r > 2 * g and r > 2 * b


# -- a given mesh and trajectory ----------------------------------------------------------------

def test_mesh_and_trajectory_render_matches_replica_depth(tmp_path, daaam) -> None:
    import cv2

    root = shared_data("replica_office0_nvblox")
    out = tmp_path / "replica"
    rc, _, err = daaam("sim", "--out", out, "--preset", "replica", "--mesh", root / "office0_mesh.ply",
                       "--trajectory", root / "office0" / "traj.txt", "--max-frames", 4)
    assert rc == 0, err
    rec = Recording(out / "recording.mcap")
    assert not rec.instance and len(rec.depth_mm) == 4
    gt = json.loads((out / "ground_truth.json").read_text())
    assert gt["objects"] == [] and len(gt["agent"]) == 4 and "instance" not in gt["topics"]
    poses = np.loadtxt(root / "office0" / "traj.txt")[:4].reshape(-1, 4, 4)
    for i in range(4):
        # the tf chain reproduces the trajectory's camera pose
        np.testing.assert_allclose(rec.T_world_base[i] @ rec.T_base_cam(), poses[i], atol=1e-6)
        ref = cv2.imread(str(root / "office0" / "results" / f"depth{i:06d}.png"), cv2.IMREAD_UNCHANGED) / 6553.5
        ours = rec.depth_mm[i] / 1000.0
        both = (ref > 0) & (ours > 0)
        assert both.mean() > 0.95
        err_m = np.abs(ref[both] - ours[both])
        assert np.median(err_m) < 0.01 and np.mean(err_m < 0.05) > 0.95
        img = cv2.imread(str(root / "office0" / "results" / f"frame{i:06d}.jpg"))[:, :, ::-1].astype(float)
        corr = np.corrcoef(img.mean(axis=2).ravel(), rec.rgb[i].astype(float).mean(axis=2).ravel())[0, 1]
        assert corr > 0.8


# -- the ingest stage reads the recording as it is -----------------------------------------------

def test_ingest_reads_the_recording_with_no_flags(small, tmp_path, daaam) -> None:
    try:
        import daaam_cli.sources.rosbag  # noqa: F401
    except ImportError as exc:
        pytest.skip(f"daaam_cli.sources.rosbag is not importable yet ({exc})")
    from daaam_cli.artifacts import layout
    from daaam_cli.artifacts.frames import iter_frames

    run = tmp_path / "run"
    rc, _, err = daaam("ingest", small["out"] / "recording.mcap", "--out", run)
    assert rc == 0, err
    gt, rec = small["gt"], small["rec"]
    T_bc = rec.T_base_cam()
    n = 0
    for frame in iter_frames(run / layout.FRAMES):
        i = frame.index
        assert frame.stamp_ns == rec.stamps[i]
        np.testing.assert_allclose(frame.T_world_cam, rec.T_world_base[i] @ T_bc, atol=1e-6)
        if i % 50 == 0:
            np.testing.assert_array_equal(frame.rgb, rec.rgb[i])
            np.testing.assert_allclose(frame.depth_m, rec.depth_mm[i] / 1000.0, atol=1e-6)
            np.testing.assert_array_equal(frame.extras["instance_ids"], rec.instance[i])
        n += 1
    assert n == gt["num_frames"]
