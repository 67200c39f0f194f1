"""The realtime runner: the same stages through queues while a recording is replayed."""

from __future__ import annotations

import json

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
    assert report["replay_rate_hz"] > 10.5  # faster than the 10 Hz sensor: speed 4, unless the mapper makes it wait
    ledger = RunDir(run)
    for stage in ("ingest", "map", "describe", "optimize", "cluster", "export"):
        assert ledger.stage_record(stage)["status"] == "complete", stage
    graph = SceneGraph.from_dict(json.loads((run / layout.SCENE_GRAPH).read_text()))
    assert graph.objects and all(o.history for o in graph.objects)
    assert "realtime" in out
    rc, out, _ = daaam("describe", run)  # the ledger lets batch stages pick up from here
    assert rc == 0 and "up to date" in out


def test_realtime_rejects_bad_options(tmp_path, daaam):
    rc, _, err = daaam("realtime", tmp_path / "nope.mcap", "--out", tmp_path / "r", "--speed", "0")
    assert rc == 2 and "--speed" in err
