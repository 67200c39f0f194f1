"""Upper bounds on eq. (2) (and the heuristic start that comes with one): the time-order
dynamic programmes :func:`_time_dp` (a starting selection, an upper bound, and the bound with
each frame forced in, returned as :class:`_TimeDP`), the Lagrangian bound
:func:`_lagrangian_bound` from assignment-row multipliers (the LP bound at the LP duals, with
the row scores used for reduced-cost fixing), and :func:`_floors`, the per-column second-best
selected value that lets the LP model drop entries around an incumbent.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from daaam_cli.describe.frame_selection.problem import _NEG
from daaam_cli.describe.frame_selection.reduction import _Core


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


def _floors(core: _Core, sel: np.ndarray) -> np.ndarray:
    """Per column the second-best value among the selected rows and the base (NaN if none).

    At an LP optimum that contains the selection, no column's multiplier lies below it.
    """
    stack = np.vstack([np.where(sel[:, None], core.M, _NEG), core.base[None, :]])
    second = np.sort(stack, axis=0)[-2] if stack.shape[0] >= 2 else np.full(core.M.shape[1], _NEG)
    return np.where(second > _NEG / 2, second, np.nan)
