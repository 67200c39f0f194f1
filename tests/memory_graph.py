"""A small hand-made 4D scene graph for the query, agent and memory-evaluation tests.

Times are seconds from start, positions metres. Features are real all-MiniLM-L6-v2
embeddings of the descriptions (the default, offline text model), unless ``embed`` says
otherwise; ``feature_models`` records the model as ``daaam describe`` does.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from daaam_cli.artifacts.scene_graph_io import save_scene_graph
from daaam_cli.core.scene_graph import (
    AgentPose,
    DescriptionEntry,
    ObjectNode,
    Placement,
    PlaceNode,
    RegionNode,
    RegionVisit,
    SceneGraph,
)

DESCRIPTIONS = {
    1: "a red ceramic mug",
    2: "a blue office chair",
    3: "a green potted plant",
    4: "a person in a red shirt walking",
    5: "a white wooden table",
    6: "a second red mug",
}


def minilm():
    from daaam_cli.models.embedder import make_text_embedder

    return make_text_embedder()


def build_graph(embed: Callable[[list[str]], np.ndarray] | None = None,
                feature_models: dict | None = None) -> SceneGraph:
    """Six objects in two regions over 20 s; object 1 was moved at 10 s, object 4 is a walking person."""
    if embed is None:
        from daaam_cli.models.embedder import feature_record

        model = minilm()
        embed = model.embed
        feature_models = feature_models if feature_models is not None else feature_record(model).to_dict()
    feats = dict(zip(DESCRIPTIONS, embed(list(DESCRIPTIONS.values())), strict=True))

    def box(c: list[float], h: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
        return np.array(c) - h, np.array(c) + h

    def obj(i: int, pos: list[float], first: float, last: float, timeline: list[tuple[float, float]],
            **kw: object) -> ObjectNode:
        lo, hi = box(pos)
        return ObjectNode(i, DESCRIPTIONS[i], np.array(pos), lo, hi, first, last, timeline, feature=feats[i],
                          **kw)  # type: ignore[arg-type]

    objects = [
        obj(1, [3.1, 1.0, 0.8], 2.5, 19.0, [(2.5, 5.0), (15.0, 19.0)],
            history=[DescriptionEntry("a mug", 2.5, 5.0), DescriptionEntry(DESCRIPTIONS[1], 15.0, 19.0)],
            placements=[Placement(np.array([1.0, 0.0, 0.9]), 2.5, 5.0), Placement(np.array([3.1, 1.0, 0.8]), 15.0, 19.0)],
            region_id=0),
        obj(2, [2.0, 2.3, 0.45], 8.0, 9.0, [(8.0, 9.0)], region_id=1),
        obj(3, [0.5, 1.5, 0.7], 1.0, 18.0, [(1.0, 6.0), (16.0, 18.0)], region_id=0),
        obj(4, [0.0, 4.0, 0.9], 12.0, 14.0, [(12.0, 14.0)], dynamic=True,
            trajectory=[(12.0, 0.0, 2.2, 0.9), (13.0, 0.0, 3.1, 0.9), (14.0, 0.0, 4.0, 0.9)]),
        obj(5, [1.0, 0.0, 0.37], 0.5, 20.0, [(0.5, 20.0)], region_id=0),
        obj(6, [9.0, 9.0, 0.0], 16.0, 17.0, [(16.0, 17.0)], region_id=1),
    ]
    places = [PlaceNode(0, np.array([0.5, 0.0, 0.0]), "tiled floor", 0, (1.0, 1.0), 0.0, 20.0),
              PlaceNode(1, np.array([2.0, 2.5, 0.0]), "carpet", 1, (1.0, 1.0), 7.0, 20.0)]
    regions = [RegionNode(0, "kitchen", "a kitchen with a table, a mug and a plant", [0], [1, 3, 5],
                          [RegionVisit(0.0, 6.0, np.zeros(3), np.array([1.0, 1.0, 0.0])),
                           RegionVisit(14.0, 20.0, np.array([1.0, 1.0, 0.0]), np.array([0.5, 0.0, 0.0]))],
                          np.array([1.0, 0.5, 0.0])),
               RegionNode(1, "office", "an office with a blue chair", [1], [2, 6],
                          [RegionVisit(6.0, 14.0, np.array([1.0, 1.0, 0.0]), np.array([1.0, 1.0, 0.0]))],
                          np.array([2.0, 2.5, 0.0]))]
    agent = [AgentPose(float(t), np.array([0.1 * t, 0.05 * t, 0.0]), np.radians(9.0 * t)) for t in range(21)]
    return SceneGraph(objects, places, [(0, 1)], regions, agent, time_origin_ns=1_700_000_000_000_000_000,
                      feature_models=feature_models or {})


def save_run(graph: SceneGraph, run: Path) -> Path:
    """Write ``graph`` as RUN/cluster/scene_graph.json; returns RUN."""
    save_scene_graph(graph, Path(run) / "cluster" / "scene_graph.json")
    return Path(run)
