"""The anytime upper bound on eq. (2): :class:`LagrangianDual` minimises the Lagrangian dual of
a reduced core problem, which equals the LP relaxation's value, to a certified bound within a
deadline (milliseconds on a 90 × 150 window, where HiGHS's simplex takes tens).

Relaxing every column's assignment row with multiplier ``λ_j`` (see
:func:`~daaam_cli.describe.frame_selection.bounds._lagrangian_bound`) and writing the ``p``
largest row scores as ``min_θ pθ + Σ_i max(0, ρ_i − θ)`` gives the convex, piecewise-linear

    ``D(λ, θ) = const + Σ_j w_j λ_j + pθ + Σ_i max(0, linear_i + Σ_j w_j max(0, M_ij − λ_j) − θ)``

whose minimum is the LP bound and whose every value at the optimal θ is a valid upper bound.
Both ``max(0, ·)`` are replaced by their Huber smoothing of width τ (a differentiable
over-estimate), minimised by L-BFGS, with τ shrunk by continuation; the exact dual is
evaluated at every iterate and the smallest value is the bound returned, so stopping at any
moment leaves a valid certificate.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator

import numpy as np

from daaam_cli.describe.frame_selection.problem import _NEG, _TOL
from daaam_cli.describe.frame_selection.reduction import _Core

_MEMORY = 8  # L-BFGS correction pairs
_STAGE_ITERATIONS = 60  # most L-BFGS iterations per smoothing width
_STAGE_CONVERGED = 1.0e-7  # relative decrease per iteration below which a width is done (3 in a row)
_TAU_START = 0.05  # first smoothing width, relative to the largest entry
_TAU_SHRINK = 0.2
_TAU_END = 1.0e-6  # relative width below which smoothing no longer matters
_STALL = 1.0e-7  # a stage (after the first two) that improves the bound less than this, relatively, ends the search


class _SparseDual:
    """The core problem's entries that can matter, as flat arrays (rows ``ei``, columns ``ej``).

    A served column (base 0, ``λ_j ≥ 0`` without loss) only ever uses its positive gains; a
    column that must be covered uses every row that can serve it.
    """

    def __init__(self, core: _Core) -> None:
        self.core = core
        self.n_rows, self.n_cols = core.M.shape
        self.served = core.base >= 0
        entry = np.where(self.served[None, :], core.M > _TOL, core.M > _NEG / 2)
        self.ei, self.ej = np.nonzero(entry)
        self.value = core.M[self.ei, self.ej]
        self.w_entry = core.weight[self.ej]

    def exact(self, lam: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """The exact dual at ``lam`` (θ at its optimum), the multipliers it used and the row scores."""
        core = self.core
        lam = np.where(self.served, np.maximum(lam, 0.0), lam)
        rho = core.linear + np.bincount(self.ei, self.w_entry * np.maximum(self.value - lam[self.ej], 0.0), self.n_rows)
        top = np.partition(rho, self.n_rows - core.p)[self.n_rows - core.p :].sum()
        return core.const + float(core.weight @ lam) + float(top), lam, rho

    def smoothed(self, z: np.ndarray, tau: float) -> tuple[float, np.ndarray]:
        """Huber-smoothed dual at ``z = (λ, θ)`` and its gradient."""
        core = self.core
        lam, theta = z[:-1], z[-1]
        gains, d_gains = _huber(self.value - lam[self.ej], tau)
        rho = core.linear + np.bincount(self.ei, self.w_entry * gains, self.n_rows)
        excess, x = _huber(rho - theta, tau)
        value = core.const + float(core.weight @ lam) + core.p * theta + float(excess.sum())
        grad = np.empty_like(z)
        grad[:-1] = core.weight - np.bincount(self.ej, self.w_entry * x[self.ei] * d_gains, self.n_cols)
        grad[-1] = core.p - x.sum()
        return value, grad


def _huber(z: np.ndarray, tau: float) -> tuple[np.ndarray, np.ndarray]:
    """Huber smoothing of ``max(0, z)`` with width ``tau`` (≥ it minus τ/2) and its derivative."""
    u = np.clip(z, 0.0, tau)
    return u * (z - 0.5 * u) / tau, u / tau


class LagrangianDual:
    """The smoothed-L-BFGS minimisation of a core's Lagrangian dual, resumable: :meth:`run` goes
    on from where the last call stopped.

    ``lam0``: starting multipliers, e.g. each column's value at an incumbent; None: each
    column's best value (where the dual is the every-column-at-its-best bound).
    :meth:`top_rows` gives the Lagrangian heuristic's selection at the best multipliers.
    """

    def __init__(self, core: _Core, lam0: np.ndarray | None = None) -> None:
        self.core = core
        self._dual = _SparseDual(core)
        if lam0 is None:
            lam0 = np.maximum(core.base, core.M.max(axis=0, initial=_NEG))
        self.bound, self.lam, rho = self._dual.exact(lam0)
        self._rho = rho
        self.iterations = 0
        self.evaluations = 1
        self.finished = self._dual.value.size == 0
        theta = np.partition(rho, self._dual.n_rows - core.p)[self._dual.n_rows - core.p]
        self._z = np.concatenate([self.lam, [theta]])
        self._scale = max(float(np.abs(self._dual.value).max(initial=0.0)), _TOL)
        self._tau = _TAU_START * self._scale
        self._stage = 0
        self._stage_start = self.bound
        self._steps: Iterator[np.ndarray] | None = None

    def top_rows(self) -> np.ndarray:
        """The ``p`` rows of largest score ρ at the best multipliers so far (boolean mask)."""
        sel = np.zeros(self._rho.size, dtype=bool)
        sel[np.argsort(-self._rho, kind="stable")[: self.core.p]] = True
        return sel

    def _fg(self, z: np.ndarray) -> tuple[float, np.ndarray]:
        self.evaluations += 1
        return self._dual.smoothed(z, self._tau)

    def run(self, deadline: float = np.inf, target: float = -np.inf, max_iterations: int | None = None) -> float:
        """Iterate until ``deadline`` (``perf_counter``), until the bound is at or below
        ``target``, for at most ``max_iterations`` more iterations, or until the search is over
        (a whole smoothing stage no longer improves the bound, or the width has shrunk to
        nothing). Returns the bound, which is never worse than the exact dual at ``lam0``.
        """
        done = 0
        while not self.finished and self.bound > target and time.perf_counter() < deadline:
            if max_iterations is not None and done >= max_iterations:
                break
            if self._steps is None:
                self._steps = _lbfgs(self._fg, self._z, _STAGE_ITERATIONS)
            z = next(self._steps, None)
            if z is None:  # the stage is over: a narrower smoothing, or the end
                self._steps = None
                self._tau *= _TAU_SHRINK
                self._stage += 1
                stalled = self._stage > 2 and self._stage_start - self.bound <= _STALL * max(abs(self.bound), 1.0)
                self._stage_start = self.bound
                self.finished = stalled or self._tau <= _TAU_END * self._scale
                continue
            self._z = z
            done += 1
            self.iterations += 1
            value, lam, rho = self._dual.exact(z[:-1])
            if value < self.bound:
                self.bound, self.lam, self._rho = value, lam, rho
        return self.bound


def _lbfgs(fg: Callable[[np.ndarray], tuple[float, np.ndarray]], z: np.ndarray, max_iter: int) -> Iterator[np.ndarray]:
    """L-BFGS with Armijo backtracking; yields every accepted iterate, ends when converged."""
    f, g = fg(z)
    steps: list[tuple[np.ndarray, np.ndarray, float]] = []  # (s, y, 1 / y·s)
    flat = 0
    for _ in range(max_iter):
        if not np.abs(g).max() > 1e-12:
            return
        d = -g
        alphas = []
        for s, y, r in reversed(steps):  # two-loop recursion
            a = r * (s @ d)
            alphas.append(a)
            d = d - a * y
        if steps:
            s, y, _ = steps[-1]
            d = d * ((s @ y) / (y @ y))
        else:
            d = d * (1.0e-3 / np.abs(g).max())
        for (s, y, r), a in zip(steps, reversed(alphas), strict=True):
            d = d + (a - r * (y @ d)) * s
        slope = float(g @ d)
        if slope >= 0.0:  # not a descent direction: restart from the gradient
            if not steps:
                return
            steps.clear()
            d = -g * (1.0e-3 / np.abs(g).max())
            slope = float(g @ d)
        step = 1.0
        while True:
            z_new = z + step * d
            f_new, g_new = fg(z_new)
            if f_new <= f + 1.0e-4 * step * slope or step < 1.0e-10:
                break
            step *= 0.5
        s, y = z_new - z, g_new - g
        sy = float(s @ y)
        if sy > 1.0e-12:
            steps.append((s, y, 1.0 / sy))
            if len(steps) > _MEMORY:
                steps.pop(0)
        flat = flat + 1 if f - f_new <= _STAGE_CONVERGED * max(abs(f), 1.0) else 0
        z, f, g = z_new, f_new, g_new
        yield z
        if flat >= 3:
            return
