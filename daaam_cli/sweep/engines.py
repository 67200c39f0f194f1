"""Running a sweep's steps: make (default) or Ray.

- **make**: ``make -C DIR -k -j N all``; make's own output plus one line per finished run; a
  failed step stops only its run (``-k``).
- **Ray**: the simulator recordings as tasks first, then one task per run that runs the run's
  steps in order, each only when stale (its target missing or older than a prerequisite: make's
  rule), with the sweep's ``resources`` per task; a rich progress bar over runs. Without an
  address it starts a local Ray instance; with one it joins that cluster, whose workers must
  see the recordings and ``DIR`` at the same paths (a shared file system).

Both leave the same run folders, so :mod:`daaam_cli.sweep.results` reads the same table.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path
from typing import Any

from daaam_cli.sweep.plan import DONE, Step, daaam_command


def run_make(out_dir: Path, jobs: int) -> int:
    """make's exit status (2 when a target failed)."""
    import shutil

    from daaam_cli.errors import InputError

    make = shutil.which("make")
    if make is None:
        raise InputError("the make engine needs GNU make on PATH (apt-get install make), or use --engine ray")
    return subprocess.call([make, "-C", str(out_dir), "-k", "-j", str(max(1, jobs)), "--no-print-directory", "all"])


def _stale(step: Step, out_dir: Path) -> bool:
    def at(p: str) -> Path:
        return Path(p) if Path(p).is_absolute() else out_dir / p

    target = at(step.target)
    if not target.exists():
        return True
    t = target.stat().st_mtime_ns
    return any(at(d).exists() and at(d).stat().st_mtime_ns > t for d in step.deps)


def run_steps_here(steps: list[Step], out_dir: str, daaam: list[str]) -> dict[str, Any]:
    """Run ``steps`` in order in ``out_dir`` (stale ones only); stop at the first failure.
    Returns ``{"ran": [...], "failed": step name or None, "log": path or None}``."""
    base = Path(out_dir)
    ran: list[str] = []
    for step in steps:
        if not _stale(step, base):
            continue
        log = base / step.log
        log.parent.mkdir(parents=True, exist_ok=True)
        with open(log, "w") as fh:
            rc = subprocess.call([*daaam, *step.argv], cwd=base, stdout=fh, stderr=subprocess.STDOUT,
                                 env={**os.environ})
        if rc != 0:
            target = base / step.target
            if target.exists():  # as make's .DELETE_ON_ERROR
                target.unlink()
            return {"ran": ran, "failed": step.name, "log": str(log)}
        ran.append(step.name)
    return {"ran": ran, "failed": None, "log": None}


def run_ray(out_dir: Path, sims: list[Step], runs: dict[str, list[Step]], resources: dict[str, float],
            address: str | None, console: Any) -> dict[str, dict[str, Any]]:
    """Run the sweep on Ray; run name (or sim recording) → the task's report. ``console``: the rich
    console its progress bar and per-run lines go to."""
    from daaam_cli.models.extras import require

    ray = require("ray", "daaam sweep --engine ray")
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    started_here = not ray.is_initialized()
    if started_here:
        kwargs: dict[str, Any] = {"address": address} if address else {
            "num_cpus": os.cpu_count() or 1, "include_dashboard": False}
        ray.init(log_to_driver=False, configure_logging=False, **kwargs)
    opts = {"num_cpus": resources.get("num_cpus", 1.0)}
    if resources.get("num_gpus"):
        opts["num_gpus"] = resources["num_gpus"]
    if resources.get("memory"):
        opts["memory"] = resources["memory"]
    task = ray.remote(**opts)(run_steps_here)
    daaam = daaam_command()
    reports: dict[str, dict[str, Any]] = {}
    try:
        with Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                      TimeElapsedColumn(), console=console, transient=False) as bar:
            if sims:
                sim_bar = bar.add_task("recordings", total=len(sims))
                pending = {task.remote([s], str(out_dir), daaam): s.unit for s in sims}
                while pending:
                    done, _ = ray.wait(list(pending), num_returns=1)
                    reports[pending.pop(done[0])] = ray.get(done[0])
                    bar.advance(sim_bar)
            failed_sims = {u for u, r in reports.items() if r["failed"]}
            run_bar = bar.add_task("runs", total=len(runs))
            pending = {}
            for name, steps in runs.items():
                rec = name.split("__", 1)[0]
                if rec in failed_sims:
                    reports[name] = {"ran": [], "failed": "sim", "log": reports[rec]["log"]}
                    bar.advance(run_bar)
                    continue
                pending[task.remote(steps, str(out_dir), daaam)] = name
            while pending:
                done, _ = ray.wait(list(pending), num_returns=1)
                name = pending.pop(done[0])
                report = reports[name] = ray.get(done[0])
                if report["failed"] is None:
                    (out_dir / "runs" / name / DONE).touch()
                    console.print(f"✓ {name}")
                else:
                    console.print(f"✗ {name}: {report['failed']} failed, see {report['log']}")
                bar.advance(run_bar)
    finally:
        if started_here:
            ray.shutdown()
    return reports
