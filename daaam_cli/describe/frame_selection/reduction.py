"""Exact reductions of eq. (2) to a smaller *core* problem: :class:`_Core` (rows = candidate
frames, weighted columns = fragments still to decide, a base value per column from the forced
frames, linear terms per row) and :func:`_reduce`, which iterates forcing frames that some
fragment needs, removing dominated frames (:func:`_dominated_rows`), rebuilding the core
matrix (:func:`_core_matrix`), then turns single-improving-frame columns into linear terms and
merges identical columns into weights.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from daaam_cli.describe.frame_selection.problem import _NEG, _TOL


@dataclass
class _Core:
    """Core problem: choose ``p`` rows maximising ``const + Σ_j w_j max(base_j, max_S M_ij) + Σ_S linear``."""

    frames: np.ndarray  # (c,) frame index of each row of M
    M: np.ndarray  # (c, k) value of a row for a column; _NEG = cannot serve
    base: np.ndarray  # (k,) 0 (a forced frame serves the column) or _NEG (must be covered)
    weight: np.ndarray  # (k,) multiplicity of merged identical columns
    linear: np.ndarray  # (c,) value of selecting a row from single-improving-frame columns
    forced: np.ndarray  # frame indices fixed in every solution
    p: int  # rows to choose
    const: float  # value of the forced frames alone
    n_dominated: int
    dominator: np.ndarray  # (n_frames,) for each removed frame one that dominated it, else -1

    def representative(self, frame: int) -> int:
        """The frame that stands in for ``frame`` (itself unless it was dominated)."""
        while self.dominator[frame] >= 0:
            frame = int(self.dominator[frame])
        return frame

    def rows_of(self, frames: ArrayLike) -> np.ndarray:
        """Boolean row selection from frame indices (dominated → dominator, forced dropped)."""
        sel = np.zeros(self.frames.size, dtype=bool)
        lookup = {int(f): r for r, f in enumerate(self.frames)}
        for f in np.asarray(frames, dtype=np.int64):
            r = lookup.get(self.representative(int(f)))
            if r is not None:
                sel[r] = True
        return sel

    def value(self, sel: np.ndarray) -> float:
        """Objective (with ``const``) of a boolean row selection."""
        best = np.maximum(self.base, self.M[sel].max(axis=0, initial=_NEG))
        return self.const + float(self.weight @ best + self.linear[sel].sum())

    def subset(self, rows: np.ndarray) -> _Core:
        """The same problem restricted to the rows in the boolean mask ``rows``."""
        return _Core(
            frames=self.frames[rows],
            M=self.M[rows],
            base=self.base,
            weight=self.weight,
            linear=self.linear[rows],
            forced=self.forced,
            p=self.p,
            const=self.const,
            n_dominated=self.n_dominated,
            dominator=self.dominator,
        )

    def best_bound(self) -> float:
        """Every column at its best row plus the ``p`` largest linear terms."""
        best = np.maximum(self.base, self.M.max(axis=0, initial=_NEG))
        top = np.sort(self.linear)[::-1][: self.p]
        return self.const + float(self.weight @ best + top.sum())


def _core_matrix(qv: np.ndarray, forced: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Core matrix over candidate ``rows`` given the ``forced`` frames: (M, base, const).

    A fragment served by a forced frame (best forced quality ``b_j``) keeps the gains
    ``max(q_ij − b_j, 0)`` with base 0; any other fragment keeps ``q_ij`` with base ``_NEG``
    (it must be covered). Served columns that no candidate improves are dropped.
    """
    if forced.any():
        base_q = np.where(forced[:, None], qv, -np.inf).max(axis=0)
    else:
        base_q = np.full(qv.shape[1], -np.inf)
    served = np.isfinite(base_q)
    sub = qv[rows]
    M = np.where(served, np.maximum(sub - np.where(served, base_q, 0.0), 0.0), sub)
    M = np.where(np.isfinite(M), M, _NEG)
    base = np.where(served, 0.0, _NEG)
    keep = ~served | (M > _TOL).any(axis=0)
    return M[:, keep], base[keep], float(base_q[served].sum())


def _reduce(vis: np.ndarray, q: np.ndarray, p: int) -> _Core:
    n = vis.shape[0]
    qv = np.where(vis, q, -np.inf)
    forced = np.zeros(n, dtype=bool)
    alive = vis.any(axis=1)
    dominator = np.full(n, -1, dtype=np.int64)
    n_dominated = 0
    while True:
        rows = np.flatnonzero(alive & ~forced)
        M, base, const = _core_matrix(qv, forced, rows)
        can = M > _NEG / 2
        lonely = (base < 0) & (can.sum(axis=0) == 1)
        if lonely.any():
            forced[rows[np.argmax(can[:, lonely], axis=0)]] = True
            continue
        n_left = p - int(forced.sum())
        if rows.size <= n_left or n_left <= 0 or M.shape[1] == 0:
            break
        dominated, by = _dominated_rows(M, base)
        if dominated.any() and rows.size - int(dominated.sum()) >= n_left:
            alive[rows[dominated]] = False
            dominator[rows[dominated]] = rows[by[dominated]]
            n_dominated += int(dominated.sum())
            continue
        break
    # Served columns with a single improving row are linear terms of that row.
    improving = M > _TOL
    single = (base == 0.0) & (improving.sum(axis=0) == 1)
    linear = np.where(improving[:, single], M[:, single], 0.0).sum(axis=1)
    M, base = M[:, ~single], base[~single]
    weight = np.ones(M.shape[1])
    if M.shape[1] > 1:
        # Identical columns (same values, same base) become one weighted column. A random
        # projection finds the candidates; exact comparison confirms them.
        key = np.vstack([M, base[None, :]])
        proj = np.random.default_rng(0).standard_normal(key.shape[0]) @ key
        order = np.argsort(proj, kind="stable")
        same_as_prev = (np.diff(proj[order]) == 0) & (key[:, order[1:]] == key[:, order[:-1]]).all(axis=0)
        if same_as_prev.any():
            group = np.concatenate([[0], np.cumsum(~same_as_prev)])
            first = order[np.concatenate([[True], ~same_as_prev])]
            M, base = M[:, first], base[first]
            weight = np.bincount(group).astype(np.float64)
    return _Core(
        frames=rows,
        M=M,
        base=base,
        weight=weight,
        linear=linear,
        forced=np.flatnonzero(forced),
        p=p - int(forced.sum()),
        const=const,
        n_dominated=n_dominated,
        dominator=dominator,
    )


def _dominated_rows(M: np.ndarray, base: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows dominated by another row (≥ everywhere; of equal rows all but the first).

    Returns the mask and, for each dominated row, a dominating row that is not dominated
    itself (one exists in any finite preorder), else -1.
    """
    c = M.shape[0]
    if c < 2:
        return np.zeros(c, dtype=bool), np.full(c, -1, dtype=np.int64)
    # Necessary condition first (cheap, one matrix product): row k can only dominate row i if
    # it serves every column that i serves with a positive value.
    support = np.where(base[None, :] < 0, M > _NEG / 2, M > 0.0)
    outside = support.astype(np.float32) @ (~support).astype(np.float32).T  # [i, k]: columns i has, k lacks
    cand_i, cand_k = np.nonzero(outside < 0.5)
    keep = cand_i != cand_k
    cand_i, cand_k = cand_i[keep], cand_k[keep]
    geq = np.zeros((c, c), dtype=bool)  # geq[i, k]: row k ≥ row i everywhere
    if cand_i.size:
        geq[cand_i, cand_k] = (M[cand_k] >= M[cand_i]).all(axis=1)
    np.fill_diagonal(geq, False)
    equal = geq & geq.T
    dominated = (geq & ~equal).any(axis=1) | np.tril(equal, k=-1).any(axis=1)
    dominator = np.where(dominated, np.argmax(geq & ~dominated[None, :], axis=1), -1)
    return dominated, dominator
