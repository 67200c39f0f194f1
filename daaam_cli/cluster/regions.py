"""Regions from the places graph (paper §3E), pure algorithms.

* Edge weights are place-feature similarities (1 − cosine distance, clipped to a small
  positive floor so topology still counts between dissimilar places); regions are the
  communities of the weighted places graph maximising modularity (networkx Louvain with
  a fixed seed, or greedy modularity).
* Objects join the region of their nearest place.
* Region visits are the maximal intervals during which the agent's nearest place lies in
  the region.
* Summaries: farthest-point sampling over object features, starting from the feature
  nearest the region mean, of up to 20 objects.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np


@dataclass
class RegionAssignment:
    place_region: dict[int, int]  # place id → region id
    object_region: dict[int, int]  # object id → region id
    modularity: float


def _unit(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, 1e-12)


def edge_weights(place_ids: list[int], place_features: np.ndarray | None, edges: list[tuple[int, int]],
                 min_weight: float = 0.05, temperature: float = 0.05) -> dict[tuple[int, int], float]:
    """Similarity weight of each places-graph edge between known places:
    ``w = max(min_weight, exp(-(1 - cos) / temperature))`` of the two places' features (1 without
    features). Sentence embeddings of related phrases rarely have cosine below 0.7, so the plain
    similarity separates little; this is 1 for identical descriptions and falls off quickly."""
    index = {pid: k for k, pid in enumerate(place_ids)}
    feats = None if place_features is None or len(place_features) == 0 else _unit(place_features)
    out: dict[tuple[int, int], float] = {}
    for a, b in edges:
        if a not in index or b not in index or a == b:
            continue
        w = 1.0
        if feats is not None:
            dist = 1.0 - float(feats[index[a]] @ feats[index[b]])
            w = float(np.clip(np.exp(-dist / max(temperature, 1e-6)), min_weight, 1.0))
        out[(min(a, b), max(a, b))] = w
    return out


def place_regions(place_ids: list[int], place_xyz: np.ndarray, place_features: np.ndarray | None,
                  edges: list[tuple[int, int]], resolution: float = 1.0, min_weight: float = 0.05,
                  seed: int = 0, method: str = "louvain", temperature: float = 0.05) -> tuple[dict[int, int], float]:
    """Cluster the places graph (edges weighted by :func:`edge_weights`); returns place id →
    region id (0..R-1) and the modularity."""
    import networkx as nx

    graph = nx.Graph()
    graph.add_nodes_from(place_ids)
    for (a, b), w in edge_weights(place_ids, place_features, edges, min_weight, temperature).items():
        graph.add_edge(a, b, weight=w)
    if graph.number_of_nodes() == 0:
        return {}, 0.0
    if graph.number_of_edges() == 0:
        communities = [{n} for n in graph.nodes]
    elif method == "greedy":
        communities = nx.community.greedy_modularity_communities(graph, weight="weight", resolution=resolution)
    else:
        communities = nx.community.louvain_communities(graph, weight="weight", resolution=resolution, seed=seed)
    # Stable region ids: order communities by their smallest place id.
    communities = sorted((sorted(c) for c in communities), key=lambda c: c[0])
    mapping = {pid: rid for rid, c in enumerate(communities) for pid in c}
    modularity = nx.community.modularity(graph, [set(c) for c in communities], weight="weight") \
        if graph.number_of_edges() else 0.0
    return mapping, float(modularity)


def nearest_index(points_xyz: np.ndarray, targets_xyz: np.ndarray, up_world: np.ndarray | None = None) -> np.ndarray:
    """Index of the nearest target for each point (horizontal distance when ``up_world`` is given)."""
    from scipy.spatial import cKDTree

    pts = np.asarray(points_xyz, dtype=np.float64).reshape(-1, 3)
    tgt = np.asarray(targets_xyz, dtype=np.float64).reshape(-1, 3)
    if len(tgt) == 0:
        return np.full(len(pts), -1)
    if up_world is not None:
        up = _unit(np.asarray(up_world))
        pts = pts - np.outer(pts @ up, up)
        tgt = tgt - np.outer(tgt @ up, up)
    return cKDTree(tgt).query(pts)[1]


def trajectory_edges(agent_xyz: np.ndarray, place_ids: list[int], place_xyz: np.ndarray,
                     up_world: np.ndarray | None = None, max_length_m: float = 3.0) -> list[tuple[int, int]]:
    """Place pairs the agent moved between directly: consecutive samples whose nearest places
    differ (and lie at most ``max_length_m`` apart). The trajectory proves they are connected
    even where the traversability field missed the floor between them (doors, unseen floor)."""
    if len(place_ids) < 2 or len(agent_xyz) < 2:
        return []
    near = nearest_index(agent_xyz, place_xyz, up_world)
    edges = set()
    for a, b in zip(near[:-1], near[1:], strict=True):
        if a != b and np.linalg.norm(place_xyz[a] - place_xyz[b]) <= max_length_m:
            edges.add((min(place_ids[a], place_ids[b]), max(place_ids[a], place_ids[b])))
    return sorted(edges)


def region_visits(agent_t_s: np.ndarray, agent_xyz: np.ndarray, place_xyz: np.ndarray, place_region: np.ndarray,
                  up_world: np.ndarray | None = None, min_duration_s: float = 0.0) -> dict[int, list[tuple[int, int]]]:
    """Per region, the (first, last) agent-sample indices of each visit.

    Short flickers (< ``min_duration_s``) at a boundary are merged into the surrounding
    visit so a robot driving along a border does not produce dozens of visits.
    """
    t = np.asarray(agent_t_s, dtype=np.float64)
    if len(t) == 0 or len(place_xyz) == 0:
        return {}
    labels = np.asarray(place_region)[nearest_index(agent_xyz, place_xyz, up_world)]
    runs: list[list[int]] = []  # [region, start, end]
    for k, lab in enumerate(labels):
        if runs and runs[-1][0] == lab:
            runs[-1][2] = k
        else:
            runs.append([int(lab), k, k])
    if min_duration_s > 0 and len(runs) > 2:
        merged: list[list[int]] = []
        for run in runs:
            short = t[run[2]] - t[run[1]] < min_duration_s
            if merged and short:
                merged[-1][2] = run[2]
            elif merged and merged[-1][0] == run[0]:
                merged[-1][2] = run[2]
            else:
                merged.append(list(run))
        runs = merged
    visits: dict[int, list[tuple[int, int]]] = {}
    for lab, s, e in runs:
        visits.setdefault(lab, []).append((s, e))
    return visits


def farthest_point_sampling(features: np.ndarray, k: int = 20) -> list[int]:
    """Indices of up to ``k`` diverse features: start nearest the mean, then farthest first (cosine)."""
    f = _unit(np.asarray(features, dtype=np.float64))
    n = len(f)
    if n == 0:
        return []
    mean = _unit(f.mean(axis=0))
    chosen = [int(np.argmax(f @ mean))]
    dist = 1.0 - f @ f[chosen[0]]
    while len(chosen) < min(k, n):
        nxt = int(np.argmax(dist))
        if dist[nxt] <= 1e-9:
            break
        chosen.append(nxt)
        dist = np.minimum(dist, 1.0 - f @ f[nxt])
    return chosen


_STOP = {"a", "an", "the", "of", "on", "in", "near", "with", "and", "about", "m", "tall", "wide", "object",
         "standing", "floor", "next", "to", "is", "at", "above", "below", "it", "its", "this", "that"}


def deterministic_summary(descriptions: list[str], max_items: int = 8) -> str:
    """A summary with no LLM: the sampled descriptions, most frequent content words first."""
    if not descriptions:
        return "An area with no objects observed."
    words = Counter(w for d in descriptions for w in
                    "".join(c.lower() if c.isalpha() or c.isspace() else " " for c in d).split()
                    if w not in _STOP and len(w) > 2)
    top = ", ".join(w for w, _ in words.most_common(6))
    items = "; ".join(descriptions[:max_items])
    more = f" and {len(descriptions) - max_items} more" if len(descriptions) > max_items else ""
    return f"An area with {len(descriptions)} sampled objects (mostly: {top}). Objects: {items}{more}."
