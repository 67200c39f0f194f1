"""The batch runner: every stage in order over the files of one run directory."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from daaam_cli.artifacts.run_dir import StageOutcome

STAGE_ORDER = ("ingest", "map", "describe", "optimize", "cluster", "export")


def stage_runner(name: str) -> Callable[..., StageOutcome]:
    if name == "ingest":
        from daaam_cli.ingest.stage import run_ingest

        return run_ingest
    if name == "map":
        from daaam_cli.mapping.stage import run_map

        return run_map
    if name == "describe":
        from daaam_cli.describe.stage import run_describe

        return run_describe
    if name == "optimize":
        from daaam_cli.optimize.stage import run_optimize

        return run_optimize
    if name == "cluster":
        from daaam_cli.cluster.stage import run_cluster

        return run_cluster
    from daaam_cli.export.stage import run_export

    return run_export


def _start_text_embedder(cfg: Any) -> None:
    from daaam_cli.models.embedder_process import text_embedder_ahead

    text_embedder_ahead(cfg.describe.embedder)


def run_pipeline(src: Path, out: Path, cfg: Any, force: bool = False,
                 on_stage: Callable[[str, str, StageOutcome | None], None] | None = None) -> dict[str, StageOutcome]:
    """ingest → map → describe → optimize → cluster → export. ``on_stage(name, 'start'|'done', outcome)``.

    ``force`` reruns every stage; otherwise stages whose inputs are unchanged are skipped,
    and a stage after a rerun one always reruns (its input fingerprint changed).
    """
    outcomes: dict[str, StageOutcome] = {}
    for name in STAGE_ORDER:
        if on_stage:
            on_stage(name, "start", None)
        run = stage_runner(name)
        # Describe's text embedder loads in a process of its own where a core is free: while
        # ingest runs (its reader thread and Parquet's writer leave a third of the second core),
        # or, when ingest is up to date, once map's frames are mapped. Started once per process.
        if name == "ingest":
            outcome = run(src, out, cfg, force=force, on_start=lambda: _start_text_embedder(cfg))
        elif name == "map":
            outcome = run(out, cfg, force=force, on_frames_done=lambda: _start_text_embedder(cfg))
        else:
            outcome = run(out, cfg, force=force)
        outcomes[name] = outcome
        if on_stage:
            on_stage(name, "done", outcome)
    return outcomes
