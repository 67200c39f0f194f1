"""Time synchronisation (pure functions): RGB↔depth pairing and pose interpolation."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from daaam_cli.core.geometry import interpolate_T


def pair_stamps(rgb_ns: np.ndarray, depth_ns: np.ndarray, tolerance_ns: int) -> list[tuple[int, int]]:
    """Match each colour stamp to the nearest depth stamp within ``tolerance_ns``, one-to-one.

    Both inputs must be sorted ascending. Returns (rgb index, depth index) pairs in time
    order; each depth image is used at most once (the closest colour image wins).
    """
    rgb_ns = np.asarray(rgb_ns, dtype=np.int64)
    depth_ns = np.asarray(depth_ns, dtype=np.int64)
    if len(rgb_ns) == 0 or len(depth_ns) == 0:
        return []
    pos = np.searchsorted(depth_ns, rgb_ns)
    best: dict[int, tuple[int, int]] = {}  # depth index → (|dt|, rgb index)
    for i, p in enumerate(pos):
        cands = [c for c in (p - 1, p) if 0 <= c < len(depth_ns)]
        j = min(cands, key=lambda c: abs(int(depth_ns[c]) - int(rgb_ns[i])))
        dt = abs(int(depth_ns[j]) - int(rgb_ns[i]))
        if dt <= tolerance_ns and (j not in best or dt < best[j][0]):
            best[j] = (dt, i)
    return sorted(((i, j) for j, (_, i) in best.items()), key=lambda ij: ij[0])


@dataclass
class PoseTrack:
    """A time-ordered series of ``T_parent_child`` samples that can be queried at any stamp."""

    stamps_ns: np.ndarray  # (N,) int64, strictly increasing
    T: np.ndarray  # (N, 4, 4)

    @staticmethod
    def from_samples(stamps_ns: list[int] | np.ndarray, T: list[np.ndarray] | np.ndarray) -> PoseTrack:
        stamps = np.asarray(stamps_ns, dtype=np.int64)
        Ts = np.asarray(T, dtype=np.float64).reshape(-1, 4, 4)
        order = np.argsort(stamps, kind="stable")
        stamps, Ts = stamps[order], Ts[order]
        keep = np.concatenate([[True], np.diff(stamps) > 0]) if len(stamps) else np.zeros(0, bool)
        return PoseTrack(stamps[keep], Ts[keep])

    def __len__(self) -> int:
        return len(self.stamps_ns)

    def at(self, stamp_ns: int, tolerance_ns: int) -> np.ndarray | None:
        """The interpolated transform at ``stamp_ns``, or None when no sample is near enough.

        Between two samples the pose is interpolated (slerp) when both neighbours lie within
        ``tolerance_ns`` of the query; an exact hit returns that sample. Outside the series
        the end sample is held for up to ``tolerance_ns``.
        """
        n = len(self.stamps_ns)
        if n == 0:
            return None
        k = int(np.searchsorted(self.stamps_ns, stamp_ns))
        if k < n and self.stamps_ns[k] == stamp_ns:
            return self.T[k].copy()
        if k == 0:
            return self.T[0].copy() if self.stamps_ns[0] - stamp_ns <= tolerance_ns else None
        if k == n:
            return self.T[-1].copy() if stamp_ns - self.stamps_ns[-1] <= tolerance_ns else None
        t0, t1 = int(self.stamps_ns[k - 1]), int(self.stamps_ns[k])
        if stamp_ns - t0 > tolerance_ns or t1 - stamp_ns > tolerance_ns:
            return None
        return interpolate_T(self.T[k - 1], self.T[k], (stamp_ns - t0) / (t1 - t0))
