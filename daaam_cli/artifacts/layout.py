"""Every path of a run directory, in one place.

A run directory ``RUN/`` holds ``run.json`` (see :mod:`daaam_cli.artifacts.run_dir`),
``config.yaml`` (the resolved configuration) and one folder per stage.
"""

from __future__ import annotations

from pathlib import Path

RUN_JSON = "run.json"
RESOLVED_CONFIG = "config.yaml"
RUN_LOG = "run.log"

STAGES = ("ingest", "map", "describe", "optimize", "cluster", "export")

# ingest
FRAMES = "ingest/frames.parquet"
INGEST_SUMMARY = "ingest/summary.json"


def stage_dir(run: Path, stage: str) -> Path:
    return Path(run) / stage
