"""The sweep's results table: one row per run (``DIR/results.parquet``, ``results.csv``,
``results.png``), read from the run folders, so either engine gives the same table."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from daaam_cli.artifacts import layout
from daaam_cli.sweep.plan import MEMORY_METRICS, RUN_METRICS, Step, run_dir
from daaam_cli.sweep.spec import STAGES, Sweep

RESULTS_PARQUET = "results.parquet"
RESULTS_CSV = "results.csv"
RESULTS_PNG = "results.png"
TIMING_PREFIX = "seconds_"
PLOTTED = ("recall", "precision", "position_error_median_m", "retrieval_top5", "colour_accuracy", "frames_per_s")


def _json(path: Path) -> dict[str, Any] | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def run_row(sweep: Sweep, out_dir: Path, run: Any, steps: list[Step]) -> dict[str, Any]:
    """What one run folder says: status, the first failed step and its log, timings, counts, metrics."""
    r = out_dir / run_dir(run)
    row: dict[str, Any] = {"run": run.name, "recording": run.recording.name, "variant": run.variant.name,
                           "status": "ok", "failed_step": None, "log": None}
    for step in steps:
        target = Path(step.target) if Path(step.target).is_absolute() else out_dir / step.target
        if not target.is_file():
            row.update(status="failed" if (out_dir / step.log).is_file() else "not run", failed_step=step.name,
                       log=str(out_dir / step.log))
            break
    ledger = _json(r / layout.RUN_JSON) or {}
    stages = ledger.get("stages", {})
    total = 0.0
    for stage in STAGES:
        seconds = (stages.get(stage) or {}).get("seconds")
        row[TIMING_PREFIX + stage] = seconds
        total += seconds or 0.0
    result = lambda stage: (stages.get(stage) or {}).get("result") or {}  # noqa: E731
    frames = result("ingest").get("frames")
    row["frames"] = frames
    row["frames_per_s"] = (frames / total) if frames and total > 0 else None
    row["fragments"] = result("map").get("fragments")
    row["objects"] = result("optimize").get("objects")
    row["regions"] = result("cluster").get("regions")
    row["places"] = result("map").get("places")
    memory = _json(r / MEMORY_METRICS)
    for key, value in ((memory or {}).get("metrics") or {}).items():
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            row[key] = float(value)
    agent = _json(r / RUN_METRICS)
    for key, value in ((agent or {}).get("summary") or (agent or {}).get("metrics") or {}).items():
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            row[f"qa_{key}"] = float(value)
    return row


def collect(sweep: Sweep, out_dir: Path, runs: dict[str, list[Step]]) -> list[dict[str, Any]]:
    by_name = {run.name: run for run in sweep.runs}
    return [run_row(sweep, out_dir, by_name[name], steps) for name, steps in runs.items()]


def write_results(rows: list[dict[str, Any]], out_dir: Path) -> None:
    """results.parquet / .csv (atomic) and results.png."""
    import pyarrow as pa
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    from daaam_cli.artifacts.atomic import atomic_path

    keys: list[str] = []
    for row in rows:
        keys.extend(k for k in row if k not in keys)
    table = pa.table({k: [row.get(k) for row in rows] for k in keys})
    with atomic_path(out_dir / RESULTS_PARQUET) as tmp:
        pq.write_table(table, tmp)
    with atomic_path(out_dir / RESULTS_CSV) as tmp:
        pacsv.write_csv(table, tmp)
    plot_results(rows, out_dir / RESULTS_PNG)


def plot_results(rows: list[dict[str, Any]], path: Path) -> None:
    """Each metric by variant, one point per recording."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from daaam_cli.artifacts.atomic import atomic_path

    metrics = [m for m in PLOTTED if any(isinstance(r.get(m), float) for r in rows)]
    variants = list(dict.fromkeys(r["variant"] for r in rows))
    recordings = list(dict.fromkeys(r["recording"] for r in rows))
    fig, axes = plt.subplots(1, max(len(metrics), 1), figsize=(3.2 * max(len(metrics), 1), 3.2), squeeze=False)
    for ax, metric in zip(axes[0], metrics, strict=False):
        for k, rec in enumerate(recordings):
            xs = [variants.index(r["variant"]) + (k - (len(recordings) - 1) / 2) * 0.06 for r in rows
                  if r["recording"] == rec and isinstance(r.get(metric), float)]
            ys = [r[metric] for r in rows if r["recording"] == rec and isinstance(r.get(metric), float)]
            ax.plot(xs, ys, "o", label=rec, alpha=0.8)
        ax.set_title(metric, fontsize=9)
        ax.set_xticks(range(len(variants)), variants, fontsize=8, rotation=20)
        ax.grid(alpha=0.3)
    if metrics:
        axes[0][0].legend(fontsize=6, loc="best")
    else:
        axes[0][0].text(0.5, 0.5, "no metrics yet", ha="center")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)


def read_results(out_dir: Path) -> list[dict[str, Any]]:
    import pyarrow.parquet as pq

    from daaam_cli.errors import ArtifactError

    path = Path(out_dir) / RESULTS_PARQUET
    if not path.is_file():
        raise ArtifactError(f"no sweep results at '{path}'; run `daaam sweep SWEEP.yaml --out {out_dir}` first")
    return pq.read_table(path).to_pylist()
