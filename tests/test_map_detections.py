"""Detections guiding the map: split a segment between boxes of different classes, carve an
object lying on a surface, group the parts inside one box, and reconciliation joining them."""

from __future__ import annotations

import numpy as np

from daaam_cli.mapping.detections import MapDetectorConfig, box_groups, guide_segments, split_segment
from daaam_cli.mapping.segment import Segment
from daaam_cli.models.detector import COCO_CLASSES

CUP, TABLE, CHAIR, BOOK = (COCO_CLASSES.index(n) for n in ("cup", "dining table", "chair", "book"))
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
    assert counts == {"split": 1, "carved": 0} and len(out) == 2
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
    assert counts == {"split": 0, "carved": 1} and len(out) == 2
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
