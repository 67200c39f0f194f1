"""Detections guiding the map: split a segment between boxes of different classes, carve an
object lying on a surface, group the parts inside one box, and reconciliation joining them."""

from __future__ import annotations

import numpy as np

from daaam_cli.mapping.detections import MapDetectorConfig, box_groups, group_votes, guide_segments, split_segment
from daaam_cli.mapping.segment import Segment
from daaam_cli.models.detector import COCO_CLASSES

CUP, TABLE, CHAIR, BOOK, TV = (COCO_CLASSES.index(n) for n in ("cup", "dining table", "chair", "book", "tv"))
H, W = 240, 320


def _rect(x0, y0, x1, y1):
    m = np.zeros((H, W), bool)
    m[y0:y1, x0:x1] = True
    return m


def test_a_segment_spanning_a_chair_and_a_table_is_split_between_them():
    rgb = np.full((H, W, 3), 120, np.uint8)
    chair, table = _rect(20, 60, 100, 200), _rect(100, 100, 300, 200)
    seg = Segment.from_mask(chair | table, 0.9)
    boxes = np.array([[18, 58, 102, 202], [98, 98, 302, 202]], np.float32)
    out, counts = guide_segments([seg], rgb, boxes, np.array([CHAIR, TABLE]), MapDetectorConfig())
    assert counts == {"split": 1, "carved": 0, "seeded": 0} and len(out) == 2
    parts = sorted(out, key=lambda s: s.box_xyxy[0])
    assert (parts[0].mask == chair).mean() > 0.98 and (parts[1].mask == table).mean() > 0.98
    assert parts[0].mask.sum() + parts[1].mask.sum() == seg.mask.sum()  # every pixel kept, once
    # the same segment with boxes of one class stays whole
    out, counts = guide_segments([seg], rgb, boxes, np.array([TABLE, TABLE]), MapDetectorConfig())
    assert counts["split"] == 0 and len(out) == 1 and out[0] is seg


def test_split_prefers_the_smaller_box_and_sends_outside_pixels_to_the_nearest():
    mask = _rect(0, 0, 100, 50)
    parts = split_segment(mask, [(0, 0, 100, 50), (10, 10, 30, 30)])  # a cup box inside a table box
    assert parts[1].sum() == 20 * 20 and parts[0].sum() == 100 * 50 - 400
    parts = split_segment(_rect(0, 0, 60, 10), [(0, 0, 10, 10), (50, 0, 60, 10)])
    assert parts[0][:10, :30].all() and parts[1][:10, 31:60].all()


def test_a_magazine_lying_on_the_table_top_is_carved_out_by_colour():
    rgb = np.full((H, W, 3), (180, 140, 90), np.uint8)  # wood
    rgb[100:140, 150:200] = (120, 40, 140)  # a purple magazine
    top = _rect(20, 60, 300, 220)  # the table top segment holds the magazine (same plane)
    boxes = np.array([[146, 97, 204, 143]], np.float32)
    out, counts = guide_segments([Segment.from_mask(top, 0.8)], rgb, boxes, np.array([BOOK]), MapDetectorConfig())
    assert counts == {"split": 0, "carved": 1, "seeded": 0} and len(out) == 2
    magazine = next(s for s in out if s.area_px < 5000)
    truth = np.zeros((H, W), bool)
    truth[100:140, 150:200] = True
    iou = (magazine.mask & truth).sum() / (magazine.mask | truth).sum()
    assert iou > 0.9
    rest = next(s for s in out if s.area_px >= 5000)
    assert not (rest.mask & magazine.mask).any() and (rest.mask | magazine.mask).sum() == top.sum()
    # nothing stands out (a box over plain wood): nothing is carved
    plain = np.full((H, W, 3), (180, 140, 90), np.uint8)
    out, counts = guide_segments([Segment.from_mask(top, 0.8)], plain, boxes, np.array([BOOK]), MapDetectorConfig())
    assert counts["carved"] == 0 and len(out) == 1


def test_parts_inside_one_box_are_grouped():
    back, seat, far = _rect(50, 20, 90, 100), _rect(40, 100, 100, 140), _rect(200, 50, 260, 120)
    groups = box_groups({1: back, 2: seat, 3: far}, np.array([[38, 18, 102, 142]], np.float32), np.array([CHAIR]),
                        0.8)
    assert groups == [(CHAIR, [1, 2])]
    assert box_groups({1: back}, np.array([[38, 18, 102, 142]], np.float32), np.array([CHAIR]), 0.8) == []


def test_box_pairs_join_co_visible_parts_unless_their_classes_differ():
    from daaam_cli.core.classes import ClassVoteParams
    from daaam_cli.optimize.reconcile import FragmentRecord, reconcile

    def rec(fid, centre, feature, classes=None):
        c = np.asarray(centre, float)
        return FragmentRecord(fid, c, c - 0.2, c + 0.2, np.arange(10), np.asarray(feature, float),
                              descriptions=[("x", 0.0, 1.0)], timeline=[(0.0, 1.0)], last_seen_s=1.0,
                              num_observations=10, class_weights=classes or {})

    back = rec(0, [0, 0, 0.9], [1.0, 0.0])
    seat = rec(1, [0, 0.3, 0.45], [0.0, 1.0])  # co-visible, unlike features: apart without the detector
    assert len(reconcile([back, seat], class_params=ClassVoteParams())) == 2
    joined = reconcile([back, seat], class_params=ClassVoteParams(), box_pairs=[(0, 1)])
    assert len(joined) == 1 and sorted(joined[0].fragment_ids) == [0, 1]
    back.class_weights, seat.class_weights = {"chair": 1.0}, {"dining table": 1.0}
    assert len(reconcile([back, seat], class_params=ClassVoteParams(), box_pairs=[(0, 1)])) == 2


def test_a_mug_on_the_table_is_not_grouped_with_the_table_top():
    top, mug, other = _rect(20, 100, 300, 200), _rect(150, 120, 170, 150), _rect(40, 110, 80, 190)
    boxes = np.array([[18, 98, 302, 202], [148, 118, 172, 152]], np.float32)
    groups = box_groups({1: top & ~mug, 2: mug, 3: other}, boxes, np.array([TABLE, CUP]), 0.8)
    assert groups == [(TABLE, [1, 3])]  # the mug overlaps its own cup box best


def test_a_box_no_segment_holds_gets_a_segment_seeded_from_its_depth():
    """A television flat on the wall: the segmenter took it for wall, the detector boxes it."""
    rgb = np.full((H, W, 3), 200, np.uint8)
    depth = np.full((H, W), 2.0, np.float32)  # the wall
    depth[30:80, 100:180] = 1.95  # the screen's frame, 5 cm off the wall
    depth[40:70, 110:170] = 0.0  # a black screen: no depth
    depth[:, :20] = 0.8  # something near, outside the box
    box = np.array([[98, 28, 182, 82]], np.float32)
    mug = Segment.from_mask(_rect(250, 150, 270, 180), 0.9)
    out, counts = guide_segments([mug], rgb, box, np.array([TV]), MapDetectorConfig(), depth)
    assert counts["seeded"] == 1 and len(out) == 2
    tv = out[1].mask
    assert tv[28:82, 98:182].sum() == tv.sum() and tv.sum() > 0.4 * 84 * 54  # inside the box, most of it
    assert not tv[40:70, 110:170].any()  # no pixels without depth
    # a box a segment already holds, a huge box, and a box with no depth seed nothing
    held = Segment.from_mask(_rect(98, 28, 182, 82), 0.9)
    assert guide_segments([held], rgb, box, np.array([TV]), MapDetectorConfig(), depth)[1]["seeded"] == 0
    huge = np.array([[0, 0, W, H]], np.float32)
    assert guide_segments([mug], rgb, huge, np.array([TV]), MapDetectorConfig(), depth)[1]["seeded"] == 0
    dark = np.zeros_like(depth)
    assert guide_segments([mug], rgb, box, np.array([TV]), MapDetectorConfig(), dark)[1]["seeded"] == 0
    # without depth (the describe path) or with seeding off, nothing is seeded
    assert guide_segments([mug], rgb, box, np.array([TV]), MapDetectorConfig())[1]["seeded"] == 0
    off = MapDetectorConfig(seed_max_claimed=0.0)
    assert guide_segments([mug], rgb, box, np.array([TV]), off, depth)[1]["seeded"] == 0


def test_the_parts_in_one_box_vote_as_one_mask():
    """A chair's slats: each covers too little of the chair's box to vote; together they do."""
    box = np.array([[38, 18, 102, 142]], np.float32)
    slats = {k: _rect(40, 20 + 25 * k, 100, 32 + 25 * k) for k in range(5)}  # 5 slats, 12 px of every 25
    votes = group_votes(slats, box, np.array([CHAIR]), np.array([0.9]), 0.8, 0.2)
    assert sorted(t for t, _ in votes) == [0, 1, 2, 3, 4] and all(v.class_id == CHAIR for _, v in votes)
    union = np.zeros((H, W), bool)
    for m in slats.values():
        union |= m
    overlap = union[18:142, 38:102].sum() / (64 * 124)
    assert abs(sum(v.weight for _, v in votes) - 0.9 * overlap) < 1e-6  # the members share the union's vote
    # a member whose own mask votes for the box keeps its own vote and gets no share
    seat = _rect(38, 18, 102, 100)
    votes = group_votes({1: seat, 2: slats[4]}, box, np.array([CHAIR]), np.array([0.9]), 0.8, 0.2)
    assert [t for t, _ in votes] == [2]
    # one part alone is no group
    assert group_votes({1: slats[0]}, box, np.array([CHAIR]), np.array([0.9]), 0.8, 0.2) == []


def test_a_box_keeps_guiding_while_its_score_dips_after_a_confident_frame():
    from daaam_cli.mapping.detections import sure_detections

    cfg = MapDetectorConfig()  # guide 0.5, keep 0.3 at IoU 0.5
    tv = np.array([[100, 10, 200, 60]], np.float32)
    none = (np.zeros((0, 4), np.float32), np.zeros(0, np.int64))
    assert not sure_detections(tv, np.array([TV]), np.array([0.4]), none, cfg).any()  # 0.4 alone: no
    assert sure_detections(tv, np.array([TV]), np.array([0.51]), none, cfg).all()
    previous = (tv, np.array([TV]))
    moved = tv + np.array([6, 2, 6, 2], np.float32)  # the camera moved a little
    assert sure_detections(moved, np.array([TV]), np.array([0.34]), previous, cfg).all()  # the dip keeps it
    assert not sure_detections(moved, np.array([TV]), np.array([0.25]), previous, cfg).any()  # below keep
    assert not sure_detections(moved, np.array([CHAIR]), np.array([0.34]), previous, cfg).any()  # other class
    far = tv + np.array([80, 0, 80, 0], np.float32)
    assert not sure_detections(far, np.array([TV]), np.array([0.34]), previous, cfg).any()  # elsewhere
