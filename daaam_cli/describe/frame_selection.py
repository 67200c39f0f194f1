"""Prompt-frame selection for one time window (paper §3B, eqs. (1) and (2)).

Given a window of ``n`` frames and ``m`` tracked fragments with visibility ``v[i, j]`` and
view quality ``q[i, j]`` (frame ``i``, fragment ``j``):

1. **Set cover (eq. 1).** The greedy algorithm (the paper's choice) picks frames until every
   fragment is seen once; the number picked is ``K*``. Greedy is only a ln(m)-approximation,
   so ``K*`` may exceed the true minimum cover; that merely gives eq. (2) more frames to work
   with (the selection stays feasible and its quality can only go up). Ties in a greedy step
   go to the larger summed quality of the newly covered fragments, then to the lower index.
2. **Binary LP (eq. 2).** Pick exactly ``p = K* + ε`` frames (capped at the number of frames
   that see any fragment) and assign every fragment to one selected frame where it is
   visible, maximising the summed quality. Once the frames are fixed each fragment simply
   takes its best selected frame, so eq. (2) is a *p-facility location* (p-median) problem
   with a coverage requirement: ``max Σ_j max_{i ∈ S, v_ij} q_ij`` over ``|S| = p``.

Fragments visible in no frame of the window cannot be assigned: they are left out of both
problems (they would make eq. (2) infeasible) and get ``assignment = -1``.

How the default ``"highs"`` route solves eq. (2) exactly and fast (each step can only end the
search with a proof, never with a guess):

* **Exact reductions**, iterated to a fixed point: a fragment that only one candidate frame
  can serve forces that frame; a fragment served by a forced frame keeps it as a free
  fallback and only needs the frames that beat it (it drops out when none does); a frame
  whose column is dominated by another frame's (no better on any fragment, sees no
  uncovered fragment the other misses) is removed while enough frames remain, because
  swapping it for its dominator never lowers the objective; identical fragment columns are
  merged with a weight; a fragment with a single improving frame becomes a linear term.
* **Time-order dynamic programmes** (:func:`_time_dp`). Charging every fragment to the two
  selected frames around its best view makes the objective a sum over consecutive selected
  frames, which a DP maximises in ``O(p·n²)``. Valued at the better of the two frames it
  gives the starting selection (exact for objects visible in one contiguous run with
  unimodal quality, i.e. drifting through the image); valued with the best views beyond the
  pair it over-estimates every selection, which gives an upper bound and, by a forward and
  a backward pass, an upper bound with each frame forced in: frames whose bound is below the
  incumbent leave the problem before any LP.
* **Incumbent**: that selection (and the greedy cover when the DP is far from its bound),
  each improved by a best-improvement 1-swap local search vectorised over all swaps.
* **LP bound**: the LP relaxation of the disaggregated facility-location model
  (``y_ij ≤ x_i``; the cumulative "radius" formulation of Cornuéjols, Nemhauser & Wolsey has
  the same bound and was slower in HiGHS here), relaxed further around the incumbent: an
  assignment worth no more than the second-best selected frame of its fragment is replaced
  by a free fallback at that value, which leaves the bound unchanged when the incumbent is
  LP-optimal and halves the model. The bound is recomputed from the LP's row duals as a
  Lagrangian bound, valid for any multipliers. When the incumbent meets it (the usual case
  on real tracks), it is optimal.
* **Otherwise** Lagrangian reduced-cost fixing with those duals, then a branch and bound in
  HiGHS (highspy, one thread, the incumbent as MIP start). When the time limit is hit the
  best solution is returned with the gap certified by the best bound found.

The ``"cvxpy"`` route is the authors' plain formulation of eq. (2) (boolean ``x`` and ``y``
over all frames × fragments, ``y ≤ x``, ``y ≤ v``) through cvxpy + HiGHS, kept as an option
and as the benchmark baseline.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import threading
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike

Solver = Literal["highs", "cvxpy"]
Status = Literal["optimal", "time_limit", "trivial"]

_NEG = -1.0e6
"""Value of "cannot serve" in the core matrix: dwarfs any sum of qualities in [0, 1]."""

_TOL = 1.0e-9

_MAX_QUALITY = 1.0e3
"""Largest accepted |quality|: keeps the ``_NEG`` sentinels far below any real sum."""


@dataclass(frozen=True)
class ReductionStats:
    """What the exact reductions left for the optimisation (counts within the window)."""

    n_forced_frames: int = 0
    """Frames fixed because some fragment can only be served there."""
    n_dominated_frames: int = 0
    """Frames removed because another frame is at least as good on every fragment."""
    n_core_frames: int = 0
    """Candidate frames left in the core problem."""
    n_core_fragments: int = 0
    """Fragment columns left in the core problem (after merging identical ones)."""
    n_bounded_out_frames: int = 0
    """Core frames ruled out before the LP by the time-order programme's bound."""


@dataclass(frozen=True)
class FrameSelection:
    """Result of :func:`select_frames` for one window.

    ``frames`` has ``n_target`` entries (``K* + ε`` capped at the number of frames that see a
    fragment); a selected frame may end up with no fragment assigned when other selected
    frames are at least as good for all of its fragments (see :attr:`used_frames`).
    """

    frames: np.ndarray
    """(p,) int64, sorted frame indices (rows of ``visible``)."""
    assignment: np.ndarray
    """(m,) int64, the selected frame each fragment is described from; ``-1`` exactly for
    fragments visible in no frame of the window."""
    objective: float
    """Summed quality of the assigned (frame, fragment) pairs: eq. (2)'s objective."""
    k_star: int
    """Size of the greedy set cover (eq. 1); 0 when no fragment is visible."""
    n_target: int
    """Frames asked of eq. (2): ``min(K* + ε, number of frames that see any fragment)``."""
    status: Status
    """``optimal`` (proved within ``mip_rel_gap``), ``time_limit`` (best found, see ``gap``)
    or ``trivial`` (nothing to choose: no fragment, or every useful frame is selected)."""
    gap: float
    """Certified relative gap ``(bound − objective) / objective``, ≥ 0."""
    bound: float
    """Certified upper bound on the optimum of eq. (2)."""
    method: str
    """What settled it: ``lp`` (incumbent met the LP bound), ``mip`` (HiGHS branch and
    bound), ``bound`` (incumbent met the every-fragment-at-its-best bound), ``reduction``
    (nothing left to choose after the reductions), ``cvxpy`` or ``trivial``."""
    time_s: float
    """Wall time of the whole call, seconds."""
    solve_time_s: float = 0.0
    """Wall time inside HiGHS (LP and MIP; cvxpy's solve call for that route), seconds."""
    incumbent_objective: float = float("nan")
    """Objective of the heuristic incumbent before any LP / MIP."""
    mip_nodes: int = 0
    """Branch-and-bound nodes (0 when no MIP was run)."""
    reduction: ReductionStats = field(default_factory=ReductionStats)

    @property
    def used_frames(self) -> np.ndarray:
        """Sorted frames with at least one fragment assigned (the images the describer gets)."""
        return np.unique(self.assignment[self.assignment >= 0])


# --------------------------------------------------------------------------- public entry


def select_frames(
    visible: ArrayLike,
    quality: ArrayLike,
    slack: int = 1,
    *,
    time_limit_s: float = 10.0,
    solver: Solver = "highs",
    mip_rel_gap: float = 1.0e-6,
    threads: int = 1,
) -> FrameSelection:
    """Select ``K* + slack`` prompt frames of a window and assign each fragment to one of them.

    ``visible``: (n_frames, n_fragments) bool, ``visible[i, j]`` iff fragment ``j`` is seen in
    frame ``i``. ``quality``: (n_frames, n_fragments) float view quality (normally in [0, 1],
    see :mod:`daaam_cli.describe.quality`); entries where ``visible`` is false are ignored.
    ``slack``: ε ≥ 0 of eq. (2). ``time_limit_s``: budget of the whole call; what the
    reductions and heuristics leave goes to the solver. ``solver``: ``"highs"`` (reductions,
    heuristics, LP bound and HiGHS branch and bound through highspy; the default) or
    ``"cvxpy"`` (the authors' plain model through cvxpy + HiGHS). ``mip_rel_gap``: relative
    gap at which a solution counts as optimal. ``threads``: HiGHS threads (1 is fastest on
    small, shared machines).

    The result is always feasible: every visible fragment is assigned to exactly one selected
    frame in which it is visible, and ``len(frames) == n_target``.
    """
    t_start = time.perf_counter()
    vis, q = _validate(visible, quality, slack, time_limit_s, solver, mip_rel_gap)
    n_frags = vis.shape[1]
    active = vis.any(axis=0)
    assignment = np.full(n_frags, -1, dtype=np.int64)
    if not active.any():
        return FrameSelection(
            frames=np.zeros(0, dtype=np.int64),
            assignment=assignment,
            objective=0.0,
            k_star=0,
            n_target=0,
            status="trivial",
            gap=0.0,
            bound=0.0,
            method="trivial",
            time_s=time.perf_counter() - t_start,
        )
    frag_idx = np.flatnonzero(active)
    vis_a = vis[:, frag_idx]
    q_a = np.where(vis_a, q[:, frag_idx], 0.0)
    cover = greedy_set_cover(vis_a, q_a)
    k_star = len(cover)
    useful = np.flatnonzero(vis_a.any(axis=1))
    p = min(k_star + int(slack), useful.size)
    trivial_bound = float(np.where(vis_a, q_a, -np.inf).max(axis=0).sum())

    def finish(frames: ArrayLike, status: Status, bound: float, method: str, **extra: Any) -> FrameSelection:
        chosen = np.sort(np.asarray(frames, dtype=np.int64))
        if chosen.size != p or np.unique(chosen).size != p:
            raise AssertionError(f"selected {chosen.size} frames, expected {p}")  # a bug, never input
        assign_a, objective = _assign(vis_a, q_a, chosen)
        assignment[frag_idx] = assign_a
        certified = max(min(bound, trivial_bound), objective)
        gap = (certified - objective) / max(abs(objective), 1e-12)
        return FrameSelection(
            frames=chosen,
            assignment=assignment,
            objective=objective,
            k_star=k_star,
            n_target=p,
            status=status,
            gap=float(max(gap, 0.0)),
            bound=float(certified),
            method=method,
            time_s=time.perf_counter() - t_start,
            **extra,
        )

    if p >= useful.size:
        return finish(useful, "trivial", trivial_bound, "trivial")
    if solver == "cvxpy":
        return _solve_cvxpy(vis_a, q_a, cover, p, time_limit_s, mip_rel_gap, t_start, finish)
    return _solve_highs(vis_a, q_a, cover, p, time_limit_s, mip_rel_gap, threads, t_start, finish)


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


# --------------------------------------------------------------------------- helpers


def _validate(
    visible: ArrayLike, quality: ArrayLike, slack: int, time_limit_s: float, solver: str, mip_rel_gap: float
) -> tuple[np.ndarray, np.ndarray]:
    vis = np.asarray(visible)
    q = np.asarray(quality, dtype=np.float64)
    if vis.ndim != 2:
        raise ValueError(f"visible must be 2-D (frames × fragments), got shape {vis.shape}")
    if q.shape != vis.shape:
        raise ValueError(f"quality shape {q.shape} differs from visible shape {vis.shape}")
    if vis.dtype != bool:
        if not np.isin(vis, (0, 1)).all():
            raise ValueError("visible must be boolean (or 0/1)")
        vis = vis.astype(bool)
    if not np.isfinite(q[vis]).all():
        raise ValueError("quality must be finite wherever visible is true")
    if vis.any() and np.abs(q[vis]).max() > _MAX_QUALITY:
        raise ValueError(f"quality must lie in [-{_MAX_QUALITY:g}, {_MAX_QUALITY:g}] (view qualities are in [0, 1])")
    if isinstance(slack, bool) or int(slack) != slack or slack < 0:
        raise ValueError(f"slack must be a non-negative integer, got {slack!r}")
    if not time_limit_s > 0:
        raise ValueError(f"time_limit_s must be > 0, got {time_limit_s!r}")
    if solver not in ("highs", "cvxpy"):
        raise ValueError(f"solver must be 'highs' or 'cvxpy', got {solver!r}")
    if not 0 <= mip_rel_gap < 1:
        raise ValueError(f"mip_rel_gap must be in [0, 1), got {mip_rel_gap!r}")
    return vis, q


def _assign(vis: np.ndarray, q: np.ndarray, frames: np.ndarray) -> tuple[np.ndarray, float]:
    """Each fragment's best selected visible frame (ties: lowest index) and the objective."""
    sub = np.where(vis[frames], q[frames], -np.inf)
    best = np.argmax(sub, axis=0)  # frames are sorted, so ties go to the lowest index
    values = sub[best, np.arange(vis.shape[1])]
    if not np.isfinite(values).all():
        raise AssertionError("frame selection left a fragment uncovered")  # a bug, never input
    return frames[best], float(values.sum())


def _pad(vis: np.ndarray, q: np.ndarray, frames: ArrayLike, p: int) -> np.ndarray:
    """Add unselected useful frames (largest summed quality first) until there are ``p``."""
    chosen = np.unique(np.asarray(frames, dtype=np.int64))
    if chosen.size >= p:
        return chosen
    score = np.where(vis, q, 0.0).sum(axis=1)
    score[~vis.any(axis=1)] = -np.inf
    score[chosen] = -np.inf
    extra = np.argsort(-score, kind="stable")[: p - chosen.size]
    return np.sort(np.concatenate([chosen, extra]))


# --------------------------------------------------------------------------- reduced problem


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


# --------------------------------------------------------------------------- heuristics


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
    """Best-improvement 1-swap local search on a boolean row selection of size ``core.p``."""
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
        after = np.where(order[0][None, :] == np.arange(inside.size)[:, None], best2[None, :], best1[None, :])
        # delta[a, b]: change of the objective when inside[a] leaves and outside[b] enters.
        delta = (np.maximum(after[:, None, :], M[outside][None, :, :]) - best1) @ w
        delta += lin[outside][None, :] - lin[inside][:, None]
        a, b = np.unravel_index(int(np.argmax(delta)), delta.shape)
        if delta[a, b] <= 1e-12 * max(1.0, float(np.abs(w @ best1))):
            break
        sel[inside[a]] = False
        sel[outside[b]] = True
    return sel


@dataclass(frozen=True)
class _TimeDP:
    """Results of the dynamic programmes over frames in time order (see :func:`_time_dp`)."""

    frames: np.ndarray | None  # heuristic selection (sorted frame indices), None if none found
    upper: float  # upper bound on eq. (2)
    upper_with: np.ndarray  # (n,) upper bound on eq. (2) among selections containing each frame


def _time_dp(vis: np.ndarray, q: np.ndarray, p: int) -> _TimeDP:
    """Heuristic selection and upper bounds from dynamic programmes over frames in time order.

    For a selection ``S`` sorted in time, every fragment is charged to the consecutive pair
    ``s ≤ peak < s'`` of selected frames around its best view ``peak`` (a virtual frame before
    the first and after the last). Valued pairwise, the objective becomes a sum over
    consecutive pairs, which a dynamic programme maximises exactly in ``O(p·n²)``:

    * *lower* value: the better of ``q_s`` and ``q_s'`` (−∞ when it sees neither). Exact for a
      fragment visible in one contiguous run with unimodal quality (an object drifting through
      the image), an under-estimate otherwise; its optimum is the heuristic start.
    * *upper* value: additionally the best view before ``s`` and after ``s'``, which any
      selected frame beyond the pair can at most reach (−∞ only when all views lie strictly
      between the pair, i.e. ``S`` misses the fragment). This over-estimates eq. (2) for every
      selection, for any visibility pattern, so its optimum is an upper bound; a forward and a
      backward pass give the bound with each frame forced into the selection.
    """
    n, m = vis.shape
    big = -1.0e9  # "not visible"; any pair charged with it is infeasible
    qv = np.where(vis, q, big)
    peak = np.argmax(qv, axis=0)
    none = np.full((1, m), big)
    upto = np.maximum.accumulate(qv, axis=0)  # best view at or before each frame
    from_ = np.maximum.accumulate(qv[::-1], axis=0)[::-1]  # best view at or after each frame
    q_prev = np.vstack([none, qv])  # [a]: view at s = a − 1 (a = 0: virtual first)
    q_next = np.vstack([qv, none])  # [t]: view at s' = t (t = n: virtual last)
    before = np.vstack([none, none, upto[:-1]])  # [a]: best view strictly before s = a − 1
    after = np.vstack([from_[1:], none, none])  # [t]: best view strictly after s' = t
    # w[a, t]: value of the fragments charged to the pair (s = a − 1, s' = t). A fragment with
    # peak π is charged to the pairs a ≤ π + 1, t ≥ π + 1: one block per distinct peak.
    w_low = np.zeros((n + 1, n + 1))
    w_up = np.zeros((n + 1, n + 1))
    for pk in np.unique(peak):
        cols = np.flatnonzero(peak == pk)
        a = slice(0, pk + 2)
        t = slice(pk + 1, n + 1)
        pair = np.maximum(q_prev[a, cols][:, None, :], q_next[t, cols][None, :, :])
        up = np.maximum(pair, np.maximum(before[a, cols][:, None, :], after[t, cols][None, :, :]))
        w_low[a, t] += pair.sum(axis=2)
        w_up[a, t] += up.sum(axis=2)
    valid = np.arange(n + 1)[:, None] <= np.arange(n + 1)[None, :]  # s = a − 1 < t
    w_low = np.where(valid & (w_low > big / 2), w_low, -np.inf)
    w_up = np.where(valid & (w_up > big / 2), w_up, -np.inf)

    # w[1:, :n][s, t] is the pair (s, t) of real frames; it is −∞ unless s < t.
    def forward(w: np.ndarray, keep_back: bool) -> tuple[list[np.ndarray], np.ndarray]:
        f = [w[0, :n]]  # f[k − 1][t]: best with k frames, the last at t (fragments with peak < t)
        back = np.zeros((p + 1, n), dtype=np.int64)
        for k in range(2, p + 1):
            cand = f[-1][:, None] + w[1:, :n]
            if keep_back:
                back[k] = np.argmax(cand, axis=0)
                f.append(cand[back[k], np.arange(n)])
            else:
                f.append(cand.max(axis=0))
        return f, back

    f_low, back = forward(w_low, keep_back=True)
    final = f_low[-1] + w_low[1:, n]
    frames = None
    last = int(np.argmax(final))
    if np.isfinite(final[last]):
        chosen = [last]
        for k in range(p, 1, -1):
            last = int(back[k, last])
            chosen.append(last)
        frames = np.sort(np.asarray(chosen, dtype=np.int64))
    f_up, _ = forward(w_up, keep_back=False)
    g_up = [w_up[1:, n]]  # g_up[k − 1][s]: best with k frames, the first at s (peak ≥ s)
    for _ in range(2, p + 1):
        g_up.append((w_up[1:, :n] + g_up[-1][None, :]).max(axis=1))
    upper_with = np.full(n, -np.inf)
    for k in range(1, p + 1):
        upper_with = np.maximum(upper_with, f_up[k - 1] + g_up[p - k])
    return _TimeDP(frames=frames, upper=float(upper_with.max()), upper_with=upper_with)


# --------------------------------------------------------------------------- LP / MIP (HiGHS)


def _lagrangian_bound(core: _Core, lam: np.ndarray) -> tuple[float, np.ndarray]:
    """Upper bound from multipliers ``lam`` of the assignment rows, and the row scores ρ.

    Relaxing ``Σ_i y_ij (=|≤) 1`` with ``w_j λ_j`` (``λ_j ≥ 0`` for served columns) leaves
    ``Σ_j w_j λ_j + max_{|S|=p} Σ_{i∈S} ρ_i`` with ``ρ_i = linear_i + Σ_j w_j max(0, M_ij − λ_j)``:
    an upper bound for *any* such ``λ``, equal to the LP bound at the LP's duals.
    """
    lam = np.where(core.base >= 0, np.maximum(lam, 0.0), np.maximum(lam, _NEG / 2))
    rho = core.linear + np.maximum(core.M - lam[None, :], 0.0) @ core.weight
    top = np.sort(rho)[::-1][: core.p].sum()
    return core.const + float(core.weight @ lam) + float(top), rho


_BANNER_LOCK = threading.Lock()
_banner_shown = False


def _new_highs() -> Any:
    """A ``highspy.Highs`` without the copyright banner HiGHS prints on stdout once per process.

    The banner comes from the C++ constructor before any option can be set; it would land in
    the middle of the CLI's output (and in piped JSON), so the first construction runs with
    file descriptor 1 pointed at /dev/null.
    """
    global _banner_shown
    import highspy

    with _BANNER_LOCK:
        if _banner_shown:
            return highspy.Highs()
        _banner_shown = True
        try:
            sys.stdout.flush()
            saved = os.dup(1)
        except (OSError, ValueError, AttributeError):
            return highspy.Highs()
        try:
            with open(os.devnull, "w") as devnull:
                os.dup2(devnull.fileno(), 1)
                return highspy.Highs()
        finally:
            os.dup2(saved, 1)
            os.close(saved)


class _FacilityModel:
    """Disaggregated facility-location model of a core (``y_e ≤ x_i`` per entry ``e = (i, j)``).

    Columns: ``x`` (one per core row; binary in the MIP), ``y`` (one per entry that can
    matter; continuous, since with ``x`` integral the assignment LP is integral) and, when
    ``floor`` is given, a fallback ``z_j`` worth ``floor_j`` for every column with a finite
    floor, whose entries at or below the floor are dropped. Rows: cardinality ``Σ x = p``;
    per core column ``Σ_e y_e + z_j = 1`` (must be covered) or ``≤ 1`` (served); per entry
    ``y_e − x_i ≤ 0``.

    With a floor the model is a *relaxation* (any assignment worth at most the floor can use
    the fallback instead), so its LP still bounds eq. (2) from above; it is exact when the
    floor lies below the LP-optimal multiplier of every column, e.g. the second-best value
    among the incumbent's frames, and is much smaller than the full model.
    """

    def __init__(self, core: _Core, floor: np.ndarray | None = None) -> None:
        import highspy

        self.core = core
        c, k = core.M.shape
        entry = np.where(core.base[None, :] < 0, core.M > _NEG / 2, core.M > _TOL)
        if floor is not None:
            has = np.isfinite(floor)
            entry &= ~has[None, :] | (core.M > np.where(has, floor, 0.0)[None, :])
            zj = np.flatnonzero(has & ((core.base < 0) | (floor > _TOL)))
        else:
            zj = np.zeros(0, dtype=np.int64)
        ei, ej = np.nonzero(entry)
        self.ei, self.ej = ei, ej
        ne, nz = ei.size, zj.size
        n_col, n_row = c + ne + nz, 1 + k + ne
        ye = c + np.arange(ne)
        link = 1 + k + np.arange(ne)
        rows = np.concatenate([np.zeros(c, dtype=np.int64), 1 + ej, link, link, 1 + zj])
        cols = np.concatenate([np.arange(c), ye, ye, ei, c + ne + np.arange(nz)])
        vals = np.concatenate([np.ones(c), np.ones(ne), np.ones(ne), -np.ones(ne), np.ones(nz)])
        order = np.lexsort((rows, cols))
        z_cost = core.weight[zj] * floor[zj] if floor is not None else np.zeros(0)
        lp = highspy.HighsLp()
        lp.num_col_ = n_col
        lp.num_row_ = n_row
        lp.col_cost_ = np.concatenate([core.linear, core.weight[ej] * core.M[ei, ej], z_cost])
        lp.col_lower_ = np.zeros(n_col)
        lp.col_upper_ = np.ones(n_col)
        lp.row_lower_ = np.concatenate([[float(core.p)], np.where(core.base < 0, 1.0, -np.inf), np.full(ne, -np.inf)])
        lp.row_upper_ = np.concatenate([[float(core.p)], np.ones(k), np.zeros(ne)])
        lp.offset_ = float(core.const)
        lp.sense_ = highspy.ObjSense.kMaximize
        lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
        lp.a_matrix_.start_ = np.searchsorted(cols[order], np.arange(n_col + 1)).astype(np.int32)
        lp.a_matrix_.index_ = rows[order].astype(np.int32)
        lp.a_matrix_.value_ = vals[order]
        lp.a_matrix_.num_col_ = n_col
        lp.a_matrix_.num_row_ = n_row
        self.lp = lp
        self.n_col = n_col
        self.n_y = ne

    def _highs(self, threads: int, time_limit_s: float) -> Any:
        h = _new_highs()
        h.setOptionValue("output_flag", False)
        h.setOptionValue("threads", int(threads))
        h.setOptionValue("time_limit", float(max(time_limit_s, 1e-3)))
        return h

    def solve_lp(self, threads: int, time_limit_s: float) -> tuple[np.ndarray, np.ndarray] | None:
        """LP relaxation: (x, λ) with λ the assignment-row duals per unit weight, or None."""
        import highspy

        h = self._highs(threads, time_limit_s)
        h.setOptionValue("presolve", "off")  # faster on these small, already reduced models
        h.passModel(self.lp)
        h.run()
        if h.getModelStatus() != highspy.HighsModelStatus.kOptimal:
            return None
        sol = h.getSolution()
        c, k = self.core.M.shape
        x = np.asarray(sol.col_value[:c])
        lam = np.asarray(sol.row_dual[1 : 1 + k]) / self.core.weight
        return x, lam

    def solve_mip(
        self,
        start: np.ndarray,
        fixed0: np.ndarray,
        fixed1: np.ndarray,
        threads: int,
        time_limit_s: float,
        mip_rel_gap: float,
    ) -> tuple[np.ndarray | None, float, bool, int]:
        """Branch and bound: (selection or None, dual bound, proved optimal, nodes)."""
        import highspy

        core = self.core
        c = core.M.shape[0]
        h = self._highs(threads, time_limit_s)
        h.setOptionValue("mip_rel_gap", float(mip_rel_gap))
        h.setOptionValue("mip_abs_gap", 1e-9)
        if self.n_col != c + self.n_y:
            raise AssertionError("the MIP needs the model without floors")  # a bug, never input
        self.lp.integrality_ = [highspy.HighsVarType.kInteger] * c + [highspy.HighsVarType.kContinuous] * self.n_y
        lower = np.zeros(self.n_col)
        upper = np.ones(self.n_col)
        lower[:c][fixed1] = 1.0
        upper[:c][fixed0] = 0.0
        self.lp.col_lower_ = lower
        self.lp.col_upper_ = upper
        h.passModel(self.lp)
        # MIP start: x and every column's best selected entry.
        ms = np.where(start[self.ei], core.M[self.ei, self.ej], -np.inf)
        best = np.full(core.M.shape[1], -np.inf)
        np.maximum.at(best, self.ej, ms)
        y0 = np.isfinite(ms) & (ms == best[self.ej])
        first = np.zeros_like(y0)
        seen = np.zeros(core.M.shape[1], dtype=bool)
        for e in np.flatnonzero(y0):  # one entry per column even under ties
            if not seen[self.ej[e]]:
                seen[self.ej[e]] = True
                first[e] = True
        sol = highspy.HighsSolution()
        sol.col_value = list(np.concatenate([start.astype(np.float64), first.astype(np.float64)]))
        sol.value_valid = True
        h.setSolution(sol)
        h.run()
        info = h.getInfo()
        optimal = h.getModelStatus() == highspy.HighsModelStatus.kOptimal
        bound = float(info.mip_dual_bound)
        sel = None
        if int(info.primal_solution_status) == 2:  # feasible solution available
            x = np.asarray(h.getSolution().col_value[:c])
            sel = np.zeros(c, dtype=bool)
            sel[np.argsort(-x, kind="stable")[: core.p]] = True
        return sel, (bound if np.isfinite(bound) else np.inf), optimal, int(info.mip_node_count)


def _floors(core: _Core, sel: np.ndarray) -> np.ndarray:
    """Per column the second-best value among the selected rows and the base (NaN if none).

    At an LP optimum that contains the selection, no column's multiplier lies below it.
    """
    stack = np.vstack([np.where(sel[:, None], core.M, _NEG), core.base[None, :]])
    second = np.sort(stack, axis=0)[-2] if stack.shape[0] >= 2 else np.full(core.M.shape[1], _NEG)
    return np.where(second > _NEG / 2, second, np.nan)


def _solve_highs(
    vis: np.ndarray,
    q: np.ndarray,
    cover: list[int],
    p: int,
    time_limit_s: float,
    mip_rel_gap: float,
    threads: int,
    t_start: float,
    finish: Callable[..., FrameSelection],
) -> FrameSelection:
    core = _reduce(vis, q, p)
    stats = ReductionStats(
        n_forced_frames=int(core.forced.size),
        n_dominated_frames=core.n_dominated,
        n_core_frames=int(core.frames.size),
        n_core_fragments=int(core.M.shape[1]),
    )
    if core.p <= 0 or core.frames.size <= core.p:  # nothing left to choose
        chosen = core.forced if core.p <= 0 else np.concatenate([core.forced, core.frames])
        # Every remaining frame is selected, so the selection is optimal: its bound is itself.
        return finish(_pad(vis, q, chosen, p), "optimal", -np.inf, "reduction", reduction=stats)

    def good_enough(value: float, bound: float) -> bool:
        return bound - value <= mip_rel_gap * max(abs(value), 1e-12) + 1e-9

    # Incumbent: local search from the time-order programme's selection (and from the greedy
    # cover when that programme is far from its own upper bound, i.e. the data are not the
    # drifting-object kind it is built for).
    dp = _time_dp(vis, q, p)
    bound = min(core.best_bound(), dp.upper)
    sel, inc = np.zeros(core.frames.size, dtype=bool), -np.inf
    starts = [] if dp.frames is None else [core.rows_of(dp.frames)]
    for i, start in enumerate([*starts, core.rows_of(cover)]):
        if i > 0 and inc >= bound - 0.01 * abs(bound):
            break
        cand = _local_search(core, _fill(core, start))
        if core.value(cand) > inc:
            sel, inc = cand, core.value(cand)
    info: dict[str, Any] = {"reduction": stats, "incumbent_objective": inc}
    if good_enough(inc, bound):
        return finish(np.concatenate([core.forced, core.frames[sel]]), "optimal", bound, "bound", **info)

    # Frames that cannot be in any selection better than the incumbent (by the programme's
    # bound with the frame forced in) leave the problem; ``pruned`` bounds what they cut off.
    cutoff = inc + mip_rel_gap * max(abs(inc), 1e-12)
    row_bound = dp.upper_with[core.frames]
    drop = ~sel & (row_bound < cutoff)
    pruned = float(row_bound[drop].max(initial=-np.inf))
    sub = core.subset(~drop)
    sel = sel[~drop]

    def frames_of(rows: np.ndarray) -> np.ndarray:
        return np.concatenate([core.forced, sub.frames[rows]])

    info["reduction"] = dataclasses.replace(stats, n_bounded_out_frames=int(drop.sum()))
    if sub.frames.size <= sub.p:  # only the incumbent's frames are left
        return finish(frames_of(sel), "optimal", max(inc, pruned), "bound", **info)

    t_solve = time.perf_counter()
    relaxed = _FacilityModel(sub, floor=_floors(sub, sel)).solve_lp(threads, time_limit_s - (t_solve - t_start))
    solve_time = time.perf_counter() - t_solve
    if relaxed is None:  # out of time (or numerical trouble): the incumbent with the bound so far
        return finish(frames_of(sel), "time_limit", bound, "lp", solve_time_s=solve_time, **info)
    x_lp, lam = relaxed
    lp_bound, rho = _lagrangian_bound(sub, lam)
    bound = min(bound, max(lp_bound, pruned))
    if not good_enough(inc, bound):  # the relaxation's largest x values seed another search
        cand = np.zeros(sub.frames.size, dtype=bool)
        cand[np.argsort(-x_lp, kind="stable")[: sub.p]] = True
        cand = _local_search(sub, cand)
        if sub.value(cand) > inc:
            sel, inc = cand, sub.value(cand)
    if good_enough(inc, bound):
        return finish(frames_of(sel), "optimal", bound, "lp", solve_time_s=solve_time, **info)

    # Lagrangian reduced-cost fixing with the LP multipliers, then branch and bound.
    cutoff = inc + mip_rel_gap * max(abs(inc), 1e-12)
    top = np.sort(rho)[::-1]
    in_top = np.zeros(rho.size, dtype=bool)
    in_top[np.argsort(-rho, kind="stable")[: sub.p]] = True
    bound_if_in = lp_bound - top[sub.p - 1] + rho  # rows outside the top p, forced in
    bound_if_out = lp_bound - rho + (top[sub.p] if rho.size > sub.p else -np.inf)  # rows inside, left out
    fixed0 = ~in_top & ~sel & (bound_if_in < cutoff)
    fixed1 = in_top & sel & (bound_if_out < cutoff)
    pruned = max(pruned, float(np.concatenate([bound_if_in[fixed0], bound_if_out[fixed1]]).max(initial=-np.inf)))
    t_mip = time.perf_counter()
    sel_mip, mip_bound, optimal, nodes = _FacilityModel(sub).solve_mip(
        sel, fixed0, fixed1, threads, time_limit_s - (t_mip - t_start), mip_rel_gap
    )
    solve_time += time.perf_counter() - t_mip
    if sel_mip is not None and sub.value(sel_mip) > inc:
        sel, inc = sel_mip, sub.value(sel_mip)
    bound = min(bound, max(mip_bound, pruned))
    status: Status = "optimal" if optimal or good_enough(inc, bound) else "time_limit"
    return finish(frames_of(sel), status, bound, "mip", solve_time_s=solve_time, mip_nodes=nodes, **info)


# --------------------------------------------------------------------------- cvxpy route


def _solve_cvxpy(
    vis: np.ndarray,
    q: np.ndarray,
    cover: list[int],
    p: int,
    time_limit_s: float,
    mip_rel_gap: float,
    t_start: float,
    finish: Callable[..., FrameSelection],
) -> FrameSelection:
    """The authors' plain model of eq. (2), every (frame, fragment) pair a boolean."""
    import cvxpy as cp

    _new_highs()  # cvxpy builds its own Highs: take the once-per-process banner out of stdout first

    n, m = vis.shape
    x = cp.Variable(n, boolean=True)
    y = cp.Variable((n, m), boolean=True)
    constraints = [
        cp.sum(x) == p,
        cp.sum(y, axis=0) == 1,
        y <= cp.reshape(x, (n, 1), order="F") @ np.ones((1, m)),
        y <= vis.astype(np.float64),
    ]
    problem = cp.Problem(cp.Maximize(cp.sum(cp.multiply(q, y))), constraints)
    remaining = max(time_limit_s - (time.perf_counter() - t_start), 1e-3)
    t_solve = time.perf_counter()
    try:
        with warnings.catch_warnings():  # "solution may be inaccurate" on a time limit: reported via status
            warnings.simplefilter("ignore", UserWarning)
            problem.solve(solver=cp.HIGHS, time_limit=remaining, threads=1, mip_rel_gap=mip_rel_gap)
    except cp.error.SolverError:
        pass
    solve_time = time.perf_counter() - t_solve
    stats = problem.solver_stats.extra_stats if problem.solver_stats is not None else None
    dual = getattr(stats, "mip_dual_bound", None)
    bound = -float(dual) if dual is not None and np.isfinite(dual) else np.inf  # cvxpy minimises −f
    optimal = problem.status == cp.OPTIMAL
    frames = None
    if x.value is not None:
        frames = np.sort(np.argsort(-np.asarray(x.value), kind="stable")[:p])
        if not vis[frames].any(axis=0).all():
            frames = None
    if frames is None:  # no solution within the limit: fall back to the greedy cover
        frames = _pad(vis, q, cover, p)
        optimal = False
    nodes = int(getattr(stats, "mip_node_count", 0) or 0)
    return finish(
        frames, "optimal" if optimal else "time_limit", bound, "cvxpy", solve_time_s=solve_time, mip_nodes=nodes
    )
