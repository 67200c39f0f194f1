"""`daaam run` with two map workers maps each frame as ingest writes it (ingest/feed.py,
batch._ingest_and_map). That the artifacts are those of map-after-ingest, byte for byte, is
checked on a whole run in test_pipeline (the killed-run test maps with one worker, after
ingest); here: what happens when either side fails or is interrupted, and when it cannot
stream."""

from __future__ import annotations

import json
import multiprocessing as mp
import threading
from pathlib import Path

import numpy as np
import pytest

from daaam_cli import batch
from daaam_cli.artifacts import layout
from daaam_cli.configuration import load_config
from daaam_cli.errors import InputError
from daaam_cli.ingest.feed import IngestFeed, IngestStopped
from daaam_cli.ingest.stage import StampChecker
from daaam_cli.mapping.pipeline import MapStep

NUM_FRAMES = 40  # more than the feed and the prepare process hold ahead


def _scene(root: Path) -> Path:
    """A 7-Scenes-like folder: a grey wall 1.5 m away with a darker box on it, poses along x."""
    import cv2

    frames = root / "frames"
    frames.mkdir(parents=True)
    np.savetxt(root / "camera-intrinsics.txt", np.array([[60.0, 0, 32], [0, 60.0, 24], [0, 0, 1]]))
    for i in range(NUM_FRAMES):
        base = str(frames / f"frame-{i:06d}")
        rgb = np.full((48, 64, 3), 128, np.uint8)
        depth = np.full((48, 64), 1500, np.uint16)
        rgb[14:34, 10 + i // 2:30 + i // 2] = (40, 60, 200)
        depth[14:34, 10 + i // 2:30 + i // 2] = 1200
        cv2.imwrite(base + ".color.png", rgb)
        cv2.imwrite(base + ".depth.png", depth)
        T = np.eye(4)
        T[0, 3] = 0.01 * i
        np.savetxt(base + ".pose.txt", T)
    return root


@pytest.fixture(scope="module")
def scene(tmp_path_factory) -> Path:
    return _scene(tmp_path_factory.mktemp("scene"))


def _cfg(*overrides: str):
    return load_config(overrides=["map.workers=2", *overrides])


def _stages(run: Path) -> dict:
    return json.loads((run / layout.RUN_JSON).read_text())["stages"]


def _leftovers() -> list[str]:
    return ([p.name for p in mp.active_children() if p.name == "daaam-map-prepare"]
            + [t.name for t in threading.enumerate() if t.name == "daaam-ingest"])


def test_the_map_takes_the_frames_as_ingest_writes_them(scene, tmp_path):
    events: list[tuple[str, str]] = []
    shown = {}

    def report(name, event, outcome=None):
        events.append((name, event))
        shown[name] = outcome

    out = batch._ingest_and_map(scene, tmp_path / "run", _cfg(), False, report)
    assert set(out) == {"ingest", "map"} and not any(o.skipped for o in out.values())
    assert events == [("ingest", "done"), ("map", "start"), ("map", "done")]  # ingest's line once all is mapped
    assert shown["ingest"].result["map_alongside"] and "map_alongside" not in out["ingest"].result  # the line says
    summary = json.loads((tmp_path / "run" / layout.MAP_SUMMARY).read_text())
    assert summary["mapped_while_ingesting"] is True and summary["frames"] == NUM_FRAMES
    assert {s: r["status"] for s, r in _stages(tmp_path / "run").items()} == {"ingest": "complete", "map": "complete"}
    assert not _leftovers()

    # ingest up to date, the map's config changed: the map reads the file, after ingest
    again = batch._ingest_and_map(scene, tmp_path / "run", _cfg("map.frame_stride=2"), False, lambda *_: None)
    assert again["ingest"].skipped and not again["map"].skipped
    summary = json.loads((tmp_path / "run" / layout.MAP_SUMMARY).read_text())
    assert "mapped_while_ingesting" not in summary and summary["frames"] == NUM_FRAMES // 2


def test_ingest_failing_midway_fails_the_map_with_its_error_and_removes_a_new_folder(scene, tmp_path, monkeypatch):
    call = StampChecker.__call__
    seen = {"n": 0}

    def breaks(self, frame):
        seen["n"] += 1
        if seen["n"] == 7:
            raise InputError(f"'{scene}': frame stamps are not increasing (test)")
        return call(self, frame)

    monkeypatch.setattr(StampChecker, "__call__", breaks)
    with pytest.raises(InputError, match="not increasing"):
        batch._ingest_and_map(scene, tmp_path / "run", _cfg(), False, lambda *_: None)
    assert not (tmp_path / "run").exists()
    assert not _leftovers()

    # an existing folder stays, with both stages marked failed
    (tmp_path / "kept").mkdir()
    seen["n"] = 0
    with pytest.raises(InputError, match="not increasing"):
        batch._ingest_and_map(scene, tmp_path / "kept", _cfg(), False, lambda *_: None)
    assert {s: r["status"] for s, r in _stages(tmp_path / "kept").items()} == {"ingest": "failed", "map": "failed"}
    assert not (tmp_path / "kept" / layout.FRAMES).exists()


def test_a_map_failing_midway_lets_ingest_finish_its_file(scene, tmp_path, monkeypatch):
    consume = MapStep.consume

    def breaks(self, prepared):
        if prepared.frame.index == 3:
            raise RuntimeError("a bug in the map")
        return consume(self, prepared)

    monkeypatch.setattr(MapStep, "consume", breaks)
    with pytest.raises(RuntimeError, match="a bug in the map"):
        batch._ingest_and_map(scene, tmp_path / "run", _cfg(), False, lambda *_: None)
    stages = _stages(tmp_path / "run")
    assert stages["ingest"]["status"] == "complete" and stages["map"]["status"] == "failed"
    assert stages["ingest"]["result"]["frames"] == NUM_FRAMES
    assert not _leftovers()


def test_an_interrupt_in_the_map_stops_ingest(scene, tmp_path, monkeypatch):
    consume = MapStep.consume

    def interrupted(self, prepared):
        if prepared.frame.index == 2:
            raise KeyboardInterrupt
        return consume(self, prepared)

    monkeypatch.setattr(MapStep, "consume", interrupted)
    with pytest.raises(KeyboardInterrupt):
        batch._ingest_and_map(scene, tmp_path / "run", _cfg(), False, lambda *_: None)
    assert not (tmp_path / "run").exists()  # new, and ingest did not complete
    assert not _leftovers()


def test_the_feed_declines_estimated_poses_and_hands_over_in_order():
    feed = IngestFeed(max_frames=2)
    assert feed.open({"up_world": None}, has_poses=False, fingerprint="f") is False
    feed.end("done")
    assert feed.wait_open() is False and feed.wait_done() == "done"

    feed = IngestFeed(max_frames=2)
    assert feed.open({}, has_poses=True, fingerprint="f") and feed.wait_open()
    frames = [_encoded(i) for i in range(5)]
    thread = threading.Thread(target=lambda: ([feed.put(f, i) for i, f in enumerate(frames)], feed.close_frames(),
                                              feed.end("ok")))
    thread.start()
    got = [f.index for f in feed.frames(stride=2)]
    thread.join()
    assert got == [0, 2, 4] and feed.wait_done() == "ok"

    feed = IngestFeed(max_frames=1)
    feed.open({}, has_poses=True, fingerprint="f")
    feed.put(_encoded(0), 0)
    feed.stop()
    with pytest.raises(IngestStopped):
        feed.put(_encoded(1), 1)  # the queue is full and the map stopped: ingest fails at once
    feed = IngestFeed(max_frames=1)
    feed.open({}, has_poses=True, fingerprint="f")
    feed.put(_encoded(0), 0)
    feed.detach()
    feed.put(_encoded(1), 1)  # detached: taken by nobody, and ingest goes on
    feed.close_frames()


def _encoded(index: int):
    from daaam_cli.artifacts.frames import EncodedFrame
    from daaam_cli.core.camera import CameraIntrinsics

    intr = CameraIntrinsics(10.0, 10.0, 2.0, 2.0, 4, 4, ())
    return EncodedFrame(stamp_ns=index, T_world_cam=np.eye(4), intrinsics=intr, rgb_encoding="raw_rgb8",
                        rgb_bytes=bytes(48), depth_encoding="raw_u16", depth_unit_m=0.001, depth_bytes=bytes(32))
