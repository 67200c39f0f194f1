"""Reconciliation: merge fragments of the same physical object (paper §3E), pure algorithm.

Two fragments are merged when

* they were never visible in the same frame (co-visible fragments are distinct objects —
  this is what keeps two chairs side by side apart),
* their geometry overlaps relative to their size: centroid distance ≤
  ``overlap_factor × max(extent)`` (with a floor ``min_merge_distance_m``) or 3D box IoU ≥
  ``min_box_iou``, and their sizes agree within ``max_size_ratio``,
* their features agree: cosine ≥ ``min_cosine`` (DESIGN: 0.5–0.6).

Before that, *part-of* merges join fragments even when they were seen together: a static
fragment whose points lie mostly (``part_min_attached_fraction``) within
``part_attach_distance_m`` of the points of a larger fragment (more points), whose box lies
inside the larger one's box (``part_min_box_inside``, with ``part_box_margin_m``), whose mean
colour agrees in chromaticity (``part_max_chroma_diff``; not needed when the larger lies mostly
on the smaller, ``part_duplicate_min_share``: a second track of it that leaked onto a neighbour)
and whose feature agrees (cosine ≥ ``part_min_cosine``) is a piece or a duplicate track of that
fragment's surface — a table leg inside a whole-table fragment, a chair slat, the same shelf
tracked twice, a mug's clean track inside its leaky one, a chair's seat and legs seen from
behind. Each fragment joins
at most its best such parent, so a part-of group is a tree whose every member lies on its
parent's surface: two chairs side by side (touching along an edge) or a mug on a table (only
its base near the top) stay apart. Part-of groups then enter the merging below as one
fragment each.

Merging is agglomerative, best pair first, and the cannot-link constraint is checked on
whole groups, so a chain of pairwise merges never joins two co-visible fragments. Two
fragments seen together whose points lie on one another (``part_min_attached_fraction`` of
either one's within ``part_attach_distance_m`` of the other's) are not two objects in one
view: a cabinet's top, tracked on its own and joined to the cabinet as a part, was seen with
a second look at the cabinet from its side, and does not keep that look apart. A
merged object keeps every fragment's description with its time interval (the history),
the union of the observation timelines, and the trajectory of dynamic fragments; its centre
and feature are the fragments' weighted by surface (points), its current description the
latest of its largest recent fragment.

With the floor known, a *support* merge also joins legs to what they hold up (see
:func:`support_parents`). A *twin* merge joins two fragments that are one surface tracked
twice (:func:`surface_twins`): their points coincide both ways, their sizes and colours agree,
whatever their descriptions say and whether or not they were seen together. This is what keeps
an object one node across revisits: the robot comes back after minutes, a new track starts on
the same surface, its description differs with the viewpoint, but its points lie where the old
ones were. Two look-alike objects side by side do not share points, and an object moved away
leaves its old fragment where it was.

Classes (the detector's votes, :mod:`daaam_cli.core.classes`): two fragments or groups
whose votes name different classes never merge, by any of the merges above, unless they are
of a size (the twin merge and the agglomerative merge, whose size tests hold) and one class is
outvoted (``conflict_outvoted_share`` of both sets of votes together go to the other: the
detector called a cabinet a chair from one side and a refrigerator five times from another);
a part is never outvoted (a mug on a table is outvoted by the table's size alone). Twins
of which the smaller lies all on the other are held apart only by classes with stronger support
(``twin_whole_conflict_min_support``): of a size, one colour, in one place, they are one thing
the detector named two ways. When they name
the same class the feature test is relaxed by ``same_class_cosine_relief`` (two looks of one
cup across a gap in time are described differently, but both are cups). An object's class
is the class its fragments' summed votes name. The merge tests compare descriptions twice,
with the class and without it (``match_feature``), and take the better cosine: a look named
"a cyan chair" must still meet the look of the same object that no detection named ("a cyan
object about 0.75 m tall"), and two looks both named "a brown chair" agree even where their
attribute texts differ. The class itself enters through the votes. The object's own feature
(what search compares) is the one with the class. Last, groups whose votes name the same class
confidently join even when seen in the same frames, if half the smaller one's box lies inside
the other's (``same_class_min_inside``): two tracks of one chair, its back and its seat.
"""

from __future__ import annotations

import heapq
from collections import OrderedDict
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from daaam_cli.core.classes import (
    CLASS_MAX_SIZE_M,
    ClassVoteParams,
    add_weights,
    classes_conflict,
    mean_chromaticity,
    resolve_class,
)
from daaam_cli.core.config_fields import doc
from daaam_cli.core.geometry import horizontal_basis


@dataclass
class FragmentRecord:
    """What reconciliation needs to know of one described fragment."""

    fragment_id: int
    centroid_xyz: np.ndarray
    bbox_min_xyz: np.ndarray
    bbox_max_xyz: np.ndarray
    frames: np.ndarray  # frame indices where visible (sorted int array)
    feature: np.ndarray | None
    descriptions: list[tuple[str, float, float]] = field(default_factory=list)  # (text, start_s, end_s)
    timeline: list[tuple[float, float]] = field(default_factory=list)
    first_seen_s: float = 0.0
    last_seen_s: float = 0.0
    num_observations: int = 0
    dynamic: bool = False
    trajectory: list[tuple[float, float, float, float]] = field(default_factory=list)
    points_xyz: np.ndarray | None = None  # (n, 3) world points (the map's 2 cm voxel set), optional
    points_rgb: np.ndarray | None = None  # (n, 3) their colours, 0-255
    class_weights: dict[str, float] = field(default_factory=dict)  # class name → summed vote weight
    match_feature: np.ndarray | None = None  # the feature of the text without the class (None: ``feature``)
    absent_since_s: float | None = None  # the map saw its place empty then (after last_seen_s); None: never


@dataclass
class ReconcileParams:
    """Thresholds of the merge test (see the module docstring)."""

    min_cosine: float = field(default=0.55, metadata=doc("Minimum feature cosine to merge."))
    overlap_factor: float = field(default=0.5, metadata=doc(
        "Merge when centroids are closer than this × the larger extent..."))
    min_merge_distance_m: float = field(default=0.25, metadata=doc("... or closer than this, metres ..."))
    min_box_iou: float = field(default=0.25, metadata=doc("... or their 3D boxes overlap at least this IoU."))
    max_size_ratio: float = field(default=2.5, metadata=doc("Sizes must agree within this ratio."))
    main_window_s: float = field(default=10.0, metadata=doc(
        "A merged object's current description is the latest description of its largest "
        "fragment (most surface points) among those seen within this many seconds of the "
        "object's last sighting: the table top rather than one of its legs, and the latest look "
        "of an object seen again later, seconds."))
    part_attach_distance_m: float = field(default=0.04, metadata=doc(
        "Part-of merge: a point is attached when a point of the larger fragment is this close, metres."))
    part_min_attached_fraction: float = field(default=0.6, metadata=doc(
        "Part-of merge: at least this share of the smaller fragment's points attached (0 disables part-of). "
        "A chair's seat and legs seen from behind lie 65-77 % on the chair seen from the front (the back "
        "legs it alone saw); a mug on a table, its base only. 600 s sims, seeds 1-3, 0.8 → 0.6: objects "
        "with two nodes 39/17/25 → 36/17/15 %; 7-Scenes: fewer nodes per labelled object, 3.27 → 2.92."))
    part_min_box_inside: float = field(default=0.5, metadata=doc(
        "Part-of merge: at least this share of the smaller box's volume inside the larger box (a prefilter: the "
        "points decide; a chair leg whose points all touch the chair sticks out of its box by a few cm, which "
        "is a quarter of a 7 cm leg's box)."))
    part_whole_min_attached: float = field(default=0.9, metadata=doc(
        "Part-of merge: a part that differs from its parent in class or in shade (below) joins only when "
        "at least this share of its points lie on the parent (above 1: never). In class: the votes of "
        "both together outvote its class (describe.classes.conflict_outvoted_share) and they are of a "
        "size (max_size_ratio): a chair's back, tracked alone and called a refrigerator once. A mug "
        "inside a leaky table's points stays a mug, however many votes the table has."))
    part_shade_min_cosine: float = field(default=0.99, metadata=doc(
        "Part-of merge: a part whose colour differs from its parent's by up to twice "
        "part_max_chroma_diff is another shade of it (a monitor's base in the monitor's shadow) when "
        "their features agree this well; it joins under part_whole_min_attached (above 1: never)."))
    part_box_margin_m: float = field(default=0.03, metadata=doc(
        "Part-of merge: the larger box is widened by this on every side for that test, metres."))
    part_max_chroma_diff: float = field(default=0.03, metadata=doc(
        "Part-of merge: largest difference of mean chromaticity (r, g, b / (r + g + b)) ..."))
    part_duplicate_min_share: float = field(default=0.5, metadata=doc(
        "... unless at least this share of the larger fragment's points lie on the smaller one: then the "
        "larger is a second track of the smaller that leaked onto a neighbour (a mug's track that took in "
        "a corner of the box beside it), and the neighbour's colour is in its mean (0: colours always "
        "agree)."))
    part_min_cosine: float = field(default=0.8, metadata=doc("Part-of merge: minimum feature cosine."))
    support_merge: bool = field(default=True, metadata=doc(
        "Support merge: a slender fragment standing on the floor whose top is attached to the "
        "underside of a wider fragment above it is a leg of that fragment (table and chair legs, "
        "a lamp's stand), whatever its colour or description. Needs the floor (from the map)."))
    leg_max_width_m: float = field(default=0.2, metadata=doc(
        "Support merge: largest horizontal side of a leg (2-98 % of its points), metres."))
    leg_min_aspect: float = field(default=1.5, metadata=doc(
        "Support merge: a leg is at least this many times taller than wide."))
    leg_floor_contact_m: float = field(default=0.06, metadata=doc(
        "Support merge: a leg's lowest points (2 %) are at most this high above the floor, metres."))
    pole_min_aspect: float = field(default=8.0, metadata=doc(
        "Support merge: a leg that does not reach the floor must be at least this many times taller "
        "than wide: a lamp's pole (3 cm wide, 0.9 m tall, its base not kept) under its shade; a bottle "
        "(4:1) under a shelf board is not one."))
    same_class_min_inside: float = field(default=0.5, metadata=doc(
        "Groups whose votes name the same class confidently (conflict_min_support) join, even when seen in "
        "the same frames, when this share of the smaller one's box lies inside the other's (0: off)."))
    same_class_cosine_relief: float = field(default=0.15, metadata=doc(
        "Fragments whose votes name the same class merge with a feature cosine this much below min_cosine."))
    twin_min_overlap: float = field(default=0.6, metadata=doc(
        "Surface twins (one surface tracked twice: seen again after a gap, or by two tracks at once): "
        "at least this share of the smaller fragment's points lie within part_attach_distance_m of "
        "the other's points (0 disables the twin merge) ..."))
    twin_min_overlap_larger: float = field(default=0.25, metadata=doc(
        "... and at least this share of the larger one's lie within it of the smaller's (it is not "
        "a piece of a larger surface: a magazine lying on a table covers a sliver of it) ..."))
    twin_max_growth: float = field(default=1.5, metadata=doc(
        "Twin merge: the joined groups' box is at most this many times the smaller group's largest side "
        "(two looks at one surface are of a size; a leaky blob over a row of cupboards does not swallow the "
        "chair it touched)."))
    twin_max_chroma_diff: float = field(default=0.04, metadata=doc(
        "... their mean chromaticities differ by at most this, and their sizes agree within max_size_ratio; "
        "the descriptions may differ (two looks from two sides), their classes may not."))
    twin_whole_conflict_min_support: float = field(default=3.0, metadata=doc(
        "Twin merge: when the smaller twin lies all on the other (part_whole_min_attached of its points), "
        "their classes keep them apart only when each has at least this summed vote weight (about four good "
        "detections each; otherwise describe.classes.conflict_min_support): two things of a size, one "
        "colour and in one place are one thing that the detector named two ways from two sides (a "
        "cabinet called a refrigerator from the front and a toilet from above)."))
    leg_attach_m: float = field(default=0.05, metadata=doc(
        "Support merge: the leg's top points (its highest 5 cm) attach when a point of the parent "
        "is this close; at least half of them must, metres."))


@dataclass
class MergedObject:
    fragment_ids: list[int]
    centroid_xyz: np.ndarray
    bbox_min_xyz: np.ndarray
    bbox_max_xyz: np.ndarray
    feature: np.ndarray | None
    history: list[tuple[str, float, float]]
    timeline: list[tuple[float, float]]
    first_seen_s: float
    last_seen_s: float
    num_observations: int
    dynamic: bool
    trajectory: list[tuple[float, float, float, float]]
    description: str = ""  # the current description: the latest of the main fragment (see reconcile)
    class_weights: dict[str, float] = field(default_factory=dict)  # summed votes of all its fragments
    class_name: str | None = None
    class_score: float = 0.0  # the class's share of the votes
    absent_since_s: float | None = None  # its place seen empty after its last observation (see reconcile)


def class_name_of(weights: dict[str, float], params: ClassVoteParams | None) -> tuple[str, float] | None:
    """(class name, share) that summed ``weights`` name, or None."""
    return None if params is None else resolve_class(weights, params)


DYNAMIC_CLASSES = frozenset({"person"})
"""Classes that move by themselves: such a fragment is dynamic and keeps its trajectory."""


def moving_class_trajectory(weights: dict[str, float], params: ClassVoteParams | None, t_s: np.ndarray,
                            centroids_xyz: np.ndarray) -> list[tuple[float, float, float, float]] | None:
    """Rows (t_s, x, y, z) of the observed centroids when the votes name a class that moves by
    itself (:data:`DYNAMIC_CLASSES`), else None."""
    named = class_name_of(weights, params)
    if named is None or named[0] not in DYNAMIC_CLASSES:
        return None
    c = np.asarray(centroids_xyz, dtype=np.float64).reshape(-1, 3)
    ok = np.isfinite(c).all(axis=1)
    return sorted((float(t), *map(float, xyz)) for t, xyz in zip(np.asarray(t_s)[ok], c[ok], strict=True))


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


def merge_candidates(fragments: list[FragmentRecord], p: ReconcileParams) -> Iterator[tuple[int, int]]:
    """Pairs (i < j, in order) that may pass :func:`_compatible`'s geometric test: static, with
    features, sizes within ``max_size_ratio``, centroids within reach or boxes overlapping by
    ``min_box_iou``; everything else it would refuse. Row by row, so memory stays linear in the
    number of fragments; the exact test is left to ``_compatible`` (the bounds here are a hair
    looser, never tighter)."""
    n = len(fragments)
    if n < 2:
        return
    centroids = np.stack([f.centroid_xyz for f in fragments])
    lo = np.stack([f.bbox_min_xyz for f in fragments])
    hi = np.stack([f.bbox_max_xyz for f in fragments])
    ext = np.maximum(hi - lo, 1e-3)
    side = ext.max(axis=1)
    volume = np.clip(hi - lo, 0, None).prod(axis=1)
    ok = np.array([not f.dynamic and f.feature is not None for f in fragments])
    # the pairs a KD-tree's query_pairs found before (a radius set by the largest fragment)
    radius = max(p.min_merge_distance_m, p.overlap_factor * float(side.max())) + float(side.max())
    slack = 1.0 + 1e-9
    for i in np.flatnonzero(ok[:-1]):
        rest = slice(i + 1, n)
        dist = np.linalg.norm(centroids[rest] - centroids[i], axis=1)
        larger = np.maximum(side[rest], side[i])
        ratio = larger / np.minimum(side[rest], side[i])
        reach = np.maximum(p.min_merge_distance_m, p.overlap_factor * larger)
        inter = np.clip(np.minimum(hi[rest], hi[i]) - np.maximum(lo[rest], lo[i]), 0, None).prod(axis=1)
        union = volume[rest] + volume[i] - inter
        iou = np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)
        keep = (ok[rest] & (dist <= radius * slack) & (ratio <= p.max_size_ratio * slack)
                & ((dist <= reach * slack) | (iou >= p.min_box_iou / slack)))
        for j in np.flatnonzero(keep):
            yield int(i), int(i + 1 + j)


def _compatible(a: FragmentRecord, b: FragmentRecord, p: ReconcileParams,
                cp: ClassVoteParams | None = None) -> float | None:
    """Merge score of a pair (higher is better), or None when they must not merge."""
    if a.dynamic or b.dynamic:
        return None
    if a.feature is None or b.feature is None:
        return None
    if classes_conflict(a.class_weights, b.class_weights, cp, alike=True):  # of a size: the size test below
        return None
    ca, cb = class_name_of(a.class_weights, cp), class_name_of(b.class_weights, cp)
    same_class = ca is not None and cb is not None and ca[0] == cb[0]
    cos = feature_cosine(a, b)
    if cos < p.min_cosine - (p.same_class_cosine_relief if same_class else 0.0):
        return None
    ea = np.maximum(a.bbox_max_xyz - a.bbox_min_xyz, 1e-3)
    eb = np.maximum(b.bbox_max_xyz - b.bbox_min_xyz, 1e-3)
    ratio = max(ea.max() / eb.max(), eb.max() / ea.max())
    if ratio > p.max_size_ratio:
        return None
    dist = float(np.linalg.norm(a.centroid_xyz - b.centroid_xyz))
    reach = max(p.min_merge_distance_m, p.overlap_factor * max(ea.max(), eb.max()))
    iou = box_iou_3d(a.bbox_min_xyz, a.bbox_max_xyz, b.bbox_min_xyz, b.bbox_max_xyz)
    if dist > reach and iou < p.min_box_iou:
        return None
    return cos + iou - dist / reach * 0.1


def _surface(f: FragmentRecord) -> int:
    """Surface size of a fragment: its voxel points (≥ 1; fragments without points count 1)."""
    return max(0 if f.points_xyz is None else len(f.points_xyz), 1)


def _cosine(a: np.ndarray, b: np.ndarray) -> float:
    return float(a @ b / max(np.linalg.norm(a) * np.linalg.norm(b), 1e-12))


def feature_cosine(a: FragmentRecord, b: FragmentRecord) -> float:
    """How alike two fragments' descriptions are: the better of the cosine of their features and
    that of their class-free features (see the module docstring)."""
    cos = _cosine(a.feature, b.feature)
    ma = a.feature if a.match_feature is None else a.match_feature
    mb = b.feature if b.match_feature is None else b.match_feature
    return max(cos, _cosine(ma, mb)) if ma is not a.feature or mb is not b.feature else cos


def _chroma(rgb: np.ndarray | None) -> np.ndarray | None:
    return None if rgb is None else mean_chromaticity(rgb)


class _PointSets:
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


def _inside_shares(lo: np.ndarray, hi: np.ndarray, a: int, margin_m: float) -> np.ndarray:
    """Share of box a's volume inside each box (widened by ``margin_m``): one row of the n × n
    matrix, so memory stays linear in the number of fragments."""
    inter = np.clip(np.minimum(hi[a], hi + margin_m) - np.maximum(lo[a], lo - margin_m), 0, None).prod(axis=1)
    return inter / np.clip(hi[a] - lo[a], 1e-3, None).prod()


def part_of_parents(fragments: list[FragmentRecord], p: ReconcileParams,
                    cp: ClassVoteParams | None = None, sets: _PointSets | None = None,
                    outvoted: set[int] | None = None) -> dict[int, int]:
    """Index of each fragment's part-of parent (see the module docstring); absent when none.
    A part whose class only its parent's votes outvote (``conflict_outvoted_share``) needs to be
    of the parent's size (``max_size_ratio``) and ``part_whole_min_attached`` of its points on
    the parent, as does a part of another shade (``part_shade_min_cosine``); the former are added to
    ``outvoted`` (when given), so the caller joins them despite that class."""
    if p.part_min_attached_fraction <= 0:
        return {}
    usable = [k for k, f in enumerate(fragments) if not f.dynamic and f.points_xyz is not None
              and len(f.points_xyz) and f.feature is not None]
    if len(usable) < 2:
        return {}
    sets = sets or _PointSets(fragments)
    chroma = {k: _chroma(fragments[k].points_rgb) for k in usable}
    lo = np.stack([fragments[k].bbox_min_xyz for k in usable])
    hi = np.stack([fragments[k].bbox_max_xyz for k in usable])
    size = np.array([len(fragments[k].points_xyz) for k in usable])
    side = (hi - lo).max(axis=1)
    # parent → (a possible part, whether their colours agree, whether the part's class is only
    # outvoted, whether it must lie all on the parent: a slip of class or another shade)
    candidates: dict[int, list[tuple[int, bool, bool, bool]]] = {}
    for ia, a in enumerate(usable):
        fa = fragments[a]
        larger = (size > size[ia]) | ((size == size[ia]) & (np.arange(len(usable)) > ia))  # parents are larger
        for ib in np.flatnonzero(larger & (_inside_shares(lo, hi, ia, p.part_box_margin_m) >= p.part_min_box_inside)):
            b = usable[ib]
            fb = fragments[b]
            cosine = feature_cosine(fa, fb)
            if cosine < p.part_min_cosine:
                continue
            slip = _class_conflict(fa, fb, cp)  # allowed only between things of a size, outvoted, all on it
            if slip and (p.part_whole_min_attached > 1.0 or _class_conflict(fa, fb, cp, alike=True)
                         or side[ib] > p.max_size_ratio * side[ia]):
                continue
            ca, cb = chroma[a], chroma[b]
            diff = 0.0 if ca is None or cb is None else float(np.abs(ca - cb).max())
            colours_agree = diff <= p.part_max_chroma_diff
            # another shade of the same look (a monitor's base in its shadow), lying all on it
            shade = not colours_agree and diff <= 2 * p.part_max_chroma_diff and cosine >= p.part_shade_min_cosine
            if colours_agree or shade or p.part_duplicate_min_share > 0:
                candidates.setdefault(b, []).append((a, colours_agree or shade, slip, slip or shade))
    # each fragment's best parent: the largest attached share, the first index among equals. Parents
    # in index order, so each one's points are indexed once for all its candidate parts.
    best: dict[int, tuple[float, int, bool]] = {}
    for b in sorted(candidates):
        for a, colours_agree, slip, strict in candidates[b]:
            least = max(p.part_min_attached_fraction, p.part_whole_min_attached) if strict else \
                p.part_min_attached_fraction
            floor = least if a not in best else max(least, float(np.nextafter(best[a][0], np.inf)))
            attached = sets.share_near(a, b, p.part_attach_distance_m, at_least=floor)
            if attached >= floor and (colours_agree or sets.share_near(
                    b, a, p.part_attach_distance_m, at_least=p.part_duplicate_min_share) >= p.part_duplicate_min_share):
                best[a] = (attached, b, slip)
        sets.forget_tree(b)
    if outvoted is not None:
        outvoted.update(a for a, (_, _, slip) in best.items() if slip)
    return {a: b for a, (_, b, _) in sorted(best.items())}


def surface_twins(fragments: list[FragmentRecord], p: ReconcileParams,
                  cp: ClassVoteParams | None = None,
                  skip: Callable[[int, int], bool] | None = None,
                  sets: _PointSets | None = None) -> Iterator[tuple[int, int, bool]]:
    """Pairs (indices) of static fragments that are one surface tracked twice: their points
    coincide (``twin_min_overlap`` of the smaller's, ``twin_min_overlap_larger`` of the larger's,
    within ``part_attach_distance_m``), their sizes agree (``max_size_ratio``), their colours too
    (``twin_max_chroma_diff``) and their classes do not conflict. Seen in the same frames or not:
    a revisit after a long gap, or two tracks of one table top. Each pair comes with whether it is
    a *whole* twin, the smaller lying all on the other (``part_whole_min_attached``): then their
    classes may conflict below ``twin_whole_conflict_min_support``, and the caller asks the same
    of the two groups.

    A generator, in a fixed order: ``skip(a, b)``, asked just before a pair's points are
    compared, passes over pairs the caller no longer needs (already one group)."""
    if p.twin_min_overlap <= 0:
        return
    usable = [k for k, f in enumerate(fragments) if not f.dynamic and f.points_xyz is not None
              and len(f.points_xyz) >= 10]
    if len(usable) < 2:
        return
    margin = p.part_attach_distance_m
    lo = np.stack([fragments[k].bbox_min_xyz for k in usable]) - margin
    hi = np.stack([fragments[k].bbox_max_xyz for k in usable]) + margin
    side = np.clip(hi - lo - 2 * margin, 1e-3, None).max(axis=1)
    chroma = {k: _chroma(fragments[k].points_rgb) for k in usable}
    sets = sets or _PointSets(fragments)

    def shares(a: int, b: int, least: float) -> bool:  # at least this share of a's points near b's
        return sets.share_near(a, b, margin, at_least=least) >= least

    for ia in range(len(usable) - 1):  # row by row: memory stays linear in the number of fragments
        touching = (np.minimum(hi[ia], hi[ia + 1:]) > np.maximum(lo[ia], lo[ia + 1:])).all(axis=1)
        ratio = np.maximum(side[ia] / side[ia + 1:], side[ia + 1:] / side[ia])
        for j in np.flatnonzero(touching & (ratio <= p.max_size_ratio)):
            a, b = usable[ia], usable[ia + 1 + int(j)]
            fa, fb = fragments[a], fragments[b]
            ca, cb = chroma[a], chroma[b]
            if ca is not None and cb is not None and float(np.abs(ca - cb).max()) > p.twin_max_chroma_diff:
                continue
            slip = _class_conflict(fa, fb, cp, alike=True)  # allowed only for a whole twin
            if (slip and (p.part_whole_min_attached > 1.0 or classes_conflict(
                    fa.class_weights, fb.class_weights, cp, alike=True, min_support=p.twin_whole_conflict_min_support))) \
                    or (skip is not None and skip(a, b)):
                continue
            small, large = (a, b) if len(fa.points_xyz) <= len(fb.points_xyz) else (b, a)
            on_large = sets.share_near(small, large, margin, at_least=p.twin_min_overlap)  # exact from there on
            whole = on_large >= p.part_whole_min_attached
            if on_large >= p.twin_min_overlap and (whole or not slip) \
                    and shares(large, small, p.twin_min_overlap_larger):
                yield a, b, whole


def _class_conflict(a: FragmentRecord, b: FragmentRecord, cp: ClassVoteParams | None, alike: bool = False) -> bool:
    return classes_conflict(a.class_weights, b.class_weights, cp, alike)


def _mid_height(centroid: np.ndarray, group: list[FragmentRecord], up_world: np.ndarray) -> np.ndarray:
    """``centroid`` moved along ``up_world`` to halfway between the group's lowest and highest
    box corners: an object that stands on legs reaches from their feet to its top, while its
    surface (and the surface-weighted centre) lies mostly at the top."""
    up = np.asarray(up_world, dtype=np.float64)
    up = up / max(np.linalg.norm(up), 1e-12)
    lo = min(float(np.minimum(g.bbox_min_xyz * up, g.bbox_max_xyz * up).sum()) for g in group)
    hi = max(float(np.maximum(g.bbox_min_xyz * up, g.bbox_max_xyz * up).sum()) for g in group)
    return centroid + (0.5 * (lo + hi) - float(centroid @ up)) * up


def support_parents(fragments: list[FragmentRecord], up_world: np.ndarray, floor_height_m: float,
                    p: ReconcileParams, cp: ClassVoteParams | None = None,
                    sets: _PointSets | None = None) -> dict[int, int]:
    """Index of each leg's parent (the support merge, see :class:`ReconcileParams`); absent when
    none. A leg stands on the floor (or is a pole, ``pole_min_aspect``), is slender
    (``leg_max_width_m``, ``leg_min_aspect``), and at
    least half of its top 5 cm lie within ``leg_attach_m`` of a static fragment that is at least
    twice as wide and lies mostly above it (its median height above the leg's top minus
    ``leg_attach_m``); the parent
    may hold the upper part of the legs itself."""
    if not p.support_merge or not np.isfinite(floor_height_m):
        return {}
    up = np.asarray(up_world, dtype=np.float64)
    up = up / max(np.linalg.norm(up), 1e-12)
    plane = horizontal_basis(up)
    usable = [k for k, f in enumerate(fragments)
              if not f.dynamic and f.points_xyz is not None and len(f.points_xyz) >= 10]
    sets = sets or _PointSets(fragments)
    geo: dict[int, tuple[np.ndarray, np.ndarray, float, float, float, float]] = {}
    for k in usable:
        pts = sets.points(k)
        h = pts @ up - floor_height_m
        ab = pts @ plane.T
        lo, hi = np.percentile(ab, [2.0, 98.0], axis=0)
        h2, h50, h98 = np.percentile(h, [2.0, 50.0, 98.0])
        geo[k] = (pts, h, float(np.max(hi - lo)), float(h2), float(h50), float(h98))
    width = np.array([geo[k][2] for k in usable])
    median = np.array([geo[k][4] for k in usable])
    parents: dict[int, int] = {}
    for ia, a in enumerate(usable):
        pts_a, h_a, width_a, bottom_a, _, top_a = geo[a]
        if width_a > p.leg_max_width_m or top_a - bottom_a < p.leg_min_aspect * max(width_a, 1e-3):
            continue
        if bottom_a > p.leg_floor_contact_m and top_a - bottom_a < p.pole_min_aspect * max(width_a, 1e-3):
            continue  # off the floor: only a pole (a lamp's, whose base the map did not keep)
        tip = pts_a[h_a >= top_a - 0.05]
        best: tuple[float, int, int] | None = None
        # wider, and mostly at or above the leg's top (a thin top's median is its underside)
        wider_above = (width >= 2.0 * width_a) & (median > top_a - p.leg_attach_m)
        wider_above[ia] = False
        for ib in np.flatnonzero(wider_above):
            b = usable[ib]
            if _class_conflict(fragments[a], fragments[b], cp):
                continue
            floor = 0.5 if best is None else max(0.5, best[0])  # an equal share wins on size
            attached = sets.share_of(tip, b, p.leg_attach_m, at_least=floor)
            if attached >= floor and (best is None or (attached, len(geo[b][0])) > best[:2]):
                best = (attached, len(geo[b][0]), b)
        if best is not None:
            parents[a] = best[2]
    return parents


def _join_same_class_overlaps(fragments: list[FragmentRecord], members: dict[int, list[int]],
                              weights: dict[int, dict[str, float]], boxes: dict[int, tuple[np.ndarray, np.ndarray]],
                              find: Any, join: Any, p: ReconcileParams, cp: ClassVoteParams) -> None:
    """Join groups, co-visible or not, whose summed votes name the same class confidently and whose
    boxes overlap by ``same_class_min_inside`` of the smaller one: two tracks of one chair (its back
    and its seat) seen in the same frames. Two chairs side by side overlap far less. A join whose
    box would be larger than the class's largest plausible side (``CLASS_MAX_SIZE_M``) is refused,
    so joins cannot chain through leaked fragment boxes into a room-sized "chair"."""
    named: dict[int, str] = {}
    for r in sorted(members):
        found = class_name_of(weights[r], cp)
        if found is not None and weights[r].get(found[0], 0.0) >= cp.conflict_min_support and not any(
                fragments[k].dynamic for k in members[r]):
            named[r] = found[0]
    by_class: dict[str, list[int]] = {}
    for r, name in named.items():
        by_class.setdefault(name, []).append(r)
    for name, roots in by_class.items():  # only groups of one class are compared; a join grows the kept box
        largest_m = CLASS_MAX_SIZE_M.get(name, np.inf)  # ... never past the class's size (no chain of chairs)
        changed = True
        while changed:
            changed = False
            live = [r for r in roots if find(r) == r]
            for i, a in enumerate(live):
                for b in live[i + 1:]:
                    if find(a) != a or find(b) != b:
                        continue
                    (amin, amax), (bmin, bmax) = boxes[a], boxes[b]
                    inter = np.clip(np.minimum(amax, bmax) - np.maximum(amin, bmin), 0, None).prod()
                    smaller = min(np.clip(amax - amin, 1e-9, None).prod(), np.clip(bmax - bmin, 1e-9, None).prod())
                    joined_side = float((np.maximum(amax, bmax) - np.minimum(amin, bmin)).max())
                    if inter / smaller >= p.same_class_min_inside and joined_side <= largest_m:
                        join(b, a)  # grows a's box to hold b's
                        changed = True


def reconcile(fragments: list[FragmentRecord], params: ReconcileParams | None = None,
              up_world: np.ndarray | None = None, floor_height_m: float | None = None,
              class_params: ClassVoteParams | None = None,
              box_pairs: list[tuple[int, int]] | None = None) -> list[MergedObject]:
    """Group fragments into objects (see the module docstring). ``up_world`` and
    ``floor_height_m`` (the map's floor) enable the support merge; ``class_params`` (when the
    fragments carry class votes) say when votes name a class; ``box_pairs`` (indices) are
    fragments the map's detector saw inside one box together (parts of one object), joined
    like part-of merges unless one is dynamic or their classes differ."""
    p = params or ReconcileParams()
    n = len(fragments)
    if n == 0:
        return []
    parent = list(range(n))
    members: dict[int, list[int]] = {i: [i] for i in range(n)}
    frames: dict[int, np.ndarray] = {i: np.asarray(f.frames) for i, f in enumerate(fragments)}
    weights: dict[int, dict[str, float]] = {i: dict(f.class_weights) for i, f in enumerate(fragments)}
    boxes: dict[int, tuple[np.ndarray, np.ndarray]] = {i: (f.bbox_min_xyz, f.bbox_max_xyz)
                                                       for i, f in enumerate(fragments)}

    def conflict(ra: int, rb: int, alike: bool = False, min_support: float | None = None) -> bool:
        # the groups' summed votes name different classes
        return classes_conflict(weights[ra], weights[rb], class_params, alike, min_support)

    def join(child: int, root: int) -> None:
        parent[child] = root
        members[root].extend(members.pop(child))
        frames[root] = np.union1d(frames[root], frames.pop(child))
        weights[root] = add_weights(weights[root], weights.pop(child))
        (amin, amax), (bmin, bmax) = boxes[root], boxes.pop(child)
        boxes[root] = (np.minimum(amin, bmin), np.maximum(amax, bmax))

    def find(x: int) -> int:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    sets = _PointSets(fragments)
    outvoted: set[int] = set()  # parts whose class their parent outvotes (all their points on it)
    joins = part_of_parents(fragments, p, class_params, sets, outvoted)
    legs: set[int] = set()  # fragments joined as the legs (or pole) of what they hold up
    if up_world is not None and floor_height_m is not None:
        for a, b in support_parents(fragments, up_world, floor_height_m, p, class_params, sets).items():
            if joins.setdefault(a, b) == b:
                legs.add(a)
    for a, b in sorted(box_pairs or []):
        if not (fragments[a].dynamic or fragments[b].dynamic):
            joins.setdefault(max(a, b), min(a, b))
    for a, b in sorted(joins.items()):  # part-of: co-visibility allowed
        ra, rb = find(a), find(b)
        if ra != rb and not conflict(ra, rb, alike=a in outvoted):
            join(ra, rb)

    # one surface tracked twice: co-visibility allowed; pairs already one group are not compared
    for a, b, whole in surface_twins(fragments, p, class_params, skip=lambda a, b: find(a) == find(b), sets=sets):
        ra, rb = find(a), find(b)
        if ra == rb or conflict(ra, rb, alike=True,
                                min_support=p.twin_whole_conflict_min_support if whole else None):
            continue
        (amin, amax), (bmin, bmax) = boxes[ra], boxes[rb]
        smaller = min(float((amax - amin).max()), float((bmax - bmin).max()))
        if float((np.maximum(amax, bmax) - np.minimum(amin, bmin)).max()) <= p.twin_max_growth * smaller:
            join(max(ra, rb), min(ra, rb))  # twins are of a size: no blob swallows what it leaked onto

    heap: list[tuple[float, int, int]] = []
    for i, j in merge_candidates(fragments, p):
        if find(i) == find(j):
            continue
        score = _compatible(fragments[i], fragments[j], p, class_params)
        if score is not None and not np.intersect1d(fragments[i].frames, fragments[j].frames).size:
            heapq.heappush(heap, (-score, i, j))

    def on_one_another(a: int, b: int) -> bool:  # one's points lie on the other's: one surface, or a part
        least, near = p.part_min_attached_fraction, p.part_attach_distance_m
        if least <= 0 or not all(fragments[k].points_xyz is not None and len(fragments[k].points_xyz) for k in (a, b)):
            return False
        return sets.share_near(a, b, near, at_least=least) >= least or sets.share_near(b, a, near, at_least=least) >= least

    def seen_together(ri: int, rj: int) -> bool:  # two objects in one view; fragments on one another excepted
        if not np.intersect1d(frames[ri], frames[rj]).size:
            return False
        return any(np.intersect1d(fragments[a].frames, fragments[b].frames).size and not on_one_another(a, b)
                   for a in members[ri] for b in members[rj])

    while heap:
        _, i, j = heapq.heappop(heap)
        ri, rj = find(i), find(j)
        if ri == rj:
            continue
        if conflict(ri, rj, alike=True) or seen_together(ri, rj):  # group-level cannot-link
            continue
        join(rj, ri)

    if p.same_class_min_inside > 0 and class_params is not None:
        _join_same_class_overlaps(fragments, members, weights, boxes, find, join, p, class_params)

    objects = []
    for root in sorted(members, key=lambda r: min(fragments[k].first_seen_s for k in members[r])):
        group = [fragments[k] for k in sorted(members[root], key=lambda k: fragments[k].first_seen_s)]
        # centre and feature are surface-weighted (points): a table top outweighs its legs
        weights = np.array([_surface(g) for g in group], dtype=np.float64)
        centroid = (np.stack([g.centroid_xyz for g in group]) * weights[:, None]).sum(0) / weights.sum()
        if up_world is not None and legs.intersection(members[root]):
            centroid = _mid_height(centroid, group, up_world)  # a lamp is as high as its pole and shade
        with_feature = [g for g in group if g.feature is not None]
        feature = None
        if with_feature:
            fw = np.array([_surface(g) for g in with_feature], dtype=np.float64)
            feature = (np.stack([g.feature for g in with_feature]) * fw[:, None]).sum(0)
            feature = feature / max(np.linalg.norm(feature), 1e-12)
        history = sorted((d for g in group for d in g.descriptions), key=lambda d: (d[1], d[2]))
        last_seen = max(g.last_seen_s for g in group)
        described = [g for g in group if g.descriptions] or group
        recent = [g for g in described if g.last_seen_s >= last_seen - p.main_window_s] or described
        main = max(recent, key=lambda g: (_surface(g), g.num_observations))
        main_desc = max(main.descriptions, key=lambda d: (d[1], d[2]))[0] if main.descriptions else (
            history[-1][0] if history else "")
        group_weights: dict[str, float] = {}
        for g in group:
            group_weights = add_weights(group_weights, g.class_weights)
        named = class_name_of(group_weights, class_params)
        # gone when the place of what was seen last of it was seen empty, after every look at any of its parts
        absent = [g.absent_since_s for g in group if g.absent_since_s is not None and g.last_seen_s >= last_seen
                  and g.absent_since_s > last_seen]
        objects.append(MergedObject(
            fragment_ids=[g.fragment_id for g in group],
            centroid_xyz=centroid,
            bbox_min_xyz=np.min([g.bbox_min_xyz for g in group], axis=0),
            bbox_max_xyz=np.max([g.bbox_max_xyz for g in group], axis=0),
            feature=feature,
            history=history,
            timeline=merge_intervals([iv for g in group for iv in g.timeline]),
            first_seen_s=min(g.first_seen_s for g in group),
            last_seen_s=max(g.last_seen_s for g in group),
            num_observations=int(sum(g.num_observations for g in group)),
            dynamic=any(g.dynamic for g in group),
            trajectory=sorted(row for g in group for row in g.trajectory),
            description=main_desc,
            class_weights=group_weights,
            class_name=None if named is None else named[0],
            class_score=0.0 if named is None else float(named[1]),
            absent_since_s=min(absent) if absent else None,
        ))
    return objects
