"""Geometry of fragments for reconciliation: boxes, intervals, surface sizes, feature and colour
agreement, and the points' nearness (KD-trees kept for the recently used fragments)."""

from __future__ import annotations

from collections import OrderedDict
from typing import Any

import numpy as np

from daaam_cli.core.classes import mean_chromaticity
from daaam_cli.optimize.reconcile.records import FragmentRecord


def box_iou_3d(amin: np.ndarray, amax: np.ndarray, bmin: np.ndarray, bmax: np.ndarray) -> float:
    inter = np.clip(np.minimum(amax, bmax) - np.maximum(amin, bmin), 0, None).prod()
    va = np.clip(amax - amin, 0, None).prod()
    vb = np.clip(bmax - bmin, 0, None).prod()
    union = va + vb - inter
    return float(inter / union) if union > 0 else 0.0


def merge_intervals(intervals: list[tuple[float, float]], gap_s: float = 0.0) -> list[tuple[float, float]]:
    out: list[list[float]] = []
    for s, e in sorted(intervals):
        if out and s <= out[-1][1] + gap_s:
            out[-1][1] = max(out[-1][1], e)
        else:
            out.append([s, e])
    return [(s, e) for s, e in out]


def surface_size(f: FragmentRecord) -> int:
    """Surface size of a fragment: its voxel points (≥ 1; fragments without points count 1)."""
    return max(0 if f.points_xyz is None else len(f.points_xyz), 1)


def cosine(a: np.ndarray, b: np.ndarray) -> float:
    return float(a @ b / max(np.linalg.norm(a) * np.linalg.norm(b), 1e-12))


def feature_cosine(a: FragmentRecord, b: FragmentRecord) -> float:
    """How alike two fragments' descriptions are: the better of the cosine of their features and
    that of their class-free features (see the module docstring)."""
    cos = cosine(a.feature, b.feature)
    ma = a.feature if a.match_feature is None else a.match_feature
    mb = b.feature if b.match_feature is None else b.match_feature
    return max(cos, cosine(ma, mb)) if ma is not a.feature or mb is not b.feature else cos


def chroma_of(rgb: np.ndarray | None) -> np.ndarray | None:
    return None if rgb is None else mean_chromaticity(rgb)


class PointSets:
    """The fragments' points as float64 arrays, their tight boxes (of the points themselves, which
    the factor graph's shift does not move, unlike the fragment's box) and KD-trees built on demand
    and kept for the most recently used fragments only (memory stays bounded)."""

    def __init__(self, fragments: list[FragmentRecord], keep_trees: int = 256):
        self._fragments = fragments
        self._points: dict[int, np.ndarray] = {}
        self._boxes: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._trees: OrderedDict[int, Any] = OrderedDict()
        self._shares: dict[tuple[int, int, float], tuple[float, float]] = {}  # → (share or bound, at_least)
        self._keep = keep_trees

    def points(self, k: int) -> np.ndarray:
        pts = self._points.get(k)
        if pts is None:
            pts = self._points[k] = np.asarray(self._fragments[k].points_xyz, dtype=np.float64)
        return pts

    def box(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        box = self._boxes.get(k)
        if box is None:
            pts = self.points(k)
            box = self._boxes[k] = (pts.min(axis=0), pts.max(axis=0))
        return box

    def tree(self, b: int) -> Any:
        from scipy.spatial import cKDTree

        tree = self._trees.pop(b, None)
        if tree is None:
            tree = cKDTree(self.points(b))
        self._trees[b] = tree
        while len(self._trees) > self._keep:
            self._trees.popitem(last=False)
        return tree

    def in_reach(self, pts: np.ndarray, b: int, distance_m: float) -> np.ndarray:
        """Which of these points lie within ``distance_m`` of b's points' box (only they can be
        that near one of its points; their share bounds the share near them from above)."""
        lo, hi = self.box(b)
        reach = distance_m * (1.0 + 1e-9) + 1e-12
        return ((pts >= lo - reach) & (pts <= hi + reach)).all(axis=1)

    def forget_tree(self, b: int) -> None:
        self._trees.pop(b, None)

    def share_near(self, a: int, b: int, distance_m: float, at_least: float = 0.0) -> float:
        """Share of a's points within ``distance_m`` of one of b's points (see :meth:`share_of`);
        remembered, since the part-of and the twin tests ask of the same pairs."""
        known = self._shares.get((a, b, distance_m))
        if known is not None and (known[0] >= known[1] or at_least >= known[1]):
            return known[0]  # exact, or below a floor at most this one
        share = self.share_of(self.points(a), b, distance_m, at_least)
        self._shares[(a, b, distance_m)] = (share, at_least)
        return share

    def near(self, b: int, a: int, distance_m: float) -> np.ndarray:
        """Indices of b's points within ``distance_m`` of one of a's points."""
        pts = self.points(b)
        idx = np.flatnonzero(self.in_reach(pts, a, distance_m))
        if not idx.size:
            return idx
        d, _ = self.tree(a).query(pts[idx], distance_upper_bound=distance_m)
        return idx[np.isfinite(d)]

    def share_of(self, pts: np.ndarray, b: int, distance_m: float, at_least: float = 0.0) -> float:
        """Share of these points within ``distance_m`` of one of b's points: exact when it is at
        least ``at_least``, else some value below ``at_least``. Only the points within reach of
        b's points' box can be near them; when too few are, the share is not computed."""
        inside = self.in_reach(pts, b, distance_m)
        bound = float(inside.mean())
        if bound < at_least or not inside.any():
            return bound
        d, _ = self.tree(b).query(pts[inside], distance_upper_bound=distance_m)
        return float(np.isfinite(d).sum() / len(pts))


def inside_shares(lo: np.ndarray, hi: np.ndarray, a: int, margin_m: float) -> np.ndarray:
    """Share of box a's volume inside each box (widened by ``margin_m``): one row of the n × n
    matrix, so memory stays linear in the number of fragments."""
    inter = np.clip(np.minimum(hi[a], hi + margin_m) - np.maximum(lo[a], lo - margin_m), 0, None).prod(axis=1)
    return inter / np.clip(hi[a] - lo[a], 1e-3, None).prod()


def mid_height(centroid: np.ndarray, group: list[FragmentRecord], up_world: np.ndarray) -> np.ndarray:
    """``centroid`` moved along ``up_world`` to halfway between the group's lowest and highest
    box corners: an object that stands on legs reaches from their feet to its top, while its
    surface (and the surface-weighted centre) lies mostly at the top."""
    up = np.asarray(up_world, dtype=np.float64)
    up = up / max(np.linalg.norm(up), 1e-12)
    lo = min(float(np.minimum(g.bbox_min_xyz * up, g.bbox_max_xyz * up).sum()) for g in group)
    hi = max(float(np.maximum(g.bbox_min_xyz * up, g.bbox_max_xyz * up).sum()) for g in group)
    return centroid + (0.5 * (lo + hi) - float(centroid @ up)) * up
