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
and whose feature agrees (cosine ≥ ``part_min_cosine``; down to ``part_piece_min_cosine`` for a
piece of the same colour and brightness lying all on it, described by its own small size) is a
piece or a duplicate track of that fragment's surface — a table leg inside a whole-table
fragment, a chair slat, the same shelf tracked twice, a mug's clean track inside its leaky one, a
chair's seat and legs seen from behind, a bottle's top. A fragment lying all on a larger one
(``part_whole_min_attached``) whose *median* colour and brightness are the larger one's beneath
it, and whose median chromaticity is the larger one's own, joins it whatever its mean colour: a
leaky track of a table top that took in some of the book on it (the book's own track, lying on
that leaky track, has the colour beneath it but not the track's own); this only places a part
no other parent takes. Each fragment joins at most its best such
parent, so a part-of group is a tree whose every member lies on its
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

With the up direction known, a *coplanar* merge joins a flat piece to the larger horizontal
surface it continues (:func:`coplanar_parents`): the rest of a table top beside the table's
track, touching it along an edge, at its height, of its colour, brightness and look, the table
spreading at least twice as wide there (two magazines side by side stay two). With the floor
known, a *support* merge also joins legs to what they hold up (see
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

Layout: :mod:`.records` (the fragment's record, the thresholds, the merged object),
:mod:`.points` (boxes, features, colour and the points' nearness), :mod:`.relations` (part-of,
coplanar pieces, twins, support, same-class overlaps) and :mod:`.merge` (the agglomerative merge and the objects).
"""

from daaam_cli.optimize.reconcile.merge import compatible, merge_candidates, reconcile
from daaam_cli.optimize.reconcile.points import PointSets, box_iou_3d, feature_cosine, merge_intervals
from daaam_cli.optimize.reconcile.records import (
    DYNAMIC_CLASSES,
    FragmentRecord,
    MergedObject,
    ReconcileParams,
    class_name_of,
    moving_class_trajectory,
)
from daaam_cli.optimize.reconcile.relations import coplanar_parents, part_of_parents, support_parents, surface_twins

__all__ = [
    "DYNAMIC_CLASSES", "FragmentRecord", "MergedObject", "PointSets", "ReconcileParams", "box_iou_3d",
    "class_name_of", "compatible", "coplanar_parents", "feature_cosine", "merge_candidates", "merge_intervals",
    "moving_class_trajectory", "part_of_parents", "reconcile", "support_parents", "surface_twins",
]
