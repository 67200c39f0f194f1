"""Wiring of the cluster stage: reconciled objects + places → regions → the scene graph.

Writes ``cluster/scene_graph.json`` (the complete graph, with features, that the query
tools read) and ``cluster/summary.json``.
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path
from typing import Any

import numpy as np

from daaam_cli.artifacts import layout
from daaam_cli.artifacts.atomic import write_json_atomic
from daaam_cli.artifacts.parquet_io import read_header, read_table
from daaam_cli.artifacts.run_dir import RunDir, StageOutcome, fingerprint_of
from daaam_cli.artifacts.scene_graph_io import save_scene_graph
from daaam_cli.core.config_fields import config_hash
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

log = logging.getLogger(__name__)


def heading_yaw(T_world_cam: np.ndarray, up_world: np.ndarray) -> float:
    """Heading of the camera's forward axis about ``up_world`` (0 along the first horizontal axis)."""
    from daaam_cli.core.geometry import horizontal_basis

    basis = horizontal_basis(up_world)
    fwd = T_world_cam[:3, 2]
    return float(np.arctan2(fwd @ basis[1], fwd @ basis[0]))


def absorb_small_regions(mapping: dict[int, int], edges: list[tuple[int, int]], area_m2: dict[int, float],
                         min_area_m2: float, position_xyz: dict[int, np.ndarray] | None = None,
                         max_jump_m: float = 2.0,
                         weights: dict[tuple[int, int], float] | None = None) -> dict[int, int]:
    """Regions smaller than ``min_area_m2`` join the neighbour they are most strongly tied to
    (smallest first): the largest sum of edge ``weights`` (keyed by sorted place pairs; 1 per
    edge without them), so a small room joins the neighbour whose floor looks like its own rather
    than the one it happens to share a door with; one with no edges to another region joins the
    region of the nearest place within ``max_jump_m``. Ids are then renumbered in order of their
    smallest place id."""
    from collections import Counter

    mapping = dict(mapping)
    while True:
        sizes: dict[int, float] = {}
        for p, r in mapping.items():
            sizes[r] = sizes.get(r, 0.0) + area_m2.get(p, 0.0)
        merged = False
        for r in sorted((r for r in sizes if sizes[r] < min_area_m2), key=lambda r: sizes[r]):
            neighbours: Counter[int] = Counter()
            for a, b in edges:
                if a in mapping and b in mapping and (mapping[a] == r) != (mapping[b] == r):
                    other = mapping[b] if mapping[a] == r else mapping[a]
                    neighbours[other] += 1.0 if weights is None else weights.get((min(a, b), max(a, b)), 1.0)
            # strongest tie; equal ties go to the lower region id (deterministic)
            target = min(neighbours, key=lambda q: (-neighbours[q], q)) if neighbours else None
            if target is None and position_xyz:
                own = [p for p, reg in mapping.items() if reg == r]
                others = [p for p, reg in mapping.items() if reg != r]
                if others:
                    d, q = min((float(np.linalg.norm(position_xyz[a] - position_xyz[b])), b) for a in own for b in others)
                    target = mapping[q] if d <= max_jump_m else None
            if target is not None:
                mapping = {p: (target if reg == r else reg) for p, reg in mapping.items()}
                merged = True
                break
        if not merged:
            break
    order = sorted(set(mapping.values()), key=lambda r: min(p for p, reg in mapping.items() if reg == r))
    ids = {r: k for k, r in enumerate(order)}
    return {p: ids[r] for p, r in mapping.items()}


def summarise_region(descriptions: list[str], cfg: Any) -> tuple[str, str]:
    """(name, summary) of a region: by the configured LLM, else deterministically."""
    from daaam_cli.cluster.regions import deterministic_summary

    summary = deterministic_summary(descriptions)
    name = ""
    if cfg.cluster.use_llm and descriptions:
        try:
            from daaam_cli.query.agent import ChatClient, resolve_endpoint

            settings = resolve_endpoint(cfg.query)
        except Exception:  # no endpoint configured: deterministic summary
            settings = None
        if settings is not None:
            prompt = ("These objects were observed in one region of an indoor environment:\n- "
                      + "\n- ".join(descriptions)
                      + '\nAnswer with JSON {"name": short room name, "summary": one or two sentences}.')
            reply = ChatClient(settings).complete([{"role": "user", "content": prompt}])
            text = reply["choices"][0]["message"].get("content") or ""
            try:
                data = json.loads(text[text.index("{"): text.rindex("}") + 1])
                name, summary = str(data.get("name", "")), str(data.get("summary", summary))
            except ValueError:
                summary = text.strip() or summary
    return name, summary


def run_cluster(run_path: Path, cfg: Any, force: bool = False) -> StageOutcome:
    from daaam_cli.artifacts import map_tables as mt
    from daaam_cli.cluster.regions import (
        edge_weights,
        farthest_point_sampling,
        nearest_index,
        place_regions,
        region_visits,
        trajectory_edges,
    )
    from daaam_cli.describe import stage as ds

    run = RunDir(run_path)
    rec = run.require_stage("optimize")
    section_hash = config_hash(cfg.cluster)
    fingerprint = fingerprint_of("cluster", section_hash, rec.get("fingerprint"))
    cc = cfg.cluster

    def body() -> dict[str, Any]:
        t0 = time.perf_counter()
        data = json.loads((run / layout.OPTIMIZE_OBJECTS).read_text())
        origin = int(data["time_origin_ns"])
        places = read_table(run / layout.MAP_PLACES, mt.PLACES_FORMAT, mt.MAJOR)
        edges_t = read_table(run / layout.MAP_PLACE_EDGES, mt.EDGES_FORMAT, mt.MAJOR)
        up = np.asarray(read_header(run / layout.MAP_PLACES).extra.get("up_world") or [0, 0, 1], dtype=np.float64)
        pdesc = read_table(run / layout.DESCRIBE_PLACES, ds.PLACE_DESC_FORMAT, ds.MAJOR)
        place_ids = [int(p) for p in places.column("place_id").to_pylist()]
        floor_xyz = np.asarray(places.column("floor_xyz").to_pylist(), dtype=np.float64).reshape(-1, 3)
        size_m = places.column("size_m").to_pylist()
        first_ns = places.column("first_seen_ns").to_pylist()
        last_ns = places.column("last_seen_ns").to_pylist()
        ptext = dict(zip(pdesc.column("place_id").to_pylist(), pdesc.column("text").to_pylist(), strict=True))
        pfeat = dict(zip(pdesc.column("place_id").to_pylist(), pdesc.column("feature").to_pylist(), strict=True))
        edges = list(zip(edges_t.column("place_a").to_pylist(), edges_t.column("place_b").to_pylist(), strict=True))
        agent_t = np.asarray([a["t_s"] for a in data["agent"]], dtype=np.float64)
        agent_T = np.asarray([a["T_world_cam"] for a in data["agent"]], dtype=np.float64).reshape(-1, 4, 4)
        agent_xyz = agent_T[:, :3, 3]
        known = {(min(a, b), max(a, b)) for a, b in edges}
        traversed = [e for e in trajectory_edges(agent_xyz, place_ids, floor_xyz, up, cc.trajectory_edge_max_m)
                     if e not in known] if cc.trajectory_edges else []
        edges = edges + traversed
        feats = np.asarray([pfeat.get(p) or [] for p in place_ids], dtype=np.float64) if place_ids else None
        if feats is not None and (feats.ndim != 2 or feats.shape[1] == 0):
            feats = None
        mapping, modularity = place_regions(place_ids, floor_xyz, feats, edges, cc.resolution, cc.min_edge_weight,
                                            cfg.runtime.seed, cc.method, cc.weight_temperature)
        area = {pid: float(np.prod(size_m[k])) for k, pid in enumerate(place_ids)}
        weights = edge_weights(place_ids, feats, edges, cc.min_edge_weight, cc.weight_temperature)
        mapping = absorb_small_regions(mapping, edges, area, cc.min_region_area_m2,
                                       {pid: floor_xyz[k] for k, pid in enumerate(place_ids)}, weights=weights)

        agent = [AgentPose(float(t), T[:3, 3].copy(), heading_yaw(T, up)) for t, T in zip(agent_t, agent_T,
                                                                                        strict=True)]

        objects = []
        obj_xyz = np.asarray([o["position_xyz"] for o in data["objects"]], dtype=np.float64).reshape(-1, 3)
        place_region = np.asarray([mapping[p] for p in place_ids]) if place_ids else np.zeros(0, int)
        nearest = nearest_index(obj_xyz, floor_xyz, up) if place_ids else np.full(len(obj_xyz), -1)
        for o, near in zip(data["objects"], nearest, strict=True):
            history = [DescriptionEntry(h["description"], h["start_s"], h["end_s"]) for h in o["history"]]
            pos = np.asarray(o["position_xyz"])
            objects.append(ObjectNode(
                id=int(o["id"]),
                description=o.get("description") or (history[-1].description if history else "an object"),
                position_xyz=pos, bbox_min_xyz=np.asarray(o["bbox_min_xyz"]),
                bbox_max_xyz=np.asarray(o["bbox_max_xyz"]), first_seen_s=float(o["first_seen_s"]),
                last_seen_s=float(o["last_seen_s"]),
                observation_timeline=[(float(s), float(e)) for s, e in o["observation_timeline"]],
                history=history,
                placements=[] if o["dynamic"] else [Placement(pos, float(o["first_seen_s"]), float(o["last_seen_s"]),
                                                              o.get("absent_since_s"))],
                region_id=int(place_region[near]) if near >= 0 else None, dynamic=bool(o["dynamic"]),
                trajectory=[tuple(r) for r in o["trajectory"]],
                feature=None if o["feature"] is None else np.asarray(o["feature"]),
                fragment_ids=list(o["fragment_ids"]), num_observations=int(o["num_observations"]),
                class_name=o.get("class_name"), class_score=float(o.get("class_score") or 0.0),
                class_votes=dict(o.get("class_votes") or {}), depthless=bool(o.get("depthless", False))))
        place_nodes = [PlaceNode(
            id=pid, position_xyz=floor_xyz[k], description=ptext.get(pid, ""), region_id=mapping.get(pid),
            size_xy_m=tuple(size_m[k]), first_seen_s=max(0.0, (first_ns[k] - origin) / 1e9) if first_ns[k] >= 0
            else 0.0, last_seen_s=max(0.0, (last_ns[k] - origin) / 1e9) if last_ns[k] >= 0 else 0.0,
            feature=None if not pfeat.get(pid) else np.asarray(pfeat[pid])) for k, pid in enumerate(place_ids)]

        visits = region_visits(agent_t, agent_xyz, floor_xyz, place_region, up, cc.visit_min_duration_s) \
            if place_ids else {}
        regions = []
        for rid in sorted(set(mapping.values())):
            members = [o for o in objects if o.region_id == rid]
            with_feat = [o for o in members if o.feature is not None]
            sample = [with_feat[i] for i in farthest_point_sampling(np.stack([o.feature for o in with_feat]),
                                                                    cc.summary_max_objects)] if with_feat else []
            name, summary = summarise_region([o.description for o in sample], cfg)
            pids = [p for p in place_ids if mapping[p] == rid]
            centre = floor_xyz[[place_ids.index(p) for p in pids]].mean(axis=0)
            regions.append(RegionNode(
                id=rid, name=name or f"region {rid}", description=summary, place_ids=pids,
                object_ids=[o.id for o in members],
                visits=[RegionVisit(float(agent_t[s]), float(agent_t[e]), agent_xyz[s], agent_xyz[e])
                        for s, e in visits.get(rid, [])],
                position_xyz=centre,
                feature=np.mean([o.feature for o in sample], axis=0) if sample else None))
        graph = SceneGraph(objects, place_nodes, [(int(a), int(b)) for a, b in edges], regions, agent, origin, up,
                           data.get("feature_models", {}), {"source_run": str(run.path)})
        save_scene_graph(graph, run / layout.SCENE_GRAPH)
        summary = {"objects": len(objects), "places": len(place_nodes), "place_edges": len(edges),
                   "trajectory_edges": len(traversed),
                   "regions": len(regions), "modularity": round(modularity, 4),
                   "visits": sum(len(r.visits) for r in regions),
                   "seconds": round(time.perf_counter() - t0, 3)}
        write_json_atomic(run / layout.CLUSTER_SUMMARY, summary)
        return summary

    return run.run_stage("cluster", fingerprint, [layout.SCENE_GRAPH, layout.CLUSTER_SUMMARY], body, force=force)
