"""Reconciliation: merge fragments of the same physical object (paper §3E), pure algorithm.

Two fragments are merged when

* they were never visible in the same frame (co-visible fragments are distinct objects —
  this is what keeps two chairs side by side apart),
* their geometry overlaps relative to their size: centroid distance ≤
  ``overlap_factor × max(extent)`` (with a floor ``min_merge_distance_m``) or 3D box IoU ≥
  ``min_box_iou``, and their sizes agree within ``max_size_ratio``,
* their features agree: cosine ≥ ``min_cosine`` (DESIGN: 0.5–0.6).

Merging is agglomerative, best pair first, and the cannot-link constraint is checked on
whole groups, so a chain of pairwise merges never joins two co-visible fragments. A
merged object keeps every fragment's description with its time interval (the history),
the union of the observation timelines, and the trajectory of dynamic fragments.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass, field

import numpy as np

from daaam_cli.configuration import doc


@dataclass
class FragmentRecord:
    """What reconciliation needs to know of one described fragment."""

    fragment_id: int
    centroid_xyz: np.ndarray
    bbox_min_xyz: np.ndarray
    bbox_max_xyz: np.ndarray
    frames: np.ndarray  # frame indices where visible (sorted int array)
    feature: np.ndarray | None
    descriptions: list[tuple[str, float, float]] = field(default_factory=list)  # (text, start_s, end_s)
    timeline: list[tuple[float, float]] = field(default_factory=list)
    first_seen_s: float = 0.0
    last_seen_s: float = 0.0
    num_observations: int = 0
    dynamic: bool = False
    trajectory: list[tuple[float, float, float, float]] = field(default_factory=list)


@dataclass
class ReconcileParams:
    """Thresholds of the merge test (see the module docstring)."""

    min_cosine: float = field(default=0.55, metadata=doc("Minimum feature cosine to merge."))
    overlap_factor: float = field(default=0.5, metadata=doc(
        "Merge when centroids are closer than this × the larger extent..."))
    min_merge_distance_m: float = field(default=0.25, metadata=doc("... or closer than this, metres ..."))
    min_box_iou: float = field(default=0.25, metadata=doc("... or their 3D boxes overlap at least this IoU."))
    max_size_ratio: float = field(default=2.5, metadata=doc("Sizes must agree within this ratio."))


@dataclass
class MergedObject:
    fragment_ids: list[int]
    centroid_xyz: np.ndarray
    bbox_min_xyz: np.ndarray
    bbox_max_xyz: np.ndarray
    feature: np.ndarray | None
    history: list[tuple[str, float, float]]
    timeline: list[tuple[float, float]]
    first_seen_s: float
    last_seen_s: float
    num_observations: int
    dynamic: bool
    trajectory: list[tuple[float, float, float, float]]


def box_iou_3d(amin: np.ndarray, amax: np.ndarray, bmin: np.ndarray, bmax: np.ndarray) -> float:
    inter = np.clip(np.minimum(amax, bmax) - np.maximum(amin, bmin), 0, None).prod()
    va = np.clip(amax - amin, 0, None).prod()
    vb = np.clip(bmax - bmin, 0, None).prod()
    union = va + vb - inter
    return float(inter / union) if union > 0 else 0.0


def merge_intervals(intervals: list[tuple[float, float]], gap_s: float = 0.0) -> list[tuple[float, float]]:
    out: list[list[float]] = []
    for s, e in sorted(intervals):
        if out and s <= out[-1][1] + gap_s:
            out[-1][1] = max(out[-1][1], e)
        else:
            out.append([s, e])
    return [(s, e) for s, e in out]


def _compatible(a: FragmentRecord, b: FragmentRecord, p: ReconcileParams) -> float | None:
    """Merge score of a pair (higher is better), or None when they must not merge."""
    if a.dynamic or b.dynamic:
        return None
    if a.feature is None or b.feature is None:
        return None
    cos = float(a.feature @ b.feature / max(np.linalg.norm(a.feature) * np.linalg.norm(b.feature), 1e-12))
    if cos < p.min_cosine:
        return None
    ea = np.maximum(a.bbox_max_xyz - a.bbox_min_xyz, 1e-3)
    eb = np.maximum(b.bbox_max_xyz - b.bbox_min_xyz, 1e-3)
    ratio = max(ea.max() / eb.max(), eb.max() / ea.max())
    if ratio > p.max_size_ratio:
        return None
    dist = float(np.linalg.norm(a.centroid_xyz - b.centroid_xyz))
    reach = max(p.min_merge_distance_m, p.overlap_factor * max(ea.max(), eb.max()))
    iou = box_iou_3d(a.bbox_min_xyz, a.bbox_max_xyz, b.bbox_min_xyz, b.bbox_max_xyz)
    if dist > reach and iou < p.min_box_iou:
        return None
    return cos + iou - dist / reach * 0.1


def reconcile(fragments: list[FragmentRecord], params: ReconcileParams | None = None) -> list[MergedObject]:
    """Group fragments into objects (see the module docstring)."""
    from scipy.spatial import cKDTree

    p = params or ReconcileParams()
    n = len(fragments)
    if n == 0:
        return []
    centroids = np.stack([f.centroid_xyz for f in fragments])
    extents = np.stack([np.maximum(f.bbox_max_xyz - f.bbox_min_xyz, 1e-3).max() for f in fragments])
    radius = max(p.min_merge_distance_m, p.overlap_factor * float(extents.max())) + float(extents.max())
    tree = cKDTree(centroids)
    heap: list[tuple[float, int, int]] = []
    for i, j in sorted(tree.query_pairs(radius)):
        score = _compatible(fragments[i], fragments[j], p)
        if score is not None and not np.intersect1d(fragments[i].frames, fragments[j].frames).size:
            heapq.heappush(heap, (-score, i, j))
    parent = list(range(n))
    members: dict[int, list[int]] = {i: [i] for i in range(n)}
    frames: dict[int, np.ndarray] = {i: np.asarray(f.frames) for i, f in enumerate(fragments)}

    def find(x: int) -> int:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    while heap:
        _, i, j = heapq.heappop(heap)
        ri, rj = find(i), find(j)
        if ri == rj:
            continue
        if np.intersect1d(frames[ri], frames[rj]).size:  # group-level cannot-link
            continue
        parent[rj] = ri
        members[ri].extend(members.pop(rj))
        frames[ri] = np.union1d(frames[ri], frames.pop(rj))

    objects = []
    for root in sorted(members, key=lambda r: min(fragments[k].first_seen_s for k in members[r])):
        group = [fragments[k] for k in sorted(members[root], key=lambda k: fragments[k].first_seen_s)]
        weights = np.array([max(g.num_observations, 1) for g in group], dtype=np.float64)
        centroid = (np.stack([g.centroid_xyz for g in group]) * weights[:, None]).sum(0) / weights.sum()
        feats = [g.feature for g in group if g.feature is not None]
        feature = None
        if feats:
            feature = (np.stack(feats) * weights[: len(feats), None]).sum(0)
            feature = feature / max(np.linalg.norm(feature), 1e-12)
        history = sorted((d for g in group for d in g.descriptions), key=lambda d: (d[1], d[2]))
        objects.append(MergedObject(
            fragment_ids=[g.fragment_id for g in group],
            centroid_xyz=centroid,
            bbox_min_xyz=np.min([g.bbox_min_xyz for g in group], axis=0),
            bbox_max_xyz=np.max([g.bbox_max_xyz for g in group], axis=0),
            feature=feature,
            history=history,
            timeline=merge_intervals([iv for g in group for iv in g.timeline]),
            first_seen_s=min(g.first_seen_s for g in group),
            last_seen_s=max(g.last_seen_s for g in group),
            num_observations=int(sum(g.num_observations for g in group)),
            dynamic=any(g.dynamic for g in group),
            trajectory=sorted(row for g in group for row in g.trajectory),
        ))
    return objects
