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
FRAMES_UNPOSED = "ingest/.frames_unposed.parquet"  # staging while poses are estimated
INGEST_SUMMARY = "ingest/summary.json"


def stage_dir(run: Path, stage: str) -> Path:
    return Path(run) / stage

# map
MAP_OBSERVATIONS = "map/observations.parquet"
MAP_FRAGMENTS = "map/fragments.parquet"
MAP_PLACES = "map/places.parquet"
MAP_PLACE_EDGES = "map/place_edges.parquet"
MAP_BACKGROUND_MESH = "map/background_mesh.ply"
MAP_TRAJECTORY = "map/trajectory.parquet"
MAP_TRAVERSABILITY_PNG = "map/traversability.png"
MAP_TRAVERSABILITY_NPZ = "map/traversability.npz"
MAP_CLASS_VOTES = "map/class_votes.parquet"
MAP_BOX_GROUPS = "map/box_groups.parquet"
MAP_SUMMARY = "map/summary.json"
MAP_DEBUG_DIR = "map/debug"
MAP_SPILL_DIR = "map/.spill"  # retired tracks' geometry while the map stage runs (removed when it ends)

# describe
DESCRIBE_SELECTIONS = "describe/selections.parquet"
DESCRIBE_DESCRIPTIONS = "describe/descriptions.parquet"
DESCRIBE_PLACES = "describe/place_descriptions.parquet"
DESCRIBE_CLASSES = "describe/class_votes.parquet"
DESCRIBE_SUMMARY = "describe/summary.json"

# optimize
OPTIMIZE_OBJECTS = "optimize/objects.json"
OPTIMIZE_SUMMARY = "optimize/summary.json"

# cluster: the complete scene graph (with features) that the query tools read
SCENE_GRAPH = "cluster/scene_graph.json"
CLUSTER_SUMMARY = "cluster/summary.json"

# export
EXPORT_DIR = "export"
