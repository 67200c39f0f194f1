"""The five agent tools of the paper's appendix B, as pure functions over a SceneGraph.

Each takes an optional ``at_s``: the graph is first cut to what had been observed by then
(:meth:`SceneGraph.at`), as the authors' evaluation does. Results are plain dicts (the
fields of a ``scene_graph.json`` object, plus ``score`` / ``distance_m``) so that the CLI
prints them and the LLM agent receives them as JSON unchanged.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from daaam_cli.core.classes import query_classes
from daaam_cli.core.scene_graph import ObjectNode, SceneGraph

EmbedFn = Callable[[list[str]], np.ndarray]
CLASS_BONUS = 0.15
"""Added to the cosine of objects whose class the query names (see :meth:`FeatureIndex.search`)."""


def _cut(graph: SceneGraph, at_s: float | None) -> SceneGraph:
    return graph if at_s is None else graph.at(at_s)


def object_record(o: ObjectNode) -> dict[str, Any]:
    """The user-facing fields of an object (as in scene_graph.json, without the feature)."""
    return {
        "id": o.id,
        "description": o.description,
        "class_name": o.class_name,
        "class_score": round(float(o.class_score), 3),
        "class_votes": {k: round(float(v), 3) for k, v in o.class_votes.items()},
        "history": [{"description": h.description, "start_s": round(h.start_s, 2), "end_s": round(h.end_s, 2)}
                    for h in o.history],
        "position_xyz": [round(float(x), 3) for x in o.position_xyz],
        "bbox_min_xyz": [round(float(x), 3) for x in o.bbox_min_xyz],
        "bbox_max_xyz": [round(float(x), 3) for x in o.bbox_max_xyz],
        "first_seen_s": round(o.first_seen_s, 2),
        "last_seen_s": round(o.last_seen_s, 2),
        "observation_timeline": [[round(s, 2), round(e, 2)] for s, e in o.observation_timeline],
        "placements": [{"position_xyz": [round(float(x), 3) for x in p.position_xyz], "start_s": round(p.start_s, 2),
                        "end_s": round(p.end_s, 2),
                        "absent_since_s": None if p.absent_since_s is None else round(p.absent_since_s, 2)}
                       for p in o.placements],
        # the place was seen empty (by the memory's time: `--at` keeps only absences known by then)
        "gone_since_s": (None if not o.placements or o.placements[-1].absent_since_s is None
                         else round(o.placements[-1].absent_since_s, 2)),
        "region_id": o.region_id,
        "dynamic": o.dynamic,
        "depthless": o.depthless,  # placed by triangulation: its size and shape are the boxes' guess
        "trajectory": [[round(float(x), 3) for x in row] for row in o.trajectory[:: max(1, len(o.trajectory) // 20)]],
        "fragment_ids": [int(f) for f in o.fragment_ids],
        "num_observations": int(o.num_observations),
    }


class FeatureIndex:
    """Object features stacked into one L2-normalised float32 matrix for fast cosine search.

    Build it once per graph and reuse it across queries: the temporal filter of a query is a
    mask over ``first_seen_s`` (what :meth:`SceneGraph.at` keeps), not a rebuilt index.
    Objects without a feature, or whose feature has another length than the most common
    one, are left out.
    """

    def __init__(self, objects: list[ObjectNode]):
        dims: dict[int, int] = {}
        for o in objects:
            if o.feature is not None:
                dims[o.feature.shape[0]] = dims.get(o.feature.shape[0], 0) + 1
        self.dim = max(dims, key=lambda d: (dims[d], d)) if dims else 0
        self.objects = [o for o in objects if o.feature is not None and o.feature.shape[0] == self.dim]
        self.first_seen_s = np.array([o.first_seen_s for o in self.objects], dtype=np.float64)
        if self.objects:
            mat = np.empty((len(self.objects), self.dim), np.float32)
            for i, o in enumerate(self.objects):
                mat[i] = o.feature  # type: ignore[assignment]
            norms = np.linalg.norm(mat, axis=1, keepdims=True)
            np.divide(mat, np.maximum(norms, 1e-12), out=mat)
            self.matrix = mat
        else:
            self.matrix = np.zeros((0, self.dim), np.float32)

    def __len__(self) -> int:
        return len(self.objects)

    def scores(self, query_vec: np.ndarray) -> np.ndarray:
        """Cosine similarity of every indexed object to ``query_vec``, shape (N,)."""
        q = np.asarray(query_vec, dtype=np.float32).ravel()
        if q.shape[0] != self.dim:
            # Text-only queries against (text ⊕ image) features: compare on the text part.
            q = np.concatenate([q, np.zeros(max(0, self.dim - q.shape[0]), np.float32)])[: self.dim]
        q = q / max(float(np.linalg.norm(q)), 1e-12)
        return self.matrix @ q

    def search(self, query_vec: np.ndarray, top_k: int, at_s: float | None = None,
               query_text: str | None = None) -> list[tuple[ObjectNode, float]]:
        """The ``top_k`` most similar objects, best first; with ``at_s`` only those first seen by then.

        With ``query_text``, objects whose ``class_name`` the text names (by name or a synonym:
        "a mug" names cups) score :data:`CLASS_BONUS` higher: the detector's class is stronger
        evidence of what a thing is than the wording of its description.
        """
        if not self.objects or top_k <= 0:
            return []
        scores = self.scores(query_vec)
        if query_text:
            named = query_classes(query_text, {o.class_name for o in self.objects if o.class_name})
            if named:
                scores = scores + CLASS_BONUS * np.array([o.class_name in named for o in self.objects], np.float32)
        if at_s is not None:
            keep = np.flatnonzero(self.first_seen_s <= at_s)
            if keep.size == 0:
                return []
            sub = scores[keep]
        else:
            keep, sub = None, scores
        k = min(top_k, sub.shape[0])
        top = np.argpartition(-sub, k - 1)[:k] if k < sub.shape[0] else np.arange(sub.shape[0])
        top = top[np.argsort(-sub[top], kind="stable")]
        rows = top if keep is None else keep[top]
        return [(self.objects[i], float(scores[i])) for i in rows]


def _cut_objects(objects: list[ObjectNode], at_s: float | None) -> list[ObjectNode]:
    """The objects as :meth:`SceneGraph.at` would show them at ``at_s`` (order kept)."""
    if at_s is None:
        return objects
    return SceneGraph(objects=objects).at(at_s).objects


def semantic_search(graph: SceneGraph, query: str, embed: EmbedFn, top_k: int = 10,
                    at_s: float | None = None, index: FeatureIndex | None = None) -> list[dict[str, Any]]:
    """The ``top_k`` objects most similar to ``query`` (cosine of description features).

    ``index``: a :class:`FeatureIndex` of ``graph.objects`` to reuse across queries; with
    ``at_s`` it is masked to the objects first seen by then and the hits are cut as
    :meth:`SceneGraph.at` cuts them.
    """
    if index is None:
        index = FeatureIndex(graph.objects)
    if not len(index):
        return []
    q = embed([query])[0]
    hits = index.search(q, top_k, at_s=at_s, query_text=query)
    cut = _cut_objects([o for o, _ in hits], at_s)
    return [{**object_record(o), "score": round(s, 4)} for o, (_, s) in zip(cut, hits, strict=True)]


def fragments_in_radius(graph: SceneGraph, position_xyz: list[float] | np.ndarray, radius_m: float = 2.0,
                        at_s: float | None = None) -> list[dict[str, Any]]:
    """Objects whose position lies within ``radius_m`` of ``position_xyz`` (nearest first)."""
    from daaam_cli.errors import InputError

    p = np.asarray(position_xyz, dtype=np.float64).ravel()
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise InputError(f"position must be three finite numbers [x, y, z], found {list(np.atleast_1d(p))}")
    if not radius_m > 0:
        raise InputError(f"radius must be positive, found {radius_m}")
    g = _cut(graph, at_s)
    if not g.objects:
        return []
    positions = np.array([np.asarray(o.position_xyz, dtype=np.float64) for o in g.objects])
    dist = np.linalg.norm(positions - p, axis=1)
    order = np.flatnonzero(dist <= radius_m)
    order = order[np.argsort(dist[order], kind="stable")]
    return [{**object_record(g.objects[i]), "distance_m": round(float(dist[i]), 3)} for i in order]


def region_information(graph: SceneGraph, at_s: float | None = None) -> list[dict[str, Any]]:
    """Summaries of all regions with their entry/exit positions and times."""
    g = _cut(graph, at_s)
    return [{
        "id": r.id,
        "name": r.name,
        "description": r.description,
        "num_places": len(r.place_ids),
        "num_objects": len(r.object_ids),
        "position_xyz": None if r.position_xyz is None else [round(float(x), 3) for x in r.position_xyz],
        "visits": [{"enter_s": round(v.enter_s, 2), "exit_s": round(v.exit_s, 2),
                    "entry_xyz": [round(float(x), 3) for x in v.entry_xyz],
                    "exit_xyz": [round(float(x), 3) for x in v.exit_xyz]} for v in r.visits],
        "time_spent_s": round(sum(v.exit_s - v.enter_s for v in r.visits), 2),
    } for r in g.regions]


def objects_in_region(graph: SceneGraph, region_id: int, query: str, embed: EmbedFn, top_k: int = 10,
                      at_s: float | None = None) -> list[dict[str, Any]]:
    """``semantic_search`` restricted to the objects of one region."""
    from daaam_cli.errors import InputError

    g = _cut(graph, at_s)
    try:
        region = g.region(region_id)
    except KeyError:
        known = ", ".join(str(r.id) for r in g.regions) or "none"
        raise InputError(f"region {region_id} does not exist; known regions: {known}") from None
    members = [o for o in g.objects if o.id in set(region.object_ids)]
    q = embed([query])[0]
    return [{**object_record(o), "score": round(s, 4)}
            for o, s in FeatureIndex(members).search(q, top_k, query_text=query)]


def agent_trajectory(graph: SceneGraph, start_s: float, end_s: float, num_poses: int = 10,
                     at_s: float | None = None) -> list[dict[str, Any]]:
    """``num_poses`` equally spaced agent poses (position + heading) between two times."""
    from daaam_cli.errors import InputError

    if num_poses < 1:
        raise InputError(f"num_poses must be at least 1, found {num_poses}")
    g = _cut(graph, at_s)
    if not g.agent:
        return []
    t = np.array([a.t_s for a in g.agent])
    end_s = min(end_s, float(t[-1]))
    start_s = max(start_s, float(t[0]))
    if end_s < start_s:
        return []
    out = []
    for q in np.linspace(start_s, end_s, num_poses):
        k = int(np.argmin(np.abs(t - q)))
        a = g.agent[k]
        out.append({"t_s": round(float(a.t_s), 2), "position_xyz": [round(float(x), 3) for x in a.position_xyz],
                    "heading_deg": round(float(np.degrees(a.yaw)), 1)})
    return out
