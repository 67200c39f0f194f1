"""Reading and writing the scene graph of a run (``RUN/cluster/scene_graph.json``)."""

from __future__ import annotations

import json
from pathlib import Path

from daaam_cli.artifacts import layout
from daaam_cli.artifacts.atomic import write_json_atomic
from daaam_cli.core.scene_graph import SceneGraph
from daaam_cli.errors import ArtifactError


def scene_graph_path(run_or_file: Path) -> Path:
    """Accept a run directory or a scene_graph.json file."""
    p = Path(run_or_file)
    return p if p.is_file() else p / layout.SCENE_GRAPH


def load_scene_graph(run_or_file: Path) -> SceneGraph:
    path = scene_graph_path(run_or_file)
    if not path.is_file():
        raise ArtifactError(
            f"no scene graph at '{path}'; run the pipeline first (`daaam run SRC --out RUN`, or `daaam cluster RUN`)"
        )
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ArtifactError(f"scene graph '{path}' is not valid JSON ({exc}); rerun `daaam cluster` with --force") \
            from None
    return SceneGraph.from_dict(data)


def save_scene_graph(graph: SceneGraph, path: Path) -> None:
    write_json_atomic(path, graph.to_dict(with_features=True))
