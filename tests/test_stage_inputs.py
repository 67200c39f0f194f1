"""Stage commands take a recording as well as a run directory: `daaam map recording.bag` runs
ingest first, into --out or runs/<recording name>/."""

from __future__ import annotations

import json
from pathlib import Path

import bagfactory as bf
import pyarrow.parquet as pq
import pytest


@pytest.fixture(scope="module")
def bag(tmp_path_factory) -> Path:
    if not (bf.SEVEN_SCENES / "frames").is_dir():
        pytest.skip(f"test data '{bf.SEVEN_SCENES}' is absent")
    scene = bf.load_7scenes(12, start=100, step=3)
    root = tmp_path_factory.mktemp("bag")
    return bf.write_bag(root / bf.bag_name("ros1", "kitchen"), scene, bf.BagSpec(storage="ros1")).path


def _same_map(a: Path, b: Path) -> None:
    files = sorted(p.relative_to(a / "map") for p in (a / "map").rglob("*") if p.is_file())
    assert files and files == sorted(p.relative_to(b / "map") for p in (b / "map").rglob("*") if p.is_file())
    for rel in files:
        fa, fb = a / "map" / rel, b / "map" / rel
        if rel.suffix == ".parquet":
            ta, tb = pq.read_table(fa), pq.read_table(fb)
            assert ta.equals(tb), rel
            ma, mb = (dict(t.schema.metadata or {}) for t in (ta, tb))
            assert ma.keys() == mb.keys(), rel
        elif rel.suffix == ".json":
            ja, jb = json.loads(fa.read_text()), json.loads(fb.read_text())
            for doc in (ja, jb):
                for key in ("timings", "seconds", "elapsed_s", "created_utc"):  # how long it took
                    doc.pop(key, None)
            assert ja == jb, rel
        else:
            assert fa.read_bytes() == fb.read_bytes(), rel


def test_map_on_a_bag_gives_what_ingest_then_map_gives(daaam, bag, tmp_path):
    rc, out, err = daaam("map", bag, "--out", tmp_path / "direct")
    assert rc == 0, err
    assert (tmp_path / "direct" / "ingest" / "frames.parquet").is_file()
    for args in (("ingest", bag, "--out", tmp_path / "staged"), ("map", tmp_path / "staged")):
        rc, out, err = daaam(*args)
        assert rc == 0, err
    _same_map(tmp_path / "direct", tmp_path / "staged")
    # the run folder is a run folder now: the next stage takes it as usual, and a recording again
    # with the same --out only runs what is stale
    rc, out, err = daaam("map", bag, "--out", tmp_path / "direct")
    assert rc == 0, err


def test_a_recording_without_out_runs_into_runs_its_name(daaam, bag, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    rc, out, err = daaam("map", bag)
    assert rc == 0, err
    run = tmp_path / "runs" / bag.stem
    assert (run / "map" / "fragments.parquet").is_file()
    assert f"running into {Path('runs') / bag.stem}" in err + out


def test_neither_a_run_nor_a_recording_is_one_line(daaam, tmp_path):
    odd = tmp_path / "notes.txt"
    odd.write_text("hello")
    for stage in ("map", "describe", "optimize", "cluster", "export"):
        rc, out, err = daaam(stage, odd)
        assert rc == 2, (stage, err)
        lines = [line for line in err.splitlines() if line.strip()]
        assert len(lines) == 1 and "neither a run directory" in lines[0] and "notes.txt" in lines[0], err
    rc, _, err = daaam("describe", tmp_path / "missing.bag")
    assert rc == 2 and "does not exist" in err
