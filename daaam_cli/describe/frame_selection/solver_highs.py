"""The default ``"highs"`` back end: :func:`_solve_highs` runs reductions, incumbent
heuristics, time-order bounds and then either (``anytime``) the smoothed Lagrangian dual until
the budget is spent, or (exact) the LP bound with Lagrangian reduced-cost fixing and, when still
needed, a HiGHS branch and bound; :class:`_FacilityModel` builds the disaggregated
facility-location LP / MIP for highspy; :func:`_new_highs` creates ``highspy.Highs`` instances
without HiGHS's once-per-process banner on stdout (also used by the cvxpy back end).
"""

from __future__ import annotations

import dataclasses
import os
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from daaam_cli.describe.frame_selection.bounds import _floors, _lagrangian_bound, _time_dp
from daaam_cli.describe.frame_selection.dual import LagrangianDual
from daaam_cli.describe.frame_selection.problem import _NEG, _TOL, FrameSelection, ReductionStats, Status, _pad
from daaam_cli.describe.frame_selection.reduction import _Core, _reduce
from daaam_cli.describe.frame_selection.search import _fill, _local_search

_ANYTIME_CHECKPOINTS = 4
_ANYTIME_CHECKPOINT_ITERATIONS = 20
"""The anytime mode's Lagrangian heuristic: every 20 dual iterations, 4 times (counts, never
times), the top-ρ rows at the best multipliers seed a local search."""

_ANYTIME_SHARE = 0.9
"""Share of an anytime budget the dual may run to (the rest covers the assignment and result)."""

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
        if np.isfinite(time_limit_s):  # HiGHS's own default is no limit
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
    anytime: bool = False,
) -> FrameSelection:
    """Eq. (2) on the reduced core. ``anytime``: the selection is the heuristic incumbent (a
    deterministic function of the input), and what is left of ``time_limit_s`` goes to the
    Lagrangian dual, which only certifies it; otherwise LP, fixing and branch and bound run
    until the incumbent is proved optimal or the limit is hit.
    """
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

    def cutoff_of(value: float) -> float:  # what a bound must beat to matter against an incumbent
        return value + mip_rel_gap * max(abs(value), 1e-12)

    # Incumbent: local search from the time-order programme's selection (and, in the exact
    # mode, from the greedy cover when that programme is far from its own upper bound, i.e.
    # the data are not the drifting-object kind it is built for).
    dp = _time_dp(vis, q, p)
    bound = min(core.best_bound(), dp.upper)
    sel, inc = np.zeros(core.frames.size, dtype=bool), -np.inf
    starts = [] if dp.frames is None else [core.rows_of(dp.frames)]
    if not (anytime and starts):  # the anytime mode spends its budget on the bound instead
        starts.append(core.rows_of(cover))
    for i, start in enumerate(starts):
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
    cutoff = cutoff_of(inc)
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

    if anytime:
        # A fixed number of dual iterations (never a time: the selection must not depend on the
        # machine) whose top-ρ rows seed more local searches; then the rest of the budget
        # certifies the incumbent.
        t_solve = time.perf_counter()
        lam0 = np.maximum(sub.base, sub.M[sel].max(axis=0, initial=_NEG))  # the incumbent's column values
        dual = LagrangianDual(sub, lam0)
        tried: set[bytes] = set()
        for _ in range(_ANYTIME_CHECKPOINTS):
            dual.run(target=cutoff, max_iterations=_ANYTIME_CHECKPOINT_ITERATIONS)
            top = dual.top_rows()
            if top.tobytes() in tried:
                continue
            tried.add(top.tobytes())
            cand = _local_search(sub, top)
            if sub.value(cand) > inc:
                sel, inc = cand, sub.value(cand)
                cutoff = cutoff_of(inc)
        dual.run(deadline=t_start + _ANYTIME_SHARE * time_limit_s, target=cutoff)
        bound = min(bound, max(dual.bound, pruned))
        status: Status = "optimal" if good_enough(inc, bound) else "time_limit"
        return finish(
            frames_of(sel), status, bound, "lagrangian", solve_time_s=time.perf_counter() - t_solve,
            dual_iterations=dual.iterations, **info,
        )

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
    cutoff = cutoff_of(inc)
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
    status = "optimal" if optimal or good_enough(inc, bound) else "time_limit"
    return finish(frames_of(sel), status, bound, "mip", solve_time_s=solve_time, mip_nodes=nodes, **info)
