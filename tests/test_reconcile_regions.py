"""Reconciliation and region clustering on small constructed cases with known answers."""

from __future__ import annotations

import numpy as np

from daaam_cli.cluster.regions import (
    deterministic_summary,
    farthest_point_sampling,
    place_regions,
    region_visits,
)
from daaam_cli.optimize.reconcile import FragmentRecord, reconcile


def _frag(fid, centre, size, frames, feat, t0):
    c = np.asarray(centre, float)
    h = np.asarray(size, float) / 2
    return FragmentRecord(fid, c, c - h, c + h, np.asarray(frames), np.asarray(feat, float),
                          [(f"desc {fid}", t0, t0 + 1)], [(t0, t0 + 1)], t0, t0 + 1, len(frames))


def test_same_object_in_two_windows_merges_with_history():
    a = _frag(0, [1, 1, 0.4], [0.5, 0.5, 0.9], [0, 1, 2], [1, 0, 0], 0.0)
    b = _frag(1, [1.05, 1.0, 0.42], [0.5, 0.5, 0.9], [50, 51], [0.95, 0.1, 0], 5.0)
    out = reconcile([a, b])
    assert len(out) == 1
    assert out[0].fragment_ids == [0, 1]
    assert [h[0] for h in out[0].history] == ["desc 0", "desc 1"]
    assert out[0].timeline == [(0.0, 1.0), (5.0, 6.0)]


def test_two_chairs_side_by_side_stay_two():
    # Identical features, touching boxes, seen together in frames 10-12: distinct objects.
    a = _frag(0, [0, 0, 0.45], [0.5, 0.5, 0.9], [10, 11, 12], [1, 0, 0], 0.0)
    b = _frag(1, [0.55, 0, 0.45], [0.5, 0.5, 0.9], [11, 12, 13], [1, 0, 0], 0.0)
    assert len(reconcile([a, b])) == 2


def test_chain_never_joins_covisible_fragments():
    a = _frag(0, [0, 0, 0], [0.4, 0.4, 0.4], [1, 2], [1, 0, 0], 0.0)
    b = _frag(1, [0.1, 0, 0], [0.4, 0.4, 0.4], [5, 6], [1, 0, 0], 1.0)
    c = _frag(2, [0.2, 0, 0], [0.4, 0.4, 0.4], [2, 3], [1, 0, 0], 2.0)  # co-visible with a
    out = reconcile([a, b, c])
    groups = sorted(sorted(o.fragment_ids) for o in out)
    assert all(not ({0, 2} <= set(g)) for g in groups)


def test_dissimilar_features_or_far_apart_do_not_merge():
    a = _frag(0, [0, 0, 0], [0.3, 0.3, 0.3], [1], [1, 0, 0], 0.0)
    b = _frag(1, [0.05, 0, 0], [0.3, 0.3, 0.3], [9], [0, 1, 0], 1.0)
    c = _frag(2, [3.0, 0, 0], [0.3, 0.3, 0.3], [20], [1, 0, 0], 2.0)
    assert len(reconcile([a, b, c])) == 3


def test_place_regions_split_two_rooms_by_features():
    # Two 3x3 grids of places joined by one edge; features differ per room.
    ids, xyz, feats, edges = [], [], [], []
    for room in range(2):
        for i in range(3):
            for j in range(3):
                pid = room * 9 + i * 3 + j
                ids.append(pid)
                xyz.append([room * 4 + i, j, 0])
                feats.append([1, 0.1 * i, 0] if room == 0 else [0, 0.1 * j, 1])
                if i > 0:
                    edges.append((pid - 3, pid))
                if j > 0:
                    edges.append((pid - 1, pid))
    edges.append((2 * 3 + 1, 9 + 1))  # the door
    mapping, modularity = place_regions(ids, np.array(xyz, float), np.array(feats, float), edges)
    assert len(set(mapping.values())) == 2 and modularity > 0.3
    assert len({mapping[p] for p in range(9)}) == 1 and len({mapping[p] for p in range(9, 18)}) == 1


def test_region_visits_and_fps_and_summary():
    t = np.arange(10.0)
    agent = np.array([[0, 0, 0]] * 4 + [[5, 0, 0]] * 3 + [[0, 0, 0]] * 3, float)
    visits = region_visits(t, agent, np.array([[0, 0, 0], [5, 0, 0]], float), np.array([0, 1]))
    assert visits == {0: [(0, 3), (7, 9)], 1: [(4, 6)]}
    feats = np.array([[1, 0], [0.99, 0.1], [0, 1], [0.7, 0.7]], float)
    order = farthest_point_sampling(feats, k=3)
    assert order[0] == 3 and len(set(order)) == 3
    assert "red mug" in deterministic_summary(["a red mug", "a red mug on the table"])
