"""Combinatorial searches for good selections: the greedy set cover of eq. (1)
(:func:`greedy_set_cover`, which fixes ``K*``), and the incumbent heuristics on a reduced core
problem, :func:`_fill` (add rows by marginal value until ``p`` are selected) and
:func:`_local_search` (best-improvement 1-swap local search, vectorised over all swaps).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from daaam_cli.describe.frame_selection.problem import _NEG
from daaam_cli.describe.frame_selection.reduction import _Core


def greedy_set_cover(visible: ArrayLike, quality: ArrayLike | None = None) -> list[int]:
    """Greedy set cover (eq. 1) of the fragments (columns) that are visible somewhere.

    Repeatedly takes the frame that sees the most still-uncovered fragments (ties: larger
    summed ``quality`` of those fragments, then lower index). Returns frame indices in the
    order picked; ``K* = len(result)``.
    """
    vis = np.asarray(visible, dtype=bool)
    qual = np.zeros(vis.shape) if quality is None else np.where(vis, np.asarray(quality, dtype=np.float64), 0.0)
    uncovered = vis.any(axis=0)
    picked: list[int] = []
    while uncovered.any():
        counts = vis[:, uncovered].sum(axis=1)
        qsum = np.where(counts == counts.max(), qual[:, uncovered].sum(axis=1), -np.inf)
        i = int(np.argmax(qsum))
        picked.append(i)
        uncovered &= ~vis[i]
    return picked


def _fill(core: _Core, sel: np.ndarray) -> np.ndarray:
    """Add rows by marginal value (coverage first) until ``core.p`` are selected."""
    sel = sel.copy()
    while sel.sum() < core.p:
        cur = np.maximum(core.base, core.M[sel].max(axis=0, initial=_NEG))
        gain = (np.maximum(core.M, cur[None, :]) - cur[None, :]) @ core.weight + core.linear
        gain[sel] = -np.inf
        sel[int(np.argmax(gain))] = True
    return sel


def _local_search(core: _Core, sel: np.ndarray, max_iter: int = 100) -> np.ndarray:
    """Best-improvement 1-swap local search on a boolean row selection of size ``core.p``.

    The change of the objective when ``inside[a]`` leaves and ``outside[b]`` enters splits
    over the columns: one that ``a`` does not hold at its best gains ``G_bj = max(0, M_bj −
    best_j)``; one that ``a`` holds becomes ``E_bj = max(second_j, M_bj) − best_j``. So
    ``delta[a, b] = Σ_j w_j G_bj + Σ_{j held by a} w_j (E_bj − G_bj) + linear_b − linear_a``:
    one matrix product per step instead of a (p × outside × columns) tensor.
    """
    M, w, lin = core.M, core.weight, core.linear
    sel = sel.copy()
    for _ in range(max_iter):
        inside = np.flatnonzero(sel)
        outside = np.flatnonzero(~sel)
        if inside.size == 0 or outside.size == 0 or M.shape[1] == 0:
            break
        stack = np.vstack([M[inside], core.base[None, :]])
        order = np.argsort(-stack, axis=0, kind="stable")
        best1 = np.take_along_axis(stack, order[:1], axis=0)[0]
        best2 = np.take_along_axis(stack, order[1:2], axis=0)[0]
        held = order[0][None, :] == np.arange(inside.size)[:, None]  # [a, j]: a holds column j's best
        M_out = M[outside]
        gain = np.maximum(M_out - best1, 0.0)  # [b, j]
        held_change = np.maximum(M_out, best2) - best1 - gain  # [b, j]
        delta = (gain @ w)[None, :] + (held * w[None, :]) @ held_change.T
        delta += lin[outside][None, :] - lin[inside][:, None]
        a, b = np.unravel_index(int(np.argmax(delta)), delta.shape)
        if delta[a, b] <= 1e-12 * max(1.0, float(np.abs(w @ best1))):
            break
        sel[inside[a]] = False
        sel[outside[b]] = True
    return sel
