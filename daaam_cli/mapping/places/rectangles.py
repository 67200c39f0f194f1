"""Step 3 of the places: the tessellation. :func:`tessellate` takes the largest all-traversable
axis-aligned rectangle (:func:`largest_rectangle`), splits it into near-equal tiles no longer
than the maximum side, removes it and repeats, then grows each rectangle into leftover strips;
:func:`side_labels` labels each side of a rectangle by the majority of the cells just outside.
"""

from __future__ import annotations

import math

import numpy as np

from daaam_cli.mapping.places.types import LABEL_NAMES, NON_TRAVERSABLE, TRAVERSABLE, UNKNOWN


def _run_lengths(ok: np.ndarray, axis: int) -> np.ndarray:
    """Consecutive True cells ending at each cell along ``axis`` (0 where False)."""
    n = ok.shape[axis]
    shape = [1, 1]
    shape[axis] = n
    idx = np.broadcast_to(np.arange(1, n + 1, dtype=np.int32).reshape(shape), ok.shape)
    last_false = np.maximum.accumulate(np.where(ok, 0, idx), axis=axis)
    return idx - last_false


def largest_rectangle(free: np.ndarray, min_cells: int = 1, max_height: int | None = None
                      ) -> tuple[int, int, int, int] | None:
    """Largest-area all-True axis-aligned rectangle of ``free`` (2D bool) whose sides are both
    ≥ ``min_cells`` → (i0, j0, i1, j1) inclusive, or None. ``max_height`` bounds the side along
    the first axis (bounds the cost on large grids). Ties: smallest height first, then the
    first bottom-right corner in row-major order. Cost O(heights × cells), vectorised."""
    free = np.asarray(free, dtype=bool)
    if not free.any():
        return None
    run = _run_lengths(free, 0)  # consecutive True cells ending at (i, j) down the first axis
    max_k = int(run.max()) if max_height is None else min(int(run.max()), int(max_height))
    best_area, best = 0, None
    W = free.shape[1]
    for k in range(max(1, min_cells), max_k + 1):
        ok = run >= k
        if not ok.any():
            break
        width = _run_lengths(ok, 1)  # consecutive ok cells ending at (i, j) along the second axis
        width = np.where(width >= min_cells, width, 0)
        flat = int(np.argmax(width))
        w = int(width.reshape(-1)[flat])
        if w and k * w > best_area:
            i, j = divmod(flat, W)
            best_area, best = k * w, (i - k + 1, j - w + 1, i, j)
    return best


def _split_lengths(n: int, max_cells: int) -> list[int]:
    parts = max(1, math.ceil(n / max_cells))
    edges = np.round(np.linspace(0, n, parts + 1)).astype(int)
    return [int(b - a) for a, b in zip(edges[:-1], edges[1:], strict=True)]


def tessellate(traversable: np.ndarray, min_cells: int, max_cells: int) -> list[tuple[int, int, int, int]]:
    """Greedy largest-rectangle-first decomposition of the traversable cells into disjoint
    rectangles with sides in [min_cells, max_cells] → list of (i0, j0, i1, j1) inclusive."""
    free = np.asarray(traversable, dtype=bool).copy()
    rects: list[tuple[int, int, int, int]] = []
    while True:
        r = largest_rectangle(free, min_cells, max_height=4 * max_cells)
        if r is None:
            break
        i0, j0, i1, j1 = r
        ii = i0
        for hi in _split_lengths(i1 - i0 + 1, max_cells):
            jj = j0
            for wj in _split_lengths(j1 - j0 + 1, max_cells):
                rects.append((ii, jj, ii + hi - 1, jj + wj - 1))
                jj += wj
            ii += hi
        free[i0:i1 + 1, j0:j1 + 1] = False
    # grow into leftover strips too thin for a rectangle of their own
    changed = True
    while changed:
        changed = False
        for n, (i0, j0, i1, j1) in enumerate(rects):
            if i1 - i0 + 1 < max_cells and i0 > 0 and free[i0 - 1, j0:j1 + 1].all():
                free[i0 - 1, j0:j1 + 1] = False
                i0 -= 1
                changed = True
            if i1 - i0 + 1 < max_cells and i1 + 1 < free.shape[0] and free[i1 + 1, j0:j1 + 1].all():
                free[i1 + 1, j0:j1 + 1] = False
                i1 += 1
                changed = True
            if j1 - j0 + 1 < max_cells and j0 > 0 and free[i0:i1 + 1, j0 - 1].all():
                free[i0:i1 + 1, j0 - 1] = False
                j0 -= 1
                changed = True
            if j1 - j0 + 1 < max_cells and j1 + 1 < free.shape[1] and free[i0:i1 + 1, j1 + 1].all():
                free[i0:i1 + 1, j1 + 1] = False
                j1 += 1
                changed = True
            rects[n] = (i0, j0, i1, j1)
    return rects


def side_labels(label: np.ndarray, rect: tuple[int, int, int, int]) -> tuple[str, str, str, str]:
    """Majority label of the cells just outside each side (order :data:`SIDES`); cells outside
    the grid are unknown; ties go to the more restrictive label."""
    i0, j0, i1, j1 = rect
    H, W = label.shape

    def strip(ii: np.ndarray, jj: np.ndarray) -> str:
        inside = (ii >= 0) & (ii < H) & (jj >= 0) & (jj < W)
        vals = np.full(ii.shape, UNKNOWN, dtype=np.int64)
        vals[inside] = label[ii[inside], jj[inside]]
        counts = np.bincount(vals, minlength=3)
        order = (NON_TRAVERSABLE, UNKNOWN, TRAVERSABLE)
        best = max(order, key=lambda c: (counts[c], -order.index(c)))
        return LABEL_NAMES[best]

    js = np.arange(j0, j1 + 1)
    is_ = np.arange(i0, i1 + 1)
    return (strip(np.full(js.shape, i0 - 1), js), strip(np.full(js.shape, i1 + 1), js),
            strip(is_, np.full(is_.shape, j0 - 1)), strip(is_, np.full(is_.shape, j1 + 1)))
