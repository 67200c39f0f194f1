"""The realtime runner: the same stages through queues while a recording is replayed."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import pytest

from daaam_cli.artifacts import layout
from daaam_cli.artifacts.run_dir import RunDir
from daaam_cli.core.scene_graph import SceneGraph


def test_realtime_replay_builds_the_scene_graph(tmp_path, daaam):
    sim = tmp_path / "sim"
    rc, _, err = daaam("sim", "--out", sim, "--seed", "2", "--preset", "small", "--duration", "12",
                       "--width", "160", "--height", "120")
    assert rc == 0, err
    run = tmp_path / "run"
    # the map's detector (≈ 0.1 s a frame on any image size) is left out here: this checks the runner's
    # replay speed-up; what the detector costs is measured by benchmarks/bench_detector.py
    rc, out, err = daaam("realtime", sim / "recording.mcap", "--out", run, "--speed", "4",
                         "--on-overrun", "wait", "--set", "describe.window_frames=40",
                         "--set", "map.detector.every_n_frames=0")
    assert rc == 0, err
    report = json.loads((run / "realtime.json").read_text())["realtime"]
    assert report["frames_in"] == report["frames_mapped"] == 120 and report["frames_dropped"] == 0
    assert report["windows"] == 3 and abs(report["sensor_rate_hz"] - 10) < 0.5
    # faster than the 10 Hz sensor at speed 4, unless the mapper makes it wait (on a loaded machine, e.g. the
    # other test worker, a frame can take longer than 1/10.5 s: then the replay goes at the mapper's pace)
    mapper_hz = 1000.0 / max(report["map_ms_per_frame_median"], 1e-3)
    assert report["replay_rate_hz"] > min(10.5, 0.8 * mapper_hz), report
    ledger = RunDir(run)
    for stage in ("ingest", "map", "describe", "optimize", "cluster", "export"):
        assert ledger.stage_record(stage)["status"] == "complete", stage
    graph = SceneGraph.from_dict(json.loads((run / layout.SCENE_GRAPH).read_text()))
    assert graph.objects and all(o.history for o in graph.objects)
    assert "realtime" in out
    rc, out, _ = daaam("describe", run)  # the ledger lets batch stages pick up from here
    assert rc == 0 and "up to date" in out
    # the batch map of the same frames is the realtime one: tracks, revisit joins and fragments
    batch = tmp_path / "batch"
    batch.mkdir()
    (batch / "ingest").symlink_to(run / "ingest")
    (batch / "run.json").write_text(json.dumps({**json.loads((run / "run.json").read_text()),
                                                "stages": {"ingest": ledger.stage_record("ingest")}}))
    rc, _, err = daaam("map", batch, "--set", "map.detector.every_n_frames=0")
    assert rc == 0, err
    import pyarrow.parquet as pq

    live = json.loads((run / layout.MAP_SUMMARY).read_text())
    assert json.loads((batch / layout.MAP_SUMMARY).read_text())["revisit_joins"] == live["revisit_joins"]
    assert pq.read_table(batch / layout.MAP_FRAGMENTS).equals(pq.read_table(run / layout.MAP_FRAGMENTS))


def test_realtime_rejects_bad_options(tmp_path, daaam):
    rc, _, err = daaam("realtime", tmp_path / "nope.mcap", "--out", tmp_path / "r", "--speed", "0")
    assert rc == 2 and "--speed" in err


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class _FoxgloveClient(threading.Thread):
    """A Foxglove WebSocket client: subscribes to every advertised channel, notes each message's topic
    and whether the run was still going (no realtime.json yet) when it came."""

    def __init__(self, port: int, run: Path):
        super().__init__(daemon=True)
        self.port, self.run_dir = port, run
        self.schemas: dict[str, str] = {}
        self.received: list[tuple[str, bool]] = []
        self.stop = threading.Event()

    def run(self) -> None:
        import struct

        from websockets.exceptions import ConnectionClosed
        from websockets.sync.client import connect

        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not self.stop.is_set():
            try:
                ws = connect(f"ws://127.0.0.1:{self.port}", subprotocols=["foxglove.sdk.v1"], max_size=None)
                break
            except OSError:
                time.sleep(0.05)
        else:
            return
        channels: dict[int, str] = {}
        with ws:
            while not self.stop.is_set():
                try:
                    msg = ws.recv(timeout=0.2)
                except TimeoutError:
                    continue
                except ConnectionClosed:
                    return
                if isinstance(msg, str):
                    m = json.loads(msg)
                    if m.get("op") == "advertise":
                        subs = []
                        for c in m["channels"]:
                            channels[c["id"]] = c["topic"]
                            self.schemas[c["topic"]] = c.get("schemaName")
                            subs.append({"id": c["id"], "channelId": c["id"]})
                        ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                elif msg[0] == 1:  # message data: opcode, subscription id (u32), log time (u64), payload
                    (sub,) = struct.unpack_from("<I", msg, 1)
                    self.received.append((channels[sub], not (self.run_dir / "realtime.json").exists()))


def test_realtime_serves_the_growing_graph_on_a_foxglove_websocket(tmp_path, daaam):
    pytest.importorskip("foxglove", reason="foxglove-sdk is a test dependency (the foxglove extra)")
    pytest.importorskip("websockets", reason="websockets is a test dependency")
    sim = tmp_path / "sim"
    rc, _, err = daaam("sim", "--out", sim, "--seed", "2", "--preset", "small", "--duration", "8",
                       "--width", "160", "--height", "120")
    assert rc == 0, err
    run, port = tmp_path / "run", _free_port()
    client = _FoxgloveClient(port, run)
    client.start()
    rc, _, err = daaam("realtime", sim / "recording.mcap", "--out", run, "--speed", "2", "--on-overrun", "wait",
                       "--set", "describe.window_frames=20", "--set", "map.detector.every_n_frames=0",
                       "--view", "foxglove", "--view-port", port)
    client.stop.set()
    client.join(10)
    assert rc == 0, err
    assert f"ws://127.0.0.1:{port}" in err
    assert client.schemas["/daaam/objects"] == "foxglove.SceneUpdate"
    assert client.schemas["/tf"] == "foxglove.FrameTransform"
    live = [topic for topic, running in client.received if running]
    assert live.count("/daaam/objects") >= 2, client.received[-10:]  # tracks as windows close, before the end
    assert live.count("/tf") >= 10  # the camera at (up to) the sensor rate
    view = json.loads((run / "realtime.json").read_text())["view"]
    assert view["updates_published"] > 0 and not view["errors"]


def test_realtime_view_errors_come_before_the_run(tmp_path, daaam, monkeypatch):
    import socket
    import sys

    src, run = tmp_path / "nope.mcap", tmp_path / "r"
    src.write_bytes(b"")
    rc, _, err = daaam("realtime", src, "--out", run, "--view", "vr")
    assert rc == 2 and "unknown view 'vr'" in err and "foxglove" in err and len(err.strip().splitlines()) == 1
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        rc, _, err = daaam("realtime", src, "--out", run, "--view", "foxglove", "--view-port", port)
    assert rc == 2 and f"127.0.0.1:{port}" in err and "in use" in err and len(err.strip().splitlines()) == 1
    monkeypatch.setitem(sys.modules, "foxglove", None)  # as if foxglove-sdk were not installed
    rc, _, err = daaam("realtime", src, "--out", run, "--view", "foxglove")
    assert rc == 2 and "daaam[foxglove]" in err and len(err.strip().splitlines()) == 1
    assert not run.exists()  # nothing ran


def test_rerun_view_streams_to_a_rerun_server(tmp_path):
    """The Rerun sink behind the same feed: a headless `rerun` that saves what it receives."""
    import shutil
    import subprocess

    import numpy as np

    pytest.importorskip("rerun", reason="rerun-sdk is a test dependency (the rerun extra)")
    from rerun.chunk import RrdReader

    from daaam_cli.core.scene_graph import ObjectNode
    from daaam_cli.core.scene_graph import SceneGraph as Graph
    from daaam_cli.export.live import ViewFeed, ViewOptions, live_object, open_sink
    from daaam_cli.export.scene import graph_scene

    exe = shutil.which("rerun") or str(Path(__import__("sys").executable).parent / "rerun")
    port, saved = _free_port(), tmp_path / "live.rrd"
    # its own process group: `rerun` is a launcher whose viewer binary is a child, and both must go
    server = subprocess.Popen([exe, "--port", str(port), "--save", str(saved)], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        import socket

        ready = time.monotonic() + 30
        while time.monotonic() < ready:  # until the server listens
            with socket.socket() as probe:
                if probe.connect_ex(("127.0.0.1", port)) == 0:
                    break
            time.sleep(0.1)
        feed = ViewFeed(open_sink(ViewOptions("rerun", url=f"rerun+http://127.0.0.1:{port}/proxy")))
        for k in range(20):
            T = np.eye(4)
            T[0, 3] = 0.1 * k
            feed.post_camera(0.1 * k, T)
            if k % 5 == 4:
                feed.post_objects(0.1 * k, [live_object(k, np.zeros(3) + k, np.ones(3) + k, 0.1 * k)])
            time.sleep(0.02)
        mug = ObjectNode(7, "a red mug on the table", np.array([1.0, 0, 0.8]), np.array([0.95, -0.05, 0.75]),
                         np.array([1.05, 0.05, 0.85]), 0.5, 1.5, [(0.5, 1.5)])
        feed.finish(graph_scene(Graph([mug])))
        deadline = time.monotonic() + 20
        entities: dict[str, int] = {}
        while time.monotonic() < deadline and ("/world/objects/7" not in entities
                                               or entities.get("/world/camera", 0) < 2):
            time.sleep(0.5)
            if saved.is_file() and saved.stat().st_size:
                entities = {}
                for chunk in RrdReader(saved).stream():
                    entities[chunk.entity_path] = entities.get(chunk.entity_path, 0) + chunk.num_rows
    finally:
        import os
        import signal

        os.killpg(server.pid, signal.SIGKILL)
        server.wait()
    assert entities.get("/world/camera", 0) >= 2  # latest poses only: some may be dropped, never all
    assert "/world/objects/4" in entities and "/world/objects/7" in entities
    assert feed.published > 0 and not feed.errors


def test_view_feed_drops_view_updates_never_blocks_the_poster():
    import numpy as np

    from daaam_cli.export.live import ViewFeed, live_object

    class SlowSink:
        origin_ns = 0

        def __init__(self):
            self.cameras, self.drawn, self.final = [], [], None

        def camera(self, t_s, T):
            time.sleep(0.05)  # a viewer far slower than the sensor
            self.cameras.append(t_s)

        def objects(self, t_s, objects, removed):
            self.drawn.append(sorted(o.id for o in objects))

        def scene(self, view):
            self.final = view

        def close(self):
            pass

    sink = SlowSink()
    feed = ViewFeed(sink, max_rate_hz=1000)
    t0 = time.perf_counter()
    for k in range(200):
        feed.post_camera(k / 10, np.eye(4))
        if k in (50, 150):
            feed.post_objects(k / 10, [live_object(k, np.zeros(3), np.ones(3), k / 10)])
    posting_s = time.perf_counter() - t0
    feed.finish("final")
    assert posting_s < 0.5  # 200 posts against a 50 ms-per-update sink: nothing waited for it
    assert 1 <= len(sink.cameras) < 50 and sink.cameras[-1] == 19.9  # the latest pose is always the one drawn
    assert sorted(i for ids in sink.drawn for i in ids) == [50, 150]  # objects are kept, not dropped
    assert sink.final == "final" and not feed.errors


def test_the_sensor_starts_once_the_map_takes_frames(tmp_path, monkeypatch):
    """With two workers the map's prepare process is started before the first frame is replayed:
    started with the first frame, its start-up (imports, models) dropped the first second of a
    10 Hz replay (30 of the demo's 1200 frames, all of its drops)."""
    import multiprocessing as mp

    from test_ingest_feed import _scene

    import daaam_cli.ingest.stage as ingest_stage
    from daaam_cli.configuration import load_config
    from daaam_cli.realtime.runner import run_realtime

    real = ingest_stage.run_ingest
    alive_at_start: list[bool] = []

    def ingest(*args, **kwargs):
        alive_at_start.append(any(p.name == "daaam-map-prepare" and p.is_alive() for p in mp.active_children()))
        return real(*args, **kwargs)

    monkeypatch.setattr(ingest_stage, "run_ingest", ingest)
    cfg = load_config(overrides=["map.workers=2", "map.detector.every_n_frames=0", "describe.window_frames=20"])
    summary = run_realtime(_scene(tmp_path / "scene"), tmp_path / "run", cfg, speed=50.0, on_overrun="wait")
    assert alive_at_start == [True]
    assert summary["realtime"]["frames_mapped"] == summary["realtime"]["frames_in"] > 0
