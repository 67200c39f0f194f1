"""`daaam sweep`: a sim small recording and a broken one × two variants (and a broken recording) on make, the
same on Ray, and every bad sweep file refused in one line before anything runs."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

SWEEP = """\
recordings:
  - sim: {preset: small, seeds: [1], max_frames: 40}
  - path: broken.mcap
variants:
  default: {}
  oracle: {set: [map.segmenter.name=oracle]}
stages: [ingest, map, describe, optimize, cluster]
evaluations: [memory]
"""
SIM_RUNS = [f"sim-small-s1__{v}" for v in ("default", "oracle")]  # seed lists and ranges: test_globs_…


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    from daaam_cli.cli.main import main

    work = tmp_path_factory.mktemp("sweep")
    (work / "broken.mcap").write_bytes(b"\x89MCAP0\r\n" + os.urandom(300))  # a truncated recording
    spec = work / "sweep.yaml"
    spec.write_text(SWEEP)
    out = work / "out"
    t0 = time.monotonic()
    rc = main(["sweep", str(spec), "--out", str(out), "-j", "2"])
    return spec, out, rc, time.monotonic() - t0


def _rows(out: Path) -> dict[str, dict]:
    import pyarrow.parquet as pq

    return {r["run"]: r for r in pq.read_table(out / "results.parquet").to_pylist()}


def _make_n(out: Path, target: str) -> str:
    done = subprocess.run(["make", "-C", str(out), "-n", "--no-print-directory", target], capture_output=True,
                          text=True, check=True)
    return done.stdout


def test_make_runs_the_matrix_and_reports_the_broken_recording(swept):
    spec, out, rc, _ = swept
    assert rc == 1  # a run failed: said, and the others finished
    rows = _rows(out)
    assert sorted(rows) == sorted(SIM_RUNS + ["broken__default", "broken__oracle"])
    for name in SIM_RUNS:
        r = rows[name]
        assert r["status"] == "ok", r
        assert r["frames"] == 40 and r["objects"] >= 1 and r["seconds_map"] > 0 and r["frames_per_s"] > 0
        assert r["precision"] is not None and "num_graph_objects" in r  # the memory metrics
    for name in ("broken__default", "broken__oracle"):
        r = rows[name]
        assert r["status"] == "failed" and r["failed_step"] == "ingest"
        assert Path(r["log"]).is_file() and "broken.mcap" in Path(r["log"]).read_text()
    assert (out / "results.csv").read_text().count("\n") == 1 + len(SIM_RUNS) + 2
    assert (out / "results.png").read_bytes()[:4] == b"\x89PNG"
    # the oracle segmenter really ran in its variant, and the recordings were rendered once
    assert "oracle" in (out / "variants" / "oracle.yaml").read_text()
    assert "name: oracle" in (out / "runs" / "sim-small-s1__oracle" / "config.yaml").read_text()
    assert sorted(p.name for p in (out / "recordings").iterdir() if p.is_dir()) == [
        "sim-small-s1"]


def test_report_reprints_the_table(swept, daaam):
    spec, out, _, _ = swept
    rc, stdout, err = daaam("sweep", out, "--report")
    assert rc == 0, err
    assert all(name in stdout for name in SIM_RUNS) and "broken__oracle" in stdout
    rc, _, err = daaam("sweep", out / "nowhere", "--report")
    assert rc == 2 and "no sweep results" in err


def test_a_second_make_runs_nothing_and_a_touched_variant_reruns_only_its_runs(swept):
    spec, out, _, _ = swept
    for name in SIM_RUNS:
        assert "$(DAAAM)" not in _make_n(out, f"runs/{name}/.sweep-done")
        assert "daaam" not in _make_n(out, f"runs/{name}/.sweep-done").replace("Nothing to be done", "")
    later = time.time() + 5
    os.utime(out / "variants" / "oracle.yaml", (later, later))
    for name in SIM_RUNS:
        planned = _make_n(out, f"runs/{name}/.sweep-done")
        if name.endswith("__oracle"):
            assert " ingest " in planned and " cluster " in planned and " eval memory " in planned
            assert "sim --out" not in planned  # the recording is not rendered again
        else:
            assert " ingest " not in planned and " map " not in planned


def test_ray_gives_the_same_table(swept, tmp_path):
    pytest.importorskip("ray", reason="the Ray engine needs the 'ray' extra")
    from daaam_cli.cli.main import main

    spec, out, _, _ = swept
    out2 = tmp_path / "out"
    shutil.copytree(out, out2, symlinks=True)  # copy2 keeps the times: what make made is up to date
    os.utime(out2 / "variants" / "oracle.yaml", (0, 0))  # undo the touch of the test before, if it ran
    shutil.rmtree(out2 / "runs" / "sim-small-s1__oracle")  # Ray makes this one again (one task: the suite's time)
    for f in ("results.parquet", "results.csv", "results.png"):
        (out2 / f).unlink()
    assert main(["sweep", str(spec), "--out", str(out2), "--engine", "ray"]) == 1
    assert (out2 / "runs" / "sim-small-s1__oracle" / "cluster" / "scene_graph.json").is_file()

    def comparable(rows: dict) -> dict:
        drop = ("log", "frames_per_s")
        return {n: {k: v for k, v in r.items() if k not in drop and not k.startswith("seconds_")}
                for n, r in rows.items()}

    assert comparable(_rows(out2)) == comparable(_rows(out))


@pytest.mark.parametrize("text,message", [
    ("recordings: [\n", "not valid YAML"),
    ("recordings: [{sim: {preset: small}}]\nvariant: {}\n", "unknown key 'variant'; did you mean 'variants'?"),
    ("recordings: [missing.bag]\n", "recordings[0]: recording 'missing.bag' does not exist"),
    ("recordings: [{sim: {preset: small}}]\nvariants: {v: {set: [map.segmentr.name=oracle]}}\n",
     "variants.v: unknown config key 'map.segmentr'"),
    ("recordings: [{sim: {preset: tiny}}]\n", "unknown preset 'tiny'"),
])
def test_bad_sweeps_are_one_line_and_start_nothing(daaam, tmp_path, text, message):
    spec = tmp_path / "bad.yaml"
    spec.write_text(text)
    rc, out, err = daaam("sweep", spec, "--out", tmp_path / "out")
    assert rc == 2, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and message in lines[0] and str(spec) in lines[0], err
    assert not (tmp_path / "out").exists()


def test_ray_not_installed_is_one_line(daaam, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # as if the extra were not installed
    spec = tmp_path / "s.yaml"
    spec.write_text("recordings: [{sim: {preset: small}}]\n")
    rc, _, err = daaam("sweep", spec, "--out", tmp_path / "out", "--engine", "ray")
    assert rc == 2 and "pip install 'daaam[ray]'" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_globs_seed_lists_config_files_and_names(tmp_path):
    from daaam_cli.sweep.plan import makefile_text, variant_config
    from daaam_cli.sweep.spec import load_sweep

    for name in ("a.bag", "b.bag"):
        (tmp_path / "bags").mkdir(exist_ok=True)
        (tmp_path / "bags" / name).write_bytes(b"")
    (tmp_path / "fast.yaml").write_text("map:\n  detector:\n    every_n_frames: 0\n")
    spec = tmp_path / "s.yaml"
    spec.write_text("recordings:\n  - bags/*.bag\n  - {sim: {preset: small, seeds: [4, 9]}, name: tiny}\n"
                    "variants:\n  fast: {config: fast.yaml, set: [describe.detector.backend=none]}\n"
                    "stages: [ingest, map]\nevaluations: []\nresources: {num_cpus: 2}\n")
    plan = load_sweep(spec)
    assert [r.name for r in plan.recordings] == ["a", "b", "tiny-s4", "tiny-s9"]
    assert [run.name for run in plan.runs] == ["a__fast", "b__fast", "tiny-s4__fast", "tiny-s9__fast"]
    assert variant_config(plan.variants[0]) == {"map": {"detector": {"every_n_frames": 0}},
                                               "describe": {"detector": {"backend": "none"}}}
    text = makefile_text(plan, tmp_path / "out")
    assert "runs/a__fast/map/fragments.parquet: runs/a__fast/ingest/frames.parquet variants/fast.yaml " \
           f"{tmp_path / 'fast.yaml'}" in text  # editing the variant's own file reruns its runs
    assert not any(line.startswith("\t@$(DAAAM) describe") for line in text.splitlines())  # stages: ingest, map
    assert sum(line.startswith("\t@$(DAAAM) sim ") for line in text.splitlines()) == 2
    assert plan.resources == {"num_cpus": 2.0}
