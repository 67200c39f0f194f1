"""Config, run directory, self-describing Parquet and CLI plumbing."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import pyarrow as pa
import pytest
from conftest import REPO

from daaam_cli.artifacts.parquet_io import TableHeader, check_header, read_table, write_table
from daaam_cli.artifacts.run_dir import RunDir
from daaam_cli.configuration import config_hash, load_config
from daaam_cli.errors import ArtifactError, ConfigError


def test_default_config_loads_and_matches_dataclass_defaults():
    from daaam_cli.config_schema import DaaamConfig
    from daaam_cli.configuration import DEFAULT_CONFIG_PATH, defaults_yaml

    cfg = load_config()
    assert cfg.ingest.sync_tolerance_s == 0.02
    assert cfg.runtime.seed == 0
    assert cfg == DaaamConfig()  # the packaged YAML and the dataclasses say the same ...
    # ... because the YAML is generated from them, every key with its documentation
    assert DEFAULT_CONFIG_PATH.read_text() == defaults_yaml(), (
        "daaam_cli/configs/default.yaml is out of date: `daaam config defaults > daaam_cli/configs/default.yaml`")
    assert "# Keep every n-th synchronised frame." in defaults_yaml()


def test_unknown_key_suggests_nearest(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("ingest:\n  sync_tolerence_s: 0.1\n")
    with pytest.raises(ConfigError, match="did you mean 'sync_tolerance_s'"):
        load_config(bad)
    with pytest.raises(ConfigError, match="did you mean 'ingest'"):
        load_config(overrides=["ingset.stride=2"])


def test_set_overrides_are_typed():
    cfg = load_config(overrides=["ingest.stride=3", "ingest.rgb_topic=/cam/rgb", "ingest.max_frames=null"])
    assert cfg.ingest.stride == 3 and cfg.ingest.rgb_topic == "/cam/rgb" and cfg.ingest.max_frames is None
    with pytest.raises(ConfigError, match="ingest.stride"):
        load_config(overrides=["ingest.stride=fast"])
    with pytest.raises(ConfigError, match="key.path=value"):
        load_config(overrides=["ingest.stride"])


def test_config_hash_changes_with_values():
    a = load_config()
    b = load_config(overrides=["ingest.stride=2"])
    assert config_hash(a.ingest) != config_hash(b.ingest)
    assert config_hash(a.runtime) == config_hash(b.runtime)


def _table():
    return pa.table({"x": pa.array([1, 2, 3], pa.int64())})


def test_parquet_header_roundtrip_and_major_refusal(tmp_path):
    path = tmp_path / "t.parquet"
    write_table(path, _table(), TableHeader("daaam.test", "1.2", config_hash="abc", extra={"k": 1}))
    header = check_header(path, "daaam.test", 1)
    assert header.config_hash == "abc" and header.extra == {"k": 1} and header.producer.startswith("daaam")
    assert read_table(path, "daaam.test", 1).column("x").to_pylist() == [1, 2, 3]
    with pytest.raises(ArtifactError, match="reads v2"):
        check_header(path, "daaam.test", 2)
    with pytest.raises(ArtifactError, match="expected 'daaam.other'"):
        check_header(path, "daaam.other", 1)


def test_parquet_corrupt_and_foreign_files(tmp_path):
    junk = tmp_path / "junk.parquet"
    junk.write_bytes(b"not parquet at all")
    with pytest.raises(ArtifactError, match="junk.parquet"):
        check_header(junk, "daaam.test", 1)
    import pyarrow.parquet as pq

    foreign = tmp_path / "foreign.parquet"
    pq.write_table(_table(), foreign)
    with pytest.raises(ArtifactError, match="no daaam header"):
        check_header(foreign, "daaam.test", 1)


def test_atomic_write_leaves_nothing_on_failure(tmp_path):
    from daaam_cli.artifacts.atomic import atomic_path

    dest = tmp_path / "out.txt"
    with pytest.raises(RuntimeError):
        with atomic_path(dest) as tmp:
            tmp.write_text("half")
            raise RuntimeError("interrupted")
    assert not dest.exists() and list(tmp_path.iterdir()) == []


def test_run_stage_skips_when_up_to_date_and_force_reruns(tmp_path):
    run = RunDir(tmp_path / "run")
    calls = []

    def body():
        calls.append(1)
        (run.path / "ingest").mkdir(parents=True, exist_ok=True)
        (run.path / "ingest" / "a.txt").write_text("x")
        return {"n": len(calls)}

    first = run.run_stage("ingest", "fp1", ["ingest/a.txt"], body)
    assert not first.skipped and calls == [1]
    second = run.run_stage("ingest", "fp1", ["ingest/a.txt"], body)
    assert second.skipped and calls == [1] and second.result == {"n": 1}
    third = run.run_stage("ingest", "fp1", ["ingest/a.txt"], body, force=True)
    assert not third.skipped and calls == [1, 1]
    changed = run.run_stage("ingest", "fp2", ["ingest/a.txt"], body)
    assert not changed.skipped
    ledger = json.loads((run.path / "run.json").read_text())
    assert ledger["stages"]["ingest"]["status"] == "complete"
    assert ledger["stages"]["ingest"]["seconds"] >= 0


def test_failed_stage_is_marked_and_new_run_dir_removed(tmp_path):
    fresh = RunDir(tmp_path / "fresh")

    def boom():
        (fresh.path / "ingest").mkdir(parents=True, exist_ok=True)
        raise ArtifactError("bad input")

    with pytest.raises(ArtifactError):
        fresh.run_stage("ingest", "fp", ["ingest/a.txt"], boom)
    assert not fresh.path.exists()

    existing = RunDir(tmp_path / "existing")
    existing.run_stage("ingest", "fp", [], lambda: {})
    with pytest.raises(ArtifactError):
        existing.run_stage("map", "fp", [], lambda: (_ for _ in ()).throw(ArtifactError("x")))
    assert existing.stage_record("map")["status"] == "failed"
    with pytest.raises(ArtifactError, match="no completed 'map' stage"):
        existing.require_stage("map")


def test_rerun_upstream_marks_downstream_stale(tmp_path):
    run = RunDir(tmp_path / "r")
    run.run_stage("ingest", "a", [], lambda: {})
    run.run_stage("map", "a", [], lambda: {})
    run.run_stage("ingest", "b", [], lambda: {})
    assert run.stage_record("map")["status"] == "stale"


def test_missing_run_and_bad_ledger(tmp_path):
    with pytest.raises(ArtifactError, match="does not exist"):
        RunDir(tmp_path / "nope").require_stage("ingest")
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "run.json").write_text("{")
    with pytest.raises(ArtifactError, match="not valid JSON"):
        RunDir(tmp_path / "bad").require_stage("ingest")


def test_help_lists_every_stage_and_is_fast():
    env_cmd = [sys.executable, "-X", "importtime", "-m", "daaam_cli", "--help"]
    start = time.perf_counter()
    proc = subprocess.run(env_cmd, capture_output=True, text=True, cwd=REPO)
    elapsed = time.perf_counter() - start
    assert proc.returncode == 0, proc.stderr[-2000:]
    for name in ("ingest", "map", "describe", "optimize", "cluster", "export", "run", "realtime", "sim",
                 "search", "query", "eval"):
        assert f" {name} " in proc.stdout
    imported = {line.split("|")[-1].strip().split(".")[0] for line in proc.stderr.splitlines() if "|" in line}
    for heavy in ("torch", "open3d", "numpy", "gtsam", "pyarrow", "cv2"):
        assert heavy not in imported, f"--help imports {heavy}"
    assert elapsed < 5.0  # generous: the import check above is the real guard


def test_unbuilt_command_says_so(daaam, tmp_path):
    from pathlib import Path

    from daaam_cli.cli import main as cli_main

    text = "".join(p.read_text() for p in Path(cli_main.__file__).parent.glob("*.py"))
    unbuilt = [name for name in ("map", "describe", "optimize", "cluster", "export", "run", "realtime")
               if f'_not_built("{name}")' in text]
    for name in unbuilt:
        args = [name, tmp_path] if name not in ("run", "realtime") else [name, tmp_path, "--out", tmp_path / "o"]
        rc, _, err = daaam(*args)
        assert rc != 0 and "not built" in err


def test_config_error_is_one_line_exit_2(daaam, tmp_path):
    rc, _, err = daaam("config", "show", "--set", "ingest.nope=1")
    assert rc == 2
    assert "unknown config key 'ingest.nope'" in err and "Traceback" not in err
    rc, out, _ = daaam("config", "show", "--set", "ingest.stride=4")
    assert rc == 0 and "stride: 4" in out


def test_algorithms_do_not_import_cli_or_io_layers():
    """Imports point one way: core/ and algorithm modules never import the CLI."""
    offenders = []
    for path in (REPO / "daaam_cli").rglob("*.py"):
        rel = path.relative_to(REPO / "daaam_cli")
        if rel.parts[0] == "cli":
            continue
        imports = [line.strip() for line in path.read_text().splitlines()
                   if line.strip().startswith(("import ", "from "))]
        if any("daaam_cli.cli" in line for line in imports) and rel.name != "__main__.py":
            offenders.append(str(rel))
        if rel.parts[0] == "core" and any("typer" in ln or "daaam_cli.artifacts" in ln for ln in imports):
            offenders.append(str(rel))
    assert offenders == []


def test_failures_are_logged_with_traceback_in_the_run_log(daaam, tmp_path):
    import logging

    run = tmp_path / "run"
    RunDir(run).run_stage("other", "fp", [], lambda: {})
    try:
        rc, _, err = daaam("map", run)
        assert rc == 2 and "no completed 'ingest' stage" in err and "Traceback" not in err
        log = (run / "run.log").read_text()
        assert "daaam map" in log and "Traceback" in log and "ArtifactError" in log
    finally:  # the run-log handler is process-wide: detach it for the other tests
        root = logging.getLogger()
        for h in list(root.handlers):
            if type(h).__name__ == "_RunLogHandler":
                root.removeHandler(h)


def test_run_log_keeps_daaam_debug_not_other_libraries_debug_and_the_command_of_a_new_run(tmp_path):
    import logging

    from daaam_cli.cli.options import _RunLogHandler

    run = tmp_path / "new-run"  # made by the command after it started logging
    handler = _RunLogHandler(run)
    handler.handle(logging.getLogger("daaam").makeRecord("daaam", logging.INFO, __file__, 0, "daaam run x", (), None))
    run.mkdir()
    for name, level, text in [("daaam_cli.mapping", logging.DEBUG, "ours"),
                              ("matplotlib.font_manager", logging.DEBUG, "findfont"),
                              ("matplotlib", logging.INFO, "theirs at info")]:
        handler.handle(logging.getLogger(name).makeRecord(name, level, __file__, 0, text, (), None))
    log = (run / "run.log").read_text()
    assert log.index("daaam run x") < log.index("ours")
    # a run that logs nothing more once its folder exists still gets its command line (at exit)
    quiet = tmp_path / "quiet-run"
    handler = _RunLogHandler(quiet)
    handler.handle(logging.getLogger("daaam").makeRecord("daaam", logging.INFO, __file__, 0, "daaam run y", (), None))
    quiet.mkdir()
    handler.flush()
    assert "daaam run y" in (quiet / "run.log").read_text()
    assert "ours" in log and "theirs at info" in log and "findfont" not in log


@pytest.mark.parametrize("raised, expected", [
    (OSError(28, "No space left on device", "/data/run/map/fragments.parquet"),
     "no space left on the device ('/data/run/map/fragments.parquet')"),
    (OSError("[Errno 28] Error writing bytes to file. Detail: [errno 28] No space left on device"),  # pyarrow's
     "no space left on the device"),
    (PermissionError(13, "Permission denied", "/ro/run"), "permission denied ('/ro/run')"),
])
def test_a_full_disk_or_forbidden_folder_is_one_line_not_an_internal_error(daaam, monkeypatch, tmp_path, raised,
                                                                          expected):
    import daaam_cli.batch as batch

    def fails(*_args, **_kwargs):
        raise raised

    monkeypatch.setattr(batch, "run_pipeline", fails)
    rc, _, err = daaam("run", REPO / "README.md", "--out", tmp_path / "run")
    assert rc == 2 and "internal error" not in err and "Traceback" not in err
    assert expected in err and "rerun the same command" in err and len(err.strip().splitlines()) <= 2


def test_other_os_errors_stay_internal_errors(daaam, monkeypatch, tmp_path):
    import daaam_cli.batch as batch

    def fails(*_args, **_kwargs):
        raise ConnectionResetError(104, "Connection reset by peer")

    monkeypatch.setattr(batch, "run_pipeline", fails)
    rc, _, err = daaam("run", REPO / "README.md", "--out", tmp_path / "run")
    assert rc == 1 and "internal error: ConnectionResetError" in err
