"""Step 4 of the places: the edges of the places graph. :func:`touching_edges` connects
rectangles that share a side segment of at least the minimum overlap; :func:`corridor_edges`
connects rectangles linked through traversable cells no rectangle covers (a passage narrower
than the minimum side) by a minimum spanning tree of walking distances per passage.
"""

from __future__ import annotations

import numpy as np


def touching_edges(rects: list[tuple[int, int, int, int]], min_overlap_cells: int) -> list[tuple[int, int, int]]:
    """Pairs of rectangles that share a side segment of ≥ ``min_overlap_cells`` cells →
    (index_a, index_b, overlap_cells) with index_a < index_b."""
    if not rects:
        return []
    r = np.asarray(rects, dtype=np.int64)
    i0, j0, i1, j1 = r[:, 0], r[:, 1], r[:, 2], r[:, 3]
    out = []
    for a in range(len(rects)):
        # b lies beyond a's +a side, or beyond a's +b side
        ov_j = np.minimum(j1[a], j1) - np.maximum(j0[a], j0) + 1
        ov_i = np.minimum(i1[a], i1) - np.maximum(i0[a], i0) + 1
        touch_a = (i0 == i1[a] + 1) & (ov_j >= min_overlap_cells)
        touch_b = (j0 == j1[a] + 1) & (ov_i >= min_overlap_cells)
        for b in np.flatnonzero(touch_a):
            out.append((min(a, int(b)), max(a, int(b)), int(ov_j[b])))
        for b in np.flatnonzero(touch_b):
            out.append((min(a, int(b)), max(a, int(b)), int(ov_i[b])))
    return sorted(out)


def corridor_edges(traversable: np.ndarray, rects: list[tuple[int, int, int, int]],
                   connected: set[tuple[int, int]] | None = None) -> list[tuple[int, int, float]]:
    """Rectangles linked through traversable cells that no rectangle covers (a strip narrower
    than the minimum side: the gap between a table and a counter) → (index_a, index_b,
    path_cells) with index_a < index_b: the walking distance in cells between the two
    rectangle centres through the strip.

    The traversable field is already the configuration space of the robot (obstacles grown by
    its footprint), so any 4-connected chain of traversable cells is a passage it fits through.
    Per leftover component, the rectangles bordering it are joined by a minimum spanning tree of
    their geodesic distances (one edge per hop along a corridor, not all pairs); pairs already
    in ``connected`` (touching rectangles) keep their side edge.
    """
    from scipy.ndimage import label as cc_label
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra, minimum_spanning_tree

    if len(rects) < 2:
        return []
    trav = np.asarray(traversable, dtype=bool)
    H, W = trav.shape
    owner = np.full((H, W), -1, np.int64)
    for n, (i0, j0, i1, j1) in enumerate(rects):
        owner[i0:i1 + 1, j0:j1 + 1] = n
    leftover = trav & (owner < 0)
    comp, n_comp = cc_label(leftover)
    if n_comp == 0:
        return []
    connected = connected or set()
    # the graph: every traversable cell (leftover and rectangle cells), 4-neighbour steps of 1
    idx = np.full((H, W), -1, np.int64)
    idx[trav] = np.arange(int(trav.sum()))
    rows, cols = [], []
    for di, dj in ((1, 0), (0, 1)):
        a = idx[: H - di, : W - dj]
        b = idx[di:, dj:]
        ok = (a >= 0) & (b >= 0)
        # within one rectangle or leftover↔rectangle/leftover; never straight from one
        # rectangle into another (that is a side edge, or no edge)
        oa, ob = owner[: H - di, : W - dj][ok], owner[di:, dj:][ok]
        keep = (oa < 0) | (ob < 0) | (oa == ob)
        rows.append(a[ok][keep])
        cols.append(b[ok][keep])
    r = np.concatenate(rows)
    c = np.concatenate(cols)
    n_nodes = int(trav.sum())
    graph = coo_matrix((np.ones(len(r)), (r, c)), shape=(n_nodes, n_nodes)).tocsr()
    centres = np.array([idx[(i0 + i1) // 2, (j0 + j1) // 2] for i0, j0, i1, j1 in rects])
    out: list[tuple[int, int, float]] = []
    for k in range(1, n_comp + 1):
        cells = comp == k
        grown = np.zeros_like(cells)
        grown[1:, :] |= cells[:-1, :]
        grown[:-1, :] |= cells[1:, :]
        grown[:, 1:] |= cells[:, :-1]
        grown[:, :-1] |= cells[:, 1:]
        members = np.unique(owner[grown & (owner >= 0)])
        if len(members) < 2:
            continue
        # walking distances restricted to this component plus the bordering rectangles
        allowed = cells | np.isin(owner, members)
        sub_nodes = idx[allowed]
        sub = graph[sub_nodes][:, sub_nodes]
        pos = {int(v): n for n, v in enumerate(sub_nodes)}
        src = [pos[int(centres[m])] for m in members]
        dist = dijkstra(sub, directed=False, indices=src)[:, src]
        finite = np.where(np.isfinite(dist), dist, 0.0)
        tree = minimum_spanning_tree(coo_matrix(np.triu(finite + (finite > 0) * 1e-9, 1))).tocoo()
        for a, b in zip(tree.row, tree.col, strict=True):
            ia, ib = sorted((int(members[a]), int(members[b])))
            if (ia, ib) not in connected and np.isfinite(dist[a, b]):
                out.append((ia, ib, float(dist[a, b])))
    return sorted(set(out))
