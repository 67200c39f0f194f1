"""Problem definition shared by every part of frame selection: the ``Solver`` and ``Status``
literals, the numeric sentinels of the reduced problem (``_NEG``, ``_TOL``, ``_MAX_QUALITY``),
the result types :class:`FrameSelection` and :class:`ReductionStats`, input validation
(:func:`_validate`) and the two helpers on the original visibility/quality matrices that turn a
set of frames into a feasible answer: :func:`_assign` (each fragment's best selected frame and
the objective) and :func:`_pad` (top a selection up to ``p`` frames).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

Solver = Literal["highs", "cvxpy"]
Mode = Literal["anytime", "exact"]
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
    bound), ``bound`` (incumbent met the every-fragment-at-its-best bound), ``lagrangian``
    (anytime mode: the incumbent, certified by the Lagrangian dual), ``reduction`` (nothing
    left to choose after the reductions), ``cvxpy`` or ``trivial``."""
    time_s: float
    """Wall time of the whole call, seconds."""
    solve_time_s: float = 0.0
    """Wall time inside HiGHS (LP and MIP; cvxpy's solve call for that route), seconds."""
    incumbent_objective: float = float("nan")
    """Objective of the heuristic incumbent before any LP / MIP."""
    mip_nodes: int = 0
    """Branch-and-bound nodes (0 when no MIP was run)."""
    dual_iterations: int = 0
    """L-BFGS iterations of the anytime Lagrangian dual (0 when it did not run)."""
    reduction: ReductionStats = field(default_factory=ReductionStats)

    @property
    def used_frames(self) -> np.ndarray:
        """Sorted frames with at least one fragment assigned (the images the describer gets)."""
        return np.unique(self.assignment[self.assignment >= 0])


def _validate(
    visible: ArrayLike,
    quality: ArrayLike,
    slack: int,
    time_limit_s: float,
    solver: str,
    mip_rel_gap: float,
    mode: str = "exact",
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
    if mode not in ("anytime", "exact"):
        raise ValueError(f"mode must be 'anytime' or 'exact', got {mode!r}")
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
