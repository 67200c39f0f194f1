"""What reconciliation takes and gives: a fragment's record, the merge thresholds, a merged
object, and what classes say of them."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from daaam_cli.core.classes import ClassVoteParams, resolve_class
from daaam_cli.core.config_fields import doc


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
    part_piece_min_cosine: float = field(default=0.7, metadata=doc(
        "Part-of merge: a part whose colour agrees (part_max_chroma_diff) and which lies all on its parent "
        "(part_whole_min_attached) joins with a feature cosine down to this: a bottle's top, 22 points "
        "described as 'an orange tall object about 6 cm tall and 3 cm wide, on another object' (cosine "
        "0.79 to the bottle's own look). At part_min_cosine or above: off."))
    part_piece_max_brightness_ratio: float = field(default=1.3, metadata=doc(
        "... and whose mean brightness (r + g + b) is within this factor of the parent's (chromaticity does "
        "not tell a white pillow from the black bed it lies on)."))
    coplanar_min_attached: float = field(default=0.05, metadata=doc(
        "Coplanar merge: a flat piece joins a larger fragment's horizontal surface beside it when at least this "
        "share of its points lie within part_attach_distance_m of the parent's points at its height, their "
        "colours, brightness and features agreeing as for a piece (part_max_chroma_diff, "
        "part_piece_max_brightness_ratio, part_min_cosine): the rest of a table top that the table's track did "
        "not cover touches the table along an edge (7-45 % of its points), not all over (0: off)."))
    coplanar_min_parent_ratio: float = field(default=2.0, metadata=doc(
        "Coplanar merge: the parent's surface at the piece's height is at least this many times as wide as the "
        "piece (largest horizontal side): a surface the piece continues, not a neighbour of its size (two "
        "magazines side by side on the 7-Scenes table)."))
    coplanar_max_thickness_m: float = field(default=0.03, metadata=doc(
        "Coplanar merge: a piece is flat, at most this tall (2-98 % of its points), metres ..."))
    coplanar_height_tol_m: float = field(default=0.02, metadata=doc(
        "... and the parent's surface is its points within this height of the piece's median height, metres."))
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
