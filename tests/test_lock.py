"""One writer per run folder: the lock in RUN/.daaam.lock, its holder, stale takeover, readers."""

from __future__ import annotations

import json
import logging
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from daaam_cli.artifacts import lock
from daaam_cli.artifacts.run_dir import RunDir

DAAAM = [sys.executable, "-m", "daaam_cli"]


def _write_lock(run: Path, pid: int, command: str = "daaam run rec.mcap --out RUN") -> None:
    run.mkdir(parents=True, exist_ok=True)
    (run / lock.LOCK_NAME).write_text(json.dumps({"pid": pid, "host": socket.gethostname(), "command": command,
                                                  "started_unix": time.time()}))


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_a_stage_holds_the_lock_while_it_writes_and_leaves_no_file(tmp_path):
    run = RunDir(tmp_path / "run")
    seen = {}

    def body():
        seen["holder"] = lock.holder_of(run.path)
        return {}

    run.run_stage("ingest", "fp", [], body)
    assert seen["holder"]["pid"] == os.getpid() and seen["holder"]["host"] == socket.gethostname()
    assert not (run.path / lock.LOCK_NAME).exists()
    assert run.stage_record("ingest")["peak_rss_mb"] > 10  # the peak memory of the stage, in MB


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the peak window and malloc_trim are Linux's")
def test_a_stage_s_peak_is_its_own_not_what_an_earlier_stage_left_behind(tmp_path):
    import numpy as np

    run = RunDir(tmp_path / "run")
    held = []

    def heavy():  # leaves ~400 MB of freed, fragmented heap (small blocks, every 50th kept)
        blocks = [np.ones(1000) for _ in range(50_000)]
        held.extend(blocks[::50])
        return {}

    run.run_stage("ingest", "fp", [], heavy)
    run.run_stage("map", "fp", [], dict)
    assert run.stage_record("ingest")["peak_rss_mb"] > 350
    assert run.stage_record("map")["peak_rss_mb"] < run.stage_record("ingest")["peak_rss_mb"] - 250


def test_a_live_holder_stops_a_second_writer_with_its_name(tmp_path):
    run = tmp_path / "run"
    RunDir(run).run_stage("ingest", "done", [], dict)
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        _write_lock(run, holder.pid)
        with pytest.raises(lock.RunLockedError, match=rf"pid {holder.pid} on .*daaam run rec.mcap"):
            RunDir(run).run_stage("map", "fp", [], dict)
        # a stage that is up to date writes nothing and needs no lock (readers never wait)
        assert RunDir(run).run_stage("ingest", "done", [], dict).skipped
        assert lock.holder_of(run)["pid"] == holder.pid  # the holder's lock is left alone
    finally:
        holder.kill()
        holder.wait()


def test_a_stale_lock_is_taken_over_and_noted(tmp_path, caplog):
    run = tmp_path / "run"
    dead = _dead_pid()
    _write_lock(run, dead)
    with caplog.at_level(logging.WARNING, logger="daaam"):
        RunDir(run).run_stage("ingest", "fp", [], dict)
    assert RunDir(run).stage_record("ingest")["status"] == "complete"
    assert f"took over a stale lock of pid {dead}" in caplog.text
    assert not (run / lock.LOCK_NAME).exists()


def test_inside_a_command_the_lock_lasts_until_the_command_ends(tmp_path):
    run = RunDir(tmp_path / "run")
    with lock.command_scope("daaam run x --out run"):
        run.run_stage("ingest", "a", [], dict)
        held = lock.holder_of(run.path)
        run.run_stage("map", "b", [], dict)
    assert held is not None and held["command"] == "daaam run x --out run"
    assert not (run.path / lock.LOCK_NAME).exists()


@pytest.fixture(scope="module")
def small_recording(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("sim")
    rc = subprocess.run([*DAAAM, "sim", "--out", str(out), "--seed", "3", "--preset", "small", "--duration", "6",
                         "--width", "160", "--height", "120"], capture_output=True, text=True)
    assert rc.returncode == 0, rc.stderr
    return out / "recording.mcap"


def _wait_for_lock(run: Path, proc: subprocess.Popen, timeout_s: float = 120) -> dict:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and proc.poll() is None:
        holder = lock.holder_of(run)
        if holder:
            return holder
        time.sleep(0.05)
    raise AssertionError("the first run never took the lock")


def test_two_runs_on_one_folder_and_a_killed_one(small_recording, tmp_path):
    """The whole pipeline under the lock (a complete run after a takeover) is test_pipeline's
    business; here only who may write, and when."""
    run = tmp_path / "run"
    env = {**os.environ, "DAAAM_MODEL_DIR": str(tmp_path / "no-models")}  # no detector: a lighter run
    first = subprocess.Popen([*DAAAM, "run", str(small_recording), "--out", str(run)], env=env,
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        holder = _wait_for_lock(run, first)
        assert holder["pid"] == first.pid and "daaam run" in holder["command"]
        t0 = time.monotonic()
        second = subprocess.run([*DAAAM, "run", str(small_recording), "--out", str(run)], env=env,
                                capture_output=True, text=True, timeout=60)
        second_s = time.monotonic() - t0
        assert second.returncode == 2, second.stderr
        # stages the first run already finished are up to date (no lock needed); the first one that
        # would write stops the command in one line
        line = second.stderr.strip().splitlines()[-1]
        assert line.startswith("error: ") and f"pid {first.pid}" in line and "daaam run" in line
        assert second_s < 5  # at once: it waits for nothing (about 1 s here, most of it Python's start)
        os.kill(first.pid, signal.SIGKILL)  # killed mid-run: the lock stays behind, stale
        first.wait()
        assert lock.holder_of(run)["pid"] == first.pid
    finally:
        if first.poll() is None:
            first.kill()
    # the next writer (here the first stage again, the cheapest) takes the dead run's lock over
    again = subprocess.run([*DAAAM, "ingest", str(small_recording), "--out", str(run), "--force"], env=env,
                           capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr
    assert f"took over a stale lock of pid {first.pid}" in (run / "run.log").read_text()
    assert not (run / lock.LOCK_NAME).exists()
    assert json.loads((run / "run.json").read_text())["stages"]["ingest"]["status"] == "complete"
