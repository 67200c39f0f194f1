"""The ``"cvxpy"`` back end: :func:`_solve_cvxpy`, the authors' plain model of eq. (2) (boolean
``x`` and ``y`` over all frames × fragments) through cvxpy + HiGHS, kept as an option and as
the benchmark baseline; it falls back to the padded greedy cover when no solution is found.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable

import numpy as np

from daaam_cli.describe.frame_selection.problem import FrameSelection, _pad
from daaam_cli.describe.frame_selection.solver_highs import _new_highs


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
    limit = {"time_limit": remaining} if np.isfinite(remaining) else {}
    t_solve = time.perf_counter()
    try:
        with warnings.catch_warnings():  # "solution may be inaccurate" on a time limit: reported via status
            warnings.simplefilter("ignore", UserWarning)
            problem.solve(solver=cp.HIGHS, threads=1, mip_rel_gap=mip_rel_gap, **limit)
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
