"""Scene-graph exporters: JSON, GraphML, Spark-DSG and a top-down picture (:mod:`.png`); the 3D viewers'
files are in :mod:`.rerun_rrd` and :mod:`.foxglove_mcap`.

Each writer takes a :class:`SceneGraph` and a destination path and writes atomically.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from daaam_cli.artifacts.atomic import atomic_path, write_json_atomic
from daaam_cli.core.scene_graph import SceneGraph
from daaam_cli.export.png import write_png
from daaam_cli.models.detector import COCO_CLASSES

FORMATS = ("json", "graphml", "spark-dsg", "png", "render", "rrd", "mcap", "colmap")
FILENAMES = {"json": "scene_graph.json", "graphml": "scene_graph.graphml", "spark-dsg": "scene_graph.sparkdsg.json",
             "png": "scene_graph.png", "render": "scene_graph_3d.png", "rrd": "scene_graph.rrd",
             "mcap": "scene_graph.mcap", "colmap": "colmap"}
# need only the ingested frames (and the map's mesh when there is one), not a scene graph
FRAME_FORMATS = ("colmap",)
# drawn from the run's whole scene (mesh, camera, images), not the graph alone
VIEWER_FORMATS = ("render", "rrd", "mcap")


def write_json(graph: SceneGraph, path: Path, with_features: bool = True) -> None:
    write_json_atomic(path, graph.to_dict(with_features=with_features))


# -- GraphML ----------------------------------------------------------------------------------

def _scalar(value: Any) -> Any:
    """GraphML holds scalars only: lists/arrays/dicts → JSON strings, None → ''."""
    if value is None:
        return ""
    if isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, np.generic):
        return value.item()
    return json.dumps(value, default=lambda o: o.tolist() if isinstance(o, np.ndarray) else str(o))


def to_networkx(graph: SceneGraph) -> Any:
    """A networkx graph: nodes ``object:<id>``, ``place:<id>``, ``region:<id>``, ``agent:<k>``."""
    import networkx as nx

    data = graph.to_dict(with_features=False)
    g = nx.Graph(format="daaam.scene_graph.graphml", schema_version=data["schema_version"],
                 time_origin_ns=str(data["time_origin_ns"]), up_world=_scalar(data["up_world"]))
    def attrs(item: dict[str, Any]) -> dict[str, Any]:
        # the scene-graph id becomes `sg_id`: an attribute named `id` clashes with GraphML's node id in igraph
        return {("sg_id" if k == "id" else k): _scalar(v) for k, v in item.items()}

    for o in data["objects"]:
        g.add_node(f"object:{o['id']}", layer="object", **attrs(o))
    for p in data["places"]:
        g.add_node(f"place:{p['id']}", layer="place", **attrs(p))
    for r in data["regions"]:
        g.add_node(f"region:{r['id']}", layer="region", **attrs(r))
        for pid in r["place_ids"]:
            g.add_edge(f"region:{r['id']}", f"place:{pid}", kind="region_place")
        for oid in r["object_ids"]:
            g.add_edge(f"region:{r['id']}", f"object:{oid}", kind="region_object")
    for a, b in data["place_edges"]:
        g.add_edge(f"place:{a}", f"place:{b}", kind="traversable")
    for k, a in enumerate(data["agent"]):
        g.add_node(f"agent:{k}", layer="agent", **{key: _scalar(v) for key, v in a.items()})
        if k > 0:
            g.add_edge(f"agent:{k - 1}", f"agent:{k}", kind="trajectory")
    _unify_attribute_types(g)
    return g


def _unify_attribute_types(g: Any) -> None:
    """GraphML declares one type per attribute name: where values disagree (e.g. an int
    region id on one node and none on another), store that attribute as strings everywhere."""
    types: dict[str, set[type]] = {}
    for _, attrs in g.nodes(data=True):
        for key, value in attrs.items():
            types.setdefault(key, set()).add(type(value))
    mixed = {key for key, ts in types.items() if len(ts) > 1}
    for _, attrs in g.nodes(data=True):
        for key in mixed & attrs.keys():
            value = attrs[key]
            attrs[key] = value if isinstance(value, str) else json.dumps(value)


def write_graphml(graph: SceneGraph, path: Path) -> None:
    import networkx as nx

    with atomic_path(path) as tmp:
        nx.write_graphml(to_networkx(graph), tmp)


# -- Spark-DSG --------------------------------------------------------------------------------

def to_spark_dsg(graph: SceneGraph) -> Any:
    """A ``spark_dsg.DynamicSceneGraph``: objects (Khronos attributes), traversability places,
    rooms (regions), agent poses; descriptions and times in node metadata where the
    attribute types have no field for them."""
    import datetime

    import spark_dsg as dsg

    origin = int(graph.time_origin_ns)

    def ns(t_s: float) -> int:
        return origin + int(round(t_s * 1e9))

    g = dsg.DynamicSceneGraph()
    g.add_layer(3, 2, "TRAVERSABILITY")
    for o in graph.objects:
        attrs = dsg.KhronosObjectAttributes()
        attrs.position = np.asarray(o.position_xyz, dtype=np.float64)
        attrs.name = o.class_name or o.description[:120]
        if o.class_name in COCO_CLASSES:
            attrs.semantic_label = COCO_CLASSES.index(o.class_name)
        attrs.bounding_box = dsg.BoundingBox(np.asarray(o.bbox_min_xyz, float), np.asarray(o.bbox_max_xyz, float))
        if o.feature is not None:
            attrs.semantic_feature = np.asarray(o.feature, dtype=np.float64).reshape(-1, 1)
        attrs.metadata.set({
            "description": o.description,
            "class_name": o.class_name, "class_score": o.class_score, "class_votes": dict(o.class_votes),
            "history": [{"description": h.description, "start_s": h.start_s, "end_s": h.end_s} for h in o.history],
            "first_seen_s": o.first_seen_s, "last_seen_s": o.last_seen_s,
            "first_observed_ns": ns(o.first_seen_s), "last_observed_ns": ns(o.last_seen_s),
            "observation_timeline": [[s, e] for s, e in o.observation_timeline],
            "dynamic": o.dynamic,
            "depthless": o.depthless,
            "trajectory": [list(map(float, row)) for row in o.trajectory],
        })
        g.add_node("OBJECTS", dsg.NodeSymbol("O", o.id), attrs)
    for p in graph.places:
        attrs = dsg.TraversabilityNodeAttributes()
        attrs.position = np.asarray(p.position_xyz, dtype=np.float64)
        attrs.first_observed_ns = ns(p.first_seen_s)
        attrs.last_observed_ns = ns(p.last_seen_s)
        attrs.metadata.set({"description": p.description, "size_xy_m": list(p.size_xy_m)})
        g.add_node("TRAVERSABILITY", dsg.NodeSymbol("t", p.id), attrs)
    for a, b in graph.place_edges:
        g.insert_edge(dsg.NodeSymbol("t", a), dsg.NodeSymbol("t", b))
    for r in graph.regions:
        attrs = dsg.RoomNodeAttributes()
        pos = r.position_xyz
        if pos is None:
            pts = [p.position_xyz for p in graph.places if p.id in set(r.place_ids)]
            pos = np.mean(pts, axis=0) if pts else np.zeros(3)
        attrs.position = np.asarray(pos, dtype=np.float64)
        attrs.name = r.name
        attrs.metadata.set({"description": r.description,
                            "visits": [{"enter_s": v.enter_s, "exit_s": v.exit_s} for v in r.visits]})
        g.add_node("ROOMS", dsg.NodeSymbol("R", r.id), attrs)
        for pid in r.place_ids:
            g.insert_edge(dsg.NodeSymbol("R", r.id), dsg.NodeSymbol("t", pid))
        for oid in r.object_ids:
            g.insert_edge(dsg.NodeSymbol("R", r.id), dsg.NodeSymbol("O", oid))
    for k, a in enumerate(graph.agent):
        attrs = dsg.AgentNodeAttributes()
        attrs.position = np.asarray(a.position_xyz, dtype=np.float64)
        attrs.timestamp = datetime.timedelta(microseconds=int(round(a.t_s * 1e6)))
        half = a.yaw / 2  # rotation about up (z for z-up worlds; recorded as metadata otherwise)
        attrs.world_R_body = dsg.Quaternion(float(np.cos(half)), 0.0, 0.0, float(np.sin(half)))
        attrs.metadata.set({"t_s": a.t_s, "yaw_rad": a.yaw})
        attrs.external_key = dsg.NodeSymbol("a", k).value  # spark-dsg leaves it uninitialised: bytes would vary run to run
        g.add_node(2, dsg.NodeSymbol("a", k), attrs, 1)
        if k > 0:
            g.insert_edge(dsg.NodeSymbol("a", k - 1), dsg.NodeSymbol("a", k))
    return g


def write_spark_dsg(graph: SceneGraph, path: Path) -> None:
    g = to_spark_dsg(graph)
    with atomic_path(path) as tmp:
        g.save(str(tmp.with_suffix(".json")))
        tmp.with_suffix(".json").replace(tmp)


WRITERS: dict[str, Callable[..., None]] = {"json": write_json, "graphml": write_graphml,
                                           "spark-dsg": write_spark_dsg, "png": write_png}  # rrd, mcap: see the stage
