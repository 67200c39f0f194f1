"""Revisits: a track that retires on a surface the map already holds joins that object's track.

The tracker forgets a track once it has been out of sight for ``track_buffer`` frames, so every
time the robot comes back to a room its objects start new tracks. Each new track, when the
tracker retires it, is compared with the finished tracks whose points lie where its points lie
(:class:`RevisitIndex`, a flat index of their boxes: a few thousand rows at most). It is one
surface tracked twice when, as for reconciliation's twins (``optimize.reconcile.surface_twins``),

- most of the smaller one's points (``min_overlap``) and a good part of the larger one's
  (``min_overlap_larger``) lie within ``distance_m`` of the other's points,
- their sizes agree (``max_size_ratio``), their colours too (``max_chroma_diff``), the box of the
  two together stays within ``max_growth`` × the smaller one's largest side,
- neither one moved (the dynamic test's displacement), and the detector's votes do not name
  different classes (unless one is outvoted, ``describe.classes.conflict_outvoted_share``: the
  detector's slip on one object seen from another side).

Glimpses (tracks too short to become fragments on their own) are indexed as well: when the
robot first sees an object for half a second at the edge of the view and properly only minutes
later, the later track takes the glimpse in and the object's timeline starts at the glimpse.

The retired track is then folded into the finished one: one fragment with the whole timeline,
its voxels merged (a surface seen on every revisit is stored once, so the map's memory follows
what is there, not how often it was seen). The batch stage and the realtime runner do this in
the same map step, on the same frames, so both join revisits alike.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from daaam_cli.core.classes import mean_chromaticity
from daaam_cli.core.config_fields import doc


@dataclass
class RevisitConfig:
    """When a retired track joins a finished one on the same surface (see :mod:`daaam_cli.mapping.revisit`)."""

    enabled: bool = field(default=True, metadata=doc(
        "Join a retired track to the finished track on the same surface (a revisit) instead of leaving "
        "a second fragment of it."))
    min_obs: int = field(default=2, metadata=doc(
        "A retired track with fewer observations is left as it is. A track needs tracker.min_obs_per_track "
        "observations (8) to become a fragment of its own; a shorter glimpse is still indexed, and joins the "
        "finished track of its surface or is taken in by a later one, so it counts on the object's timeline."))
    join_glimpses: bool = field(default=False, metadata=doc(
        "Two glimpses of one surface may join (seen together or not), and make an object once they have "
        "tracker.min_obs_per_track observations together. Sim small, seeds 1-3: recall 89.6 → 95.3 %, "
        "retrieval top-5 65.2 → 70.7 %, colour 92.1 → 94.0 %, precision 64.1 → 60.4 % (parts of objects "
        "seen in short pieces are kept as objects of their own)."))
    gone_glimpses: bool = field(default=True, metadata=doc(
        "A glimpse that no track took in and whose place a later frame saw empty (the absence test, "
        "map.lift.absence_*) becomes a fragment however short: an object glimpsed before it was taken away "
        "is remembered at its old place, with the time it was seen gone (the 30-minute sim's book #60, seen "
        "for 0.6 s on a shelf before it was moved)."))
    gone_glimpse_min_obs: int = field(default=4, metadata=doc(
        "... when it has at least this many observations, ..."))
    gone_glimpse_max_spread_m: float = field(default=0.2, metadata=doc(
        "... its smoothed centres lie within this of each other, metres (it stood still: a static box's centre "
        "shifts 0.1 m as the camera passes, a walking person's arm 0.2-0.5 m in half a second), ..."))
    gone_glimpse_min_gap_s: float = field(default=20.0, metadata=doc(
        "... and its place was seen empty no sooner than this after its last observation, seconds: one gone "
        "soon after the robot looked at it passed through the view. On the 30-minute sim, pieces of the walking "
        "person that stood still long enough were seen gone 1-19 s after, the book 632 s after; on 600 s seed 1 a "
        "mug glimpsed at 1.8 s and taken away at 17.25 s, 25 s after (at 30 s its removal was not known)."))
    distance_m: float = field(default=0.04, metadata=doc(
        "Points closer than this to the other track's points coincide, metres."))
    min_overlap: float = field(default=0.6, metadata=doc(
        "At least this share of the smaller track's points coincide with the larger's ..."))
    min_overlap_larger: float = field(default=0.25, metadata=doc(
        "... and at least this share of the larger's with the smaller's."))
    max_size_ratio: float = field(default=2.5, metadata=doc(
        "The tracks' largest sides differ by at most this factor."))
    max_chroma_diff: float = field(default=0.04, metadata=doc(
        "Their mean chromaticities, (r, g, b) / (r + g + b), differ by at most this in each channel."))
    max_growth: float = field(default=1.5, metadata=doc(
        "The box of both together stays within this times the smaller one's largest side."))
    sample_points: int = field(default=3000, metadata=doc(
        "Points kept per finished track for the test (evenly subsampled)."))
    glimpse_sample_points: int = field(default=400, metadata=doc(
        "Points kept per glimpse (a half-hour run indexes thousands of them)."))


@dataclass
class _Entry:
    points: np.ndarray  # (m, 3) float64, the subsample the test uses
    lo: np.ndarray
    hi: np.ndarray
    chroma: np.ndarray | None
    size: int  # the track's points (before subsampling)


class RevisitIndex:
    """Finished tracks by id: their points (subsampled), boxes and colours; :meth:`match` finds
    the one a retiring track is a revisit of."""

    def __init__(self, cfg: RevisitConfig) -> None:
        self.cfg = cfg
        self._entries: dict[int, _Entry] = {}
        self._ids = np.zeros(0, np.int64)
        self._lo = np.zeros((0, 3))
        self._hi = np.zeros((0, 3))
        self._stale = False

    def __len__(self) -> int:
        return len(self._entries)

    def __contains__(self, track_id: int) -> bool:
        return int(track_id) in self._entries

    def put(self, track_id: int, points_xyz: np.ndarray, points_rgb: np.ndarray, glimpse: bool = False) -> None:
        """Index (or re-index, after a join) a finished track's points; a ``glimpse`` keeps fewer."""
        pts = np.asarray(points_xyz, dtype=np.float64)
        if len(pts) == 0:
            self.remove(track_id)
            return
        keep = self._subsample(len(pts), self.cfg.glimpse_sample_points if glimpse else None)
        self._entries[int(track_id)] = _Entry(pts[keep], pts.min(axis=0), pts.max(axis=0),
                                              mean_chromaticity(np.asarray(points_rgb)[keep]), len(pts))
        self._stale = True

    def largest_side(self, track_id: int) -> float:
        """The largest side of an indexed track's box, metres (0 for one not indexed)."""
        e = self._entries.get(int(track_id))
        return 0.0 if e is None else float((e.hi - e.lo).max())

    def points(self, track_id: int) -> tuple[np.ndarray, np.ndarray | None, int]:
        """An indexed track's points as kept for the test, their mean chromaticity and the number
        of points they were subsampled from."""
        e = self._entries[int(track_id)]
        return e.points, e.chroma, e.size

    def remove(self, track_id: int) -> None:
        if self._entries.pop(int(track_id), None) is not None:
            self._stale = True

    def _subsample(self, n: int, points: int | None = None) -> np.ndarray:
        m = max(1, self.cfg.sample_points if points is None else points)
        return np.arange(n) if n <= m else np.linspace(0, n - 1, m).astype(np.int64)

    def _arrays(self) -> None:
        if self._stale:
            self._ids = np.fromiter(self._entries, np.int64, len(self._entries))
            self._lo = np.array([e.lo for e in self._entries.values()]).reshape(-1, 3)
            self._hi = np.array([e.hi for e in self._entries.values()]).reshape(-1, 3)
            self._stale = False

    def match(self, points_xyz: np.ndarray, points_rgb: np.ndarray | None,
              conflicts: Any = None, chroma: np.ndarray | None = None, size: int | None = None) -> int | None:
        """The finished track these points (a retiring track's) are a revisit of, or None. Among
        several, the one whose points coincide most with these. ``conflicts(track_id) -> bool``
        rules a candidate out (the detector's votes name another class). ``chroma``: the points'
        mean chromaticity, when given instead of their colours; ``size``: the number of points
        they were subsampled from, when they were (an indexed track's own)."""
        from scipy.spatial import cKDTree

        c = self.cfg
        pts = np.asarray(points_xyz, dtype=np.float64)
        if len(pts) < 10 or not self._entries:
            return None
        self._arrays()
        thinning = max(1.0, float(np.sqrt(size / len(pts)))) if size else 1.0
        size = size or len(pts)
        full = pts  # the finished tracks' points are looked up among all of these: a subsample of both
        pts = pts[self._subsample(len(pts))]  # sides would miss coincidences on a sparse side
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        side = max(float((hi - lo).max()), 1e-3)
        sides = np.clip(self._hi - self._lo, 1e-3, None).max(axis=1)
        near = ((self._lo - c.distance_m < hi) & (self._hi + c.distance_m > lo)).all(axis=1)
        near &= np.maximum(sides / side, side / sides) <= c.max_size_ratio
        union = (np.maximum(self._hi, hi) - np.minimum(self._lo, lo)).max(axis=1)
        near &= union <= c.max_growth * np.minimum(sides, side)
        if not near.any():
            return None
        if points_rgb is not None:
            chroma = mean_chromaticity(np.asarray(points_rgb)[self._subsample(len(points_rgb))])
        tree = None
        best: tuple[float, int] | None = None
        for k in np.flatnonzero(near):
            tid = int(self._ids[k])
            e = self._entries[tid]
            if chroma is not None and e.chroma is not None and float(np.abs(chroma - e.chroma).max()) > c.max_chroma_diff:
                continue
            if conflicts is not None and conflicts(tid):
                continue
            if tree is None:
                tree = cKDTree(full)
            # a subsampled entry's points lie farther apart: widen the reach by its thinning (surface density)
            reach = c.distance_m * max(1.0, float(np.sqrt(e.size / len(e.points))))
            here = float(np.isfinite(cKDTree(e.points).query(pts, distance_upper_bound=reach)[0]).mean())
            there = float(np.isfinite(tree.query(e.points, distance_upper_bound=c.distance_m * thinning)[0]).mean())
            small, large = (here, there) if size <= e.size else (there, here)
            if small >= c.min_overlap and large >= c.min_overlap_larger and (best is None or small > best[0]):
                best = (small, tid)
        return None if best is None else best[1]
