"""The public entry point :func:`select_frames`: validates the input, drops fragments visible
nowhere, computes the greedy cover and ``p = K* + ε``, handles the trivial cases and hands the
rest to the chosen solver back end, whose answer is turned into a :class:`FrameSelection` by
the shared ``finish`` closure (assignment, objective, certified bound and gap).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from daaam_cli.describe.frame_selection.problem import FrameSelection, Mode, Solver, Status, _assign, _validate
from daaam_cli.describe.frame_selection.search import greedy_set_cover
from daaam_cli.describe.frame_selection.solver_cvxpy import _solve_cvxpy
from daaam_cli.describe.frame_selection.solver_highs import _solve_highs

ANYTIME_BUDGET_S = 0.05
"""Default budget of an anytime selection: what one window may take in a 10 Hz realtime mode."""


def select_frames(
    visible: ArrayLike,
    quality: ArrayLike,
    slack: int = 1,
    *,
    mode: Mode = "exact",
    time_limit_s: float | None = None,
    solver: Solver = "highs",
    mip_rel_gap: float = 1.0e-6,
    threads: int = 1,
) -> FrameSelection:
    """Select ``K* + slack`` prompt frames of a window and assign each fragment to one of them.

    ``visible``: (n_frames, n_fragments) bool, ``visible[i, j]`` iff fragment ``j`` is seen in
    frame ``i``. ``quality``: (n_frames, n_fragments) float view quality (normally in [0, 1],
    see :mod:`daaam_cli.describe.quality`); entries where ``visible`` is false are ignored.
    ``slack``: ε ≥ 0 of eq. (2). ``mode``: ``"exact"`` proves the optimum (within
    ``mip_rel_gap``) however long it takes unless ``time_limit_s`` stops it; ``"anytime"``
    returns within ``time_limit_s`` (default :data:`ANYTIME_BUDGET_S`, what a 10 Hz realtime
    mode can afford): the selection is the heuristic incumbent, the same on any machine, and
    the rest of the budget goes to a Lagrangian dual that certifies its gap (``gap``, as tight
    as the LP relaxation when the budget allows). ``time_limit_s``: budget of the whole call;
    what the reductions and heuristics leave goes to the solver. ``solver``: ``"highs"`` (reductions,
    heuristics, LP bound and HiGHS branch and bound through highspy; the default) or
    ``"cvxpy"`` (the authors' plain model through cvxpy + HiGHS). ``mip_rel_gap``: relative
    gap at which a solution counts as optimal. ``threads``: HiGHS threads (1 is fastest on
    small, shared machines).

    The result is always feasible: every visible fragment is assigned to exactly one selected
    frame in which it is visible, and ``len(frames) == n_target``.
    """
    t_start = time.perf_counter()
    if time_limit_s is None:
        time_limit_s = ANYTIME_BUDGET_S if mode == "anytime" else float("inf")
    vis, q = _validate(visible, quality, slack, time_limit_s, solver, mip_rel_gap, mode)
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
    return _solve_highs(vis_a, q_a, cover, p, time_limit_s, mip_rel_gap, threads, t_start, finish, mode == "anytime")
