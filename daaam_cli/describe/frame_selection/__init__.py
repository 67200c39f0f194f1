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

The **anytime** mode (``mode="anytime"``, the describe stage's default at 50 ms per window)
runs the reductions, the time-order programme and its local search (the incumbent: a
deterministic function of the window, so every machine selects the same frames), then spends
the rest of its budget on :class:`~daaam_cli.describe.frame_selection.dual.LagrangianDual`
(whose top-ρ rows after fixed iteration counts also seed local searches):
the Lagrangian dual of the core, Huber-smoothed and minimised by L-BFGS with continuation,
which reaches the LP relaxation's value in milliseconds where HiGHS's simplex needs tens; the
best exact dual value met is the certified bound, so the call can stop at any moment.

The ``"cvxpy"`` route is the authors' plain formulation of eq. (2) (boolean ``x`` and ``y``
over all frames × fragments, ``y ≤ x``, ``y ≤ v``) through cvxpy + HiGHS, kept as an option
and as the benchmark baseline.
"""

from daaam_cli.describe.frame_selection.bounds import _lagrangian_bound as _lagrangian_bound
from daaam_cli.describe.frame_selection.bounds import _time_dp as _time_dp
from daaam_cli.describe.frame_selection.problem import FrameSelection, ReductionStats, Solver, Status
from daaam_cli.describe.frame_selection.reduction import _reduce as _reduce
from daaam_cli.describe.frame_selection.search import greedy_set_cover
from daaam_cli.describe.frame_selection.selection import select_frames

__all__ = ["FrameSelection", "ReductionStats", "Solver", "Status", "greedy_set_cover", "select_frames"]
