"""The run directory and its ``run.json`` ledger.

``run.json`` records the tool version, the hash of the resolved config, the inputs
(path, size, mtime, and for files under 64 MiB a SHA-256), and for every stage its status
(``running`` / ``complete`` / ``failed``), fingerprint, start time and duration in seconds.

A stage is *up to date* when its recorded status is ``complete``, its fingerprint (its
config section plus the fingerprints of what it read) is unchanged and its outputs exist;
running it again is then a no-op unless ``--force`` is given.
"""

from __future__ import annotations

import hashlib
import json
import logging
import shutil
import sys
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from daaam_cli import __version__
from daaam_cli.artifacts import layout
from daaam_cli.artifacts.atomic import write_json_atomic, write_text_atomic
from daaam_cli.errors import ArtifactError

_log = logging.getLogger("daaam")

RUN_FORMAT = "daaam-run"
RUN_SCHEMA_VERSION = "1.0"
_HASH_LIMIT_BYTES = 64 * 1024 * 1024


def file_fingerprint(path: Path) -> dict[str, Any]:
    """Size, mtime and (for files up to 64 MiB) SHA-256 of a file or every file in a folder."""
    path = Path(path)
    if path.is_dir():
        files = sorted(p for p in path.rglob("*") if p.is_file())
        digest = hashlib.sha256()
        total = 0
        for p in files:
            st = p.stat()
            total += st.st_size
            digest.update(f"{p.relative_to(path)}:{st.st_size}:{st.st_mtime_ns}".encode())
        return {"path": str(path.resolve()), "kind": "dir", "files": len(files), "size": total,
                "listing_sha256": digest.hexdigest()}
    st = path.stat()
    info: dict[str, Any] = {"path": str(path.resolve()), "kind": "file", "size": st.st_size,
                            "mtime_ns": st.st_mtime_ns}
    if st.st_size <= _HASH_LIMIT_BYTES:
        info["sha256"] = hashlib.sha256(path.read_bytes()).hexdigest()
    return info


def fingerprint_of(*parts: Any) -> str:
    blob = json.dumps(parts, sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


@dataclass
class StageOutcome:
    stage: str
    skipped: bool
    seconds: float
    result: dict[str, Any]
    peak_rss_mb: float | None = None  # the process's peak resident memory while the stage ran


# Two stages of one process may run at once (`daaam run` maps while it ingests): each
# read-modify-write of a ledger holds this.
_LEDGER = threading.RLock()


class RunDir:
    """A run directory on disk."""

    def __init__(self, path: Path | str):
        self.path = Path(path)

    # -- paths ------------------------------------------------------------------------------
    def __truediv__(self, rel: str) -> Path:
        return self.path / rel

    @property
    def run_json(self) -> Path:
        return self.path / layout.RUN_JSON

    # -- ledger -----------------------------------------------------------------------------
    def exists(self) -> bool:
        return self.run_json.is_file()

    def load(self) -> dict[str, Any]:
        if not self.run_json.is_file():
            return {"format": RUN_FORMAT, "schema_version": RUN_SCHEMA_VERSION, "tool_version": __version__,
                    "config_hash": None, "inputs": {}, "stages": {}}
        try:
            data = json.loads(self.run_json.read_text())
        except json.JSONDecodeError as exc:
            raise ArtifactError(f"'{self.run_json}' is not valid JSON ({exc}); delete the run directory and rerun") from None
        if data.get("format") != RUN_FORMAT:
            raise ArtifactError(f"'{self.run_json}' is not a daaam run ledger")
        major = str(data.get("schema_version", "0")).split(".")[0]
        if major != RUN_SCHEMA_VERSION.split(".")[0]:
            raise ArtifactError(
                f"'{self.run_json}' has run schema v{data.get('schema_version')}; this daaam reads "
                f"v{RUN_SCHEMA_VERSION}; rerun the pipeline into a new directory"
            )
        return data

    def save(self, data: dict[str, Any]) -> None:
        data["tool_version"] = __version__
        write_json_atomic(self.run_json, data)

    def stage_record(self, stage: str) -> dict[str, Any] | None:
        return self.load().get("stages", {}).get(stage)

    def require_stage(self, stage: str, hint: str | None = None) -> dict[str, Any]:
        """The record of a completed upstream stage, or an error saying what to run."""
        if not self.path.is_dir():
            raise ArtifactError(f"run directory '{self.path}' does not exist")
        record = self.stage_record(stage)
        if record is None or record.get("status") != "complete":
            found = "absent" if record is None else record.get("status")
            what = hint or f"daaam {stage} {self.path}"
            raise ArtifactError(
                f"run directory '{self.path}' has no completed '{stage}' stage (status: {found}); run `{what}` first"
            )
        return record

    def write_resolved_config(self, cfg_dict: dict[str, Any], cfg_hash: str) -> None:
        import yaml

        self.path.mkdir(parents=True, exist_ok=True)
        write_text_atomic(self.path / layout.RESOLVED_CONFIG, yaml.safe_dump(cfg_dict, sort_keys=False))
        with _LEDGER:
            data = self.load()
            data["config_hash"] = cfg_hash
            self.save(data)

    # -- stage execution --------------------------------------------------------------------
    def run_stage(
        self,
        stage: str,
        fingerprint: str,
        outputs: Iterable[str],
        body: Callable[[], dict[str, Any]],
        force: bool = False,
        inputs: dict[str, Any] | None = None,
    ) -> StageOutcome:
        """Run ``body`` as ``stage`` unless it is up to date; keep the ledger honest.

        ``outputs`` are paths relative to the run directory that the stage must produce.
        If the body raises, the stage is marked ``failed`` (so no later stage trusts its
        folder) and, when this call created the run directory, the directory is removed.
        """
        created = not self.path.exists()
        outputs = list(outputs)
        record = self.stage_record(stage) if not created else None
        if (
            not force
            and record is not None
            and record.get("status") == "complete"
            and record.get("fingerprint") == fingerprint
            and all((self.path / rel).exists() for rel in outputs)
        ):
            return StageOutcome(stage, True, 0.0, record.get("result", {}))

        from daaam_cli.artifacts import lock

        lock.acquire(self.path, note=lambda text: _log.warning("%s: %s", self.path, text))
        try:
            return self._run_locked(stage, fingerprint, outputs, body, created, inputs)
        finally:
            lock.release(self.path)

    def _run_locked(self, stage: str, fingerprint: str, outputs: list[str], body: Callable[[], dict[str, Any]],
                    created: bool, inputs: dict[str, Any] | None) -> StageOutcome:
        self.path.mkdir(parents=True, exist_ok=True)
        with _LEDGER:
            data = self.load()
            if inputs:
                data.setdefault("inputs", {}).update(inputs)
            data.setdefault("stages", {})[stage] = {"status": "running", "fingerprint": fingerprint,
                                                   "started_unix": time.time()}
            # Downstream stages of a rerun stage are stale now.
            for later in layout.STAGES[layout.STAGES.index(stage) + 1:] if stage in layout.STAGES else []:
                if later in data["stages"]:
                    data["stages"][later]["status"] = "stale"
            self.save(data)
        start = time.perf_counter()
        release_memory()  # what an earlier stage of this process left is not this stage's peak
        _reset_peak_rss()
        try:
            result = body()
            missing = [rel for rel in outputs if not (self.path / rel).exists()]
            if missing:
                raise ArtifactError(f"stage '{stage}' finished without writing {', '.join(missing)}")
        except BaseException:
            if created:
                shutil.rmtree(self.path, ignore_errors=True)
            elif self.run_json.is_file():  # (not when a stage run alongside failed and removed the folder)
                with _LEDGER:
                    data = self.load()
                    record = data.setdefault("stages", {}).setdefault(stage, {"fingerprint": fingerprint})
                    record["status"] = "failed"
                    record["seconds"] = round(time.perf_counter() - start, 3)
                    self.save(data)
            raise
        seconds = time.perf_counter() - start
        peak = _peak_rss_mb()
        with _LEDGER:
            data = self.load()
            data["stages"][stage] = {
                "status": "complete",
                "fingerprint": fingerprint,
                "started_unix": data["stages"][stage]["started_unix"],
                "seconds": round(seconds, 3),
                "outputs": outputs,
                "result": result,
            }
            if peak is not None:
                data["stages"][stage]["peak_rss_mb"] = peak
            self.save(data)
        return StageOutcome(stage, False, seconds, result, peak)


def release_memory() -> None:
    """Free what is garbage now and hand the allocators' free pages back to the system (Arrow's
    memory pool, and glibc's ``malloc_trim``; elsewhere only the collection), so a stage run
    after another in one process starts from what is really alive: the fragmented heap of the
    map stage would otherwise stay resident through every later stage."""
    import ctypes
    import gc

    gc.collect()
    # Arrow's own pool (mimalloc) keeps freed pages until asked (once pyarrow is imported: a stage
    # run alongside may be importing it this instant)
    pool = getattr(sys.modules.get("pyarrow"), "default_memory_pool", None)
    if pool is not None:
        pool().release_unused()
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL("libc.so.6").malloc_trim(0)
        except (OSError, AttributeError):  # not glibc (musl has no malloc_trim)
            pass


def _reset_peak_rss() -> None:
    """Start a new peak-RSS window (Linux: writing 5 to clear_refs resets VmHWM; elsewhere a no-op)."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
    except OSError:
        pass


def _peak_rss_mb() -> float | None:
    """The process's peak resident memory since the last reset, in MB (None where unknown)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return round(int(line.split()[1]) / 1024, 1)
    except OSError:
        pass
    try:
        import resource

        return round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)  # whole process (no reset)
    except (ImportError, OSError):
        return None
