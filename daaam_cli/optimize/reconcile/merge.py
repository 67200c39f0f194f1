"""The agglomerative merge, best pair first under the group-level cannot-link, after the
relations of :mod:`.relations`; and the merged objects it gives."""

from __future__ import annotations

import heapq
from collections.abc import Iterator

import numpy as np

from daaam_cli.core.classes import ClassVoteParams, add_weights, classes_conflict
from daaam_cli.optimize.reconcile.points import (
    PointSets,
    box_iou_3d,
    feature_cosine,
    merge_intervals,
    mid_height,
    surface_size,
)
from daaam_cli.optimize.reconcile.records import FragmentRecord, MergedObject, ReconcileParams, class_name_of
from daaam_cli.optimize.reconcile.relations import (
    coplanar_parents,
    join_same_class_overlaps,
    part_of_parents,
    support_parents,
    surface_twins,
)


def merge_candidates(fragments: list[FragmentRecord], p: ReconcileParams) -> Iterator[tuple[int, int]]:
    """Pairs (i < j, in order) that may pass :func:`compatible`'s geometric test: static, with
    features, sizes within ``max_size_ratio``, centroids within reach or boxes overlapping by
    ``min_box_iou``; everything else it would refuse. Row by row, so memory stays linear in the
    number of fragments; the exact test is left to ``compatible`` (the bounds here are a hair
    looser, never tighter)."""
    n = len(fragments)
    if n < 2:
        return
    centroids = np.stack([f.centroid_xyz for f in fragments])
    lo = np.stack([f.bbox_min_xyz for f in fragments])
    hi = np.stack([f.bbox_max_xyz for f in fragments])
    ext = np.maximum(hi - lo, 1e-3)
    side = ext.max(axis=1)
    volume = np.clip(hi - lo, 0, None).prod(axis=1)
    ok = np.array([not f.dynamic and f.feature is not None for f in fragments])
    # the pairs a KD-tree's query_pairs found before (a radius set by the largest fragment)
    radius = max(p.min_merge_distance_m, p.overlap_factor * float(side.max())) + float(side.max())
    slack = 1.0 + 1e-9
    for i in np.flatnonzero(ok[:-1]):
        rest = slice(i + 1, n)
        dist = np.linalg.norm(centroids[rest] - centroids[i], axis=1)
        larger = np.maximum(side[rest], side[i])
        ratio = larger / np.minimum(side[rest], side[i])
        reach = np.maximum(p.min_merge_distance_m, p.overlap_factor * larger)
        inter = np.clip(np.minimum(hi[rest], hi[i]) - np.maximum(lo[rest], lo[i]), 0, None).prod(axis=1)
        union = volume[rest] + volume[i] - inter
        iou = np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)
        keep = (ok[rest] & (dist <= radius * slack) & (ratio <= p.max_size_ratio * slack)
                & ((dist <= reach * slack) | (iou >= p.min_box_iou / slack)))
        for j in np.flatnonzero(keep):
            yield int(i), int(i + 1 + j)


def compatible(a: FragmentRecord, b: FragmentRecord, p: ReconcileParams,
                cp: ClassVoteParams | None = None) -> float | None:
    """Merge score of a pair (higher is better), or None when they must not merge."""
    if a.dynamic or b.dynamic:
        return None
    if a.feature is None or b.feature is None:
        return None
    if classes_conflict(a.class_weights, b.class_weights, cp, alike=True):  # of a size: the size test below
        return None
    ca, cb = class_name_of(a.class_weights, cp), class_name_of(b.class_weights, cp)
    same_class = ca is not None and cb is not None and ca[0] == cb[0]
    cos = feature_cosine(a, b)
    if cos < p.min_cosine - (p.same_class_cosine_relief if same_class else 0.0):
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


def reconcile(fragments: list[FragmentRecord], params: ReconcileParams | None = None,
              up_world: np.ndarray | None = None, floor_height_m: float | None = None,
              class_params: ClassVoteParams | None = None,
              box_pairs: list[tuple[int, int]] | None = None) -> list[MergedObject]:
    """Group fragments into objects (see the module docstring). ``up_world`` and
    ``floor_height_m`` (the map's floor) enable the support merge; ``class_params`` (when the
    fragments carry class votes) say when votes name a class; ``box_pairs`` (indices) are
    fragments the map's detector saw inside one box together (parts of one object), joined
    like part-of merges unless one is dynamic or their classes differ."""
    p = params or ReconcileParams()
    n = len(fragments)
    if n == 0:
        return []
    parent = list(range(n))
    members: dict[int, list[int]] = {i: [i] for i in range(n)}
    frames: dict[int, np.ndarray] = {i: np.asarray(f.frames) for i, f in enumerate(fragments)}
    weights: dict[int, dict[str, float]] = {i: dict(f.class_weights) for i, f in enumerate(fragments)}
    boxes: dict[int, tuple[np.ndarray, np.ndarray]] = {i: (f.bbox_min_xyz, f.bbox_max_xyz)
                                                       for i, f in enumerate(fragments)}

    def conflict(ra: int, rb: int, alike: bool = False, min_support: float | None = None) -> bool:
        # the groups' summed votes name different classes
        return classes_conflict(weights[ra], weights[rb], class_params, alike, min_support)

    def join(child: int, root: int) -> None:
        parent[child] = root
        members[root].extend(members.pop(child))
        frames[root] = np.union1d(frames[root], frames.pop(child))
        weights[root] = add_weights(weights[root], weights.pop(child))
        (amin, amax), (bmin, bmax) = boxes[root], boxes.pop(child)
        boxes[root] = (np.minimum(amin, bmin), np.maximum(amax, bmax))

    def find(x: int) -> int:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    sets = PointSets(fragments)
    outvoted: set[int] = set()  # parts whose class their parent outvotes (all their points on it)
    joins = part_of_parents(fragments, p, class_params, sets, outvoted)
    if up_world is not None:
        for a, b in coplanar_parents(fragments, up_world, p, class_params, sets).items():
            joins.setdefault(a, b)
    legs: set[int] = set()  # fragments joined as the legs (or pole) of what they hold up
    if up_world is not None and floor_height_m is not None:
        for a, b in support_parents(fragments, up_world, floor_height_m, p, class_params, sets).items():
            if joins.setdefault(a, b) == b:
                legs.add(a)
    for a, b in sorted(box_pairs or []):
        if not (fragments[a].dynamic or fragments[b].dynamic):
            joins.setdefault(max(a, b), min(a, b))
    for a, b in sorted(joins.items()):  # part-of: co-visibility allowed
        ra, rb = find(a), find(b)
        if ra != rb and not conflict(ra, rb, alike=a in outvoted):
            join(ra, rb)

    # one surface tracked twice: co-visibility allowed; pairs already one group are not compared
    for a, b, whole in surface_twins(fragments, p, class_params, skip=lambda a, b: find(a) == find(b), sets=sets):
        ra, rb = find(a), find(b)
        if ra == rb or conflict(ra, rb, alike=True,
                                min_support=p.twin_whole_conflict_min_support if whole else None):
            continue
        (amin, amax), (bmin, bmax) = boxes[ra], boxes[rb]
        smaller = min(float((amax - amin).max()), float((bmax - bmin).max()))
        if float((np.maximum(amax, bmax) - np.minimum(amin, bmin)).max()) <= p.twin_max_growth * smaller:
            join(max(ra, rb), min(ra, rb))  # twins are of a size: no blob swallows what it leaked onto

    heap: list[tuple[float, int, int]] = []
    for i, j in merge_candidates(fragments, p):
        if find(i) == find(j):
            continue
        score = compatible(fragments[i], fragments[j], p, class_params)
        if score is not None and not np.intersect1d(fragments[i].frames, fragments[j].frames).size:
            heapq.heappush(heap, (-score, i, j))

    def on_one_another(a: int, b: int) -> bool:  # one's points lie on the other's: one surface, or a part
        least, near = p.part_min_attached_fraction, p.part_attach_distance_m
        if least <= 0 or not all(fragments[k].points_xyz is not None and len(fragments[k].points_xyz) for k in (a, b)):
            return False
        return sets.share_near(a, b, near, at_least=least) >= least or sets.share_near(b, a, near, at_least=least) >= least

    def seen_together(ri: int, rj: int) -> bool:  # two objects in one view; fragments on one another excepted
        if not np.intersect1d(frames[ri], frames[rj]).size:
            return False
        return any(np.intersect1d(fragments[a].frames, fragments[b].frames).size and not on_one_another(a, b)
                   for a in members[ri] for b in members[rj])

    while heap:
        _, i, j = heapq.heappop(heap)
        ri, rj = find(i), find(j)
        if ri == rj:
            continue
        if conflict(ri, rj, alike=True) or seen_together(ri, rj):  # group-level cannot-link
            continue
        join(rj, ri)

    if p.same_class_min_inside > 0 and class_params is not None:
        join_same_class_overlaps(fragments, members, weights, boxes, find, join, p, class_params)

    objects = []
    for root in sorted(members, key=lambda r: min(fragments[k].first_seen_s for k in members[r])):
        group = [fragments[k] for k in sorted(members[root], key=lambda k: fragments[k].first_seen_s)]
        # centre and feature are surface-weighted (points): a table top outweighs its legs
        weights = np.array([surface_size(g) for g in group], dtype=np.float64)
        centroid = (np.stack([g.centroid_xyz for g in group]) * weights[:, None]).sum(0) / weights.sum()
        if up_world is not None and legs.intersection(members[root]):
            centroid = mid_height(centroid, group, up_world)  # a lamp is as high as its pole and shade
        with_feature = [g for g in group if g.feature is not None]
        feature = None
        if with_feature:
            fw = np.array([surface_size(g) for g in with_feature], dtype=np.float64)
            feature = (np.stack([g.feature for g in with_feature]) * fw[:, None]).sum(0)
            feature = feature / max(np.linalg.norm(feature), 1e-12)
        history = sorted((d for g in group for d in g.descriptions), key=lambda d: (d[1], d[2]))
        last_seen = max(g.last_seen_s for g in group)
        described = [g for g in group if g.descriptions] or group
        recent = [g for g in described if g.last_seen_s >= last_seen - p.main_window_s] or described
        main = max(recent, key=lambda g: (surface_size(g), g.num_observations))
        main_desc = max(main.descriptions, key=lambda d: (d[1], d[2]))[0] if main.descriptions else (
            history[-1][0] if history else "")
        group_weights: dict[str, float] = {}
        for g in group:
            group_weights = add_weights(group_weights, g.class_weights)
        named = class_name_of(group_weights, class_params)
        # gone when the place of what was seen last of it was seen empty, after every look at any of its parts
        absent = [g.absent_since_s for g in group if g.absent_since_s is not None and g.last_seen_s >= last_seen
                  and g.absent_since_s > last_seen]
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
            description=main_desc,
            class_weights=group_weights,
            class_name=None if named is None else named[0],
            class_score=0.0 if named is None else float(named[1]),
            absent_since_s=min(absent) if absent else None,
        ))
    return objects
