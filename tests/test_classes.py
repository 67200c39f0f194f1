"""Object classes: mask/box votes, class resolution, the phrase builder with and without a class,
class-aware reconciliation, a detected person, and the describe step with and without a detector."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from daaam_cli.core.classes import (
    ClassVoteParams,
    classes_conflict,
    embedding_text,
    fragment_classes,
    mask_votes,
    name_the_class,
    resolve_class,
    tally,
)
from daaam_cli.models.attribute_describer import FragmentAttributes, format_description
from daaam_cli.models.detector import COCO_CLASSES, Detections
from daaam_cli.optimize.reconcile import FragmentRecord, ReconcileParams, reconcile

CUP, TABLE, CHAIR, PERSON = (COCO_CLASSES.index(n) for n in ("cup", "dining table", "chair", "person"))


def _box_mask(h: int, w: int, x0: int, y0: int, x1: int, y1: int) -> np.ndarray:
    m = np.zeros((h, w), bool)
    m[y0:y1, x0:x1] = True
    return m


# ------------------------------------------------------------------ votes from masks and boxes

def test_a_mask_votes_for_the_box_it_fills_not_for_the_box_it_sits_in():
    boxes = np.array([[100, 100, 140, 150], [0, 80, 400, 300]], np.float32)  # a cup on a table
    ids = np.array([CUP, TABLE])
    scores = np.array([0.8, 0.9], np.float32)
    cup = _box_mask(480, 640, 104, 104, 136, 146)
    votes = mask_votes(cup, boxes, ids, scores, min_overlap=0.2)
    assert [v.class_id for v in votes] == [CUP]  # its mask covers little of the table's box
    v = votes[0]
    inside, area = cup[100:150, 100:140].sum(), cup.sum()
    assert v.overlap == pytest.approx((inside / area) * (inside / (40 * 50)))
    assert v.weight == pytest.approx(0.8 * v.overlap)

    top = _box_mask(480, 640, 0, 90, 400, 300) & ~cup  # the table top around the cup
    assert [v.class_id for v in mask_votes(top, boxes, ids, scores, 0.2)] == [TABLE]
    # a wall patch reaching only partly into the table's box votes for nothing
    wall = _box_mask(480, 640, 300, 0, 640, 120)
    assert mask_votes(wall, boxes, ids, scores, 0.2) == []
    assert mask_votes(np.zeros((480, 640), bool), boxes, ids, scores, 0.2) == []


def test_boxes_outside_the_image_and_empty_detections():
    mask = _box_mask(100, 100, 0, 0, 10, 10)
    assert mask_votes(mask, np.array([[-50, -50, -10, -10]], np.float32), np.array([CUP]), np.array([0.9]), 0.1) == []
    empty = Detections.empty()
    assert len(empty) == 0 and mask_votes(mask, empty.boxes_xyxy, empty.class_ids, empty.scores, 0.1) == []
    clipped = mask_votes(mask, np.array([[-5, -5, 10, 10]], np.float32), np.array([CUP]), np.array([0.9]), 0.5)
    assert clipped and clipped[0].overlap == pytest.approx(1.0)


def test_class_resolution_needs_support_and_a_majority():
    p = ClassVoteParams(min_overlap=0.2, min_support=0.3, min_share=0.5)
    assert resolve_class({}, p) is None
    assert resolve_class({CUP: 0.2}, p) is None  # too little support
    assert resolve_class({CUP: 0.5, TABLE: 0.6}, p) == (TABLE, pytest.approx(0.6 / 1.1))
    assert resolve_class({CUP: 0.4, TABLE: 0.35, CHAIR: 0.3}, p) is None  # no majority
    assert tally([(CUP, 0.25), (CUP, 0.25), (TABLE, 0.1)]) == {CUP: 0.5, TABLE: 0.1}
    rows = [(7, CUP, 0.25, 10), (7, CUP, 0.25, 11), (8, TABLE, 0.1, 10), (9, CUP, 0.9, 10), (9, CUP, 0.9, 10)]
    assert fragment_classes(rows, p) == {7: (CUP, pytest.approx(1.0))}  # 9: a strong vote, but from one frame
    assert fragment_classes(rows, ClassVoteParams(min_frames=1)) == {7: (CUP, pytest.approx(1.0)),
                                                                     9: (CUP, pytest.approx(1.0))}


def test_synonyms_reach_the_embedding_text_and_attribute_texts_take_the_class():
    assert embedding_text("a white cup on the table, 9 cm tall", "cup") == "a white cup on the table, 9 cm tall (mug)"
    assert embedding_text("a red object", None) == "a red object"
    assert "monitor" in embedding_text("a black tv", "tv") and "sofa" in embedding_text("a couch", "couch")
    assert name_the_class("a black object about 0.23 m tall, 0.64 m above the floor", "chair") == \
        "a black chair about 0.23 m tall, 0.64 m above the floor"
    assert name_the_class("a white and red box-like object about 9 cm tall", "cup") == \
        "a white and red cup about 9 cm tall"
    assert name_the_class("a flat object", "book") == "a book"
    assert name_the_class("an object", "umbrella") == "an umbrella"
    assert name_the_class("A mug of coffee on a desk", "cup") == "A mug of coffee on a desk"  # not ours: kept
    assert name_the_class("a red object", None) == "a red object"


# ------------------------------------------------------------------ the phrase builder, every branch

@pytest.mark.parametrize(("attrs", "expected"), [
    # with a class: class first, then where, then size
    (dict(colors=[("white", 0.9)], class_name="cup", height_m=0.09, width_m=0.08, depth_m=0.08,
          support="the dining table", height_above_floor_m=0.76),
     "a white cup on the dining table, 9 cm tall"),
    (dict(colors=[("white", 0.9)], class_name="cup", height_m=0.09, width_m=0.08, support="another object",
          height_above_floor_m=0.76),
     "a white cup on another object, 9 cm tall"),
    (dict(colors=[("brown", 0.7)], class_name="chair", height_m=0.9, width_m=0.45, support="the floor",
          height_above_floor_m=0.0),
     "a brown chair standing on the floor, 0.9 m tall"),
    (dict(colors=[("orange", 0.7)], class_name="book", shape="flat", height_m=0.02, width_m=0.3, depth_m=0.21,
          height_above_floor_m=0.0),
     "an orange book lying on the floor, 0.3 m long and 0.21 m wide"),
    (dict(class_name="tv", height_m=0.5, width_m=0.9, height_above_floor_m=1.4, nearby=["sofa"]),
     "a tv 1.4 m above the floor near the sofa, 0.5 m tall"),
    (dict(colors=[("black", 0.9)], class_name="keyboard"), "a black keyboard"),
    # without a class: the attribute sentence
    (dict(colors=[("beige", 0.9)], shape="tall", height_m=0.3, width_m=0.11, height_above_floor_m=0.43),
     "a beige tall object about 0.3 m tall and 0.11 m wide, 0.43 m above the floor"),
    (dict(colors=[("brown", 0.9)], height_m=0.08, width_m=0.2, support="another object", height_above_floor_m=0.8),
     "a brown object about 8 cm tall and 0.2 m wide, on another object, 0.8 m above the floor"),
    (dict(colors=[("red", 0.9)], shape="box-like", height_m=0.9, width_m=0.5, support="floor",
          height_above_floor_m=0.0, nearby=["table"]),
     "a red box-like object about 0.9 m tall and 0.5 m wide, standing on the floor near the table"),
    (dict(colors=[("gray", 0.9)], shape="flat", height_m=0.01, width_m=1.0, depth_m=0.5, height_above_floor_m=0.0),
     "a gray flat object about 1.0 m long and 0.5 m wide, lying on the floor"),
    (dict(colors=[("green", 0.9)], shape="long", height_m=0.1, width_m=1.2), "a green long object about 1.2 m long and "
     "0.1 m tall"),
    (dict(nearby=["the lamp"]), "an object, near the lamp"),
])
def test_phrase_builder(attrs, expected):
    assert format_description(FragmentAttributes(**attrs)) == expected


def test_no_phrase_says_on_the_another_object():
    for cls in (None, "cup"):
        text = format_description(FragmentAttributes(class_name=cls, support="another object",
                                                     height_above_floor_m=0.5))
        assert "the another" not in text and "on another object" in text


# ------------------------------------------------------------------ class-aware reconciliation

def _record(fid, centre, size, frames, feature, classes=None, dynamic=False):
    c = np.asarray(centre, float)
    half = np.asarray(size, float) / 2
    return FragmentRecord(fid, c, c - half, c + half, np.asarray(frames), np.asarray(feature, float),
                          descriptions=[(f"fragment {fid}", float(frames[0]), float(frames[-1]))],
                          timeline=[(float(frames[0]), float(frames[-1]))], first_seen_s=float(frames[0]),
                          last_seen_s=float(frames[-1]), num_observations=len(frames), dynamic=dynamic,
                          class_weights=dict(classes or {}))


def test_confident_different_classes_never_merge_and_the_same_class_helps():
    cp = ClassVoteParams()
    f = np.array([1.0, 0.0, 0.0])
    near = np.array([0.9, 0.436, 0.0])  # cosine 0.9
    # same place, agreeing features, seen at different times: merge without classes ...
    a = _record(0, [0, 0, 0.8], [0.1, 0.1, 0.1], [0, 1, 2], f)
    b = _record(1, [0.02, 0, 0.8], [0.1, 0.1, 0.1], [50, 51], near)
    assert len(reconcile([a, b], class_params=cp)) == 1
    # ... but never when their votes name different classes
    a.class_weights, b.class_weights = {"cup": 1.0}, {"bowl": 1.0}
    objects = reconcile([a, b], class_params=cp)
    assert len(objects) == 2 and {o.class_name for o in objects} == {"cup", "bowl"}
    a.class_weights = {"cup": 0.4}  # one weak look that disagrees does not block the merge
    assert len(reconcile([a, b], class_params=cp)) == 1
    # a cosine below min_cosine merges when both are the same class (two looks of one cup)
    weak = np.array([0.5, 0.866, 0.0])  # cosine 0.5 < 0.55
    b2 = _record(1, [0.02, 0, 0.8], [0.1, 0.1, 0.1], [50, 51], weak, {"cup": 0.8})
    a.class_weights = {"cup": 1.0}
    merged = reconcile([a, b2], class_params=cp)
    assert len(merged) == 1 and merged[0].class_name == "cup" and merged[0].class_weights == {"cup": 1.8}
    assert merged[0].class_score == pytest.approx(1.0)
    b2.class_weights = {}
    assert len(reconcile([a, b2], class_params=cp)) == 2  # without the shared class it stays apart


def test_an_outvoted_class_does_not_block_a_merge():
    """The detector named one object two ways (a chair's back, seen alone from behind, once called a
    refrigerator): votes that one class outvotes four to one do not keep two looks apart; a chair beside a
    table, both well named, still conflict."""
    cp = ClassVoteParams()
    assert not classes_conflict({"chair": 15.7}, {"refrigerator": 0.83}, cp, alike=True)
    assert not classes_conflict({"chair": 1.1}, {"refrigerator": 4.9}, cp, alike=True)  # 4.9 of 6.0 votes: 82 %
    assert classes_conflict({"chair": 5.0}, {"dining table": 10.0}, cp, alike=True)
    assert classes_conflict({"chair": 1.1}, {"refrigerator": 4.9}, ClassVoteParams(conflict_outvoted_share=1.0),
                            alike=True)
    # a mug on a table is outvoted by the table's size alone: only things of a size are ever outvoted
    assert classes_conflict({"cup": 6.5}, {"dining table": 123.0}, cp)
    f = np.array([1.0, 0.0, 0.0])
    a = _record(0, [0, 0, 0.5], [0.4, 0.4, 0.8], [0, 1, 2], f, {"chair": 15.7})
    b = _record(1, [0.02, 0, 0.5], [0.4, 0.4, 0.8], [50, 51], f, {"refrigerator": 0.83})
    merged = reconcile([a, b], class_params=cp)
    assert len(merged) == 1 and merged[0].class_name == "chair"
    b.class_weights = {"refrigerator": 8.0}  # both well named: two objects
    assert len(reconcile([a, b], class_params=cp)) == 2


def test_merges_compare_class_free_features():
    """One object, one look named by the detector and one not: their class-free features agree
    and they merge; the object's own feature (what search compares) keeps the class."""
    cp = ClassVoteParams()
    attr = np.array([1.0, 0.0, 0.0])  # "a cyan object about 0.75 m tall ..."
    named = np.array([0.3, 0.954, 0.0])  # "a cyan chair ..." (cosine 0.3 to attr)
    a = _record(0, [0, 0, 0.4], [0.5, 0.5, 0.8], [0, 1, 2], named, {"chair": 0.4})
    b = _record(1, [0.05, 0, 0.4], [0.5, 0.5, 0.8], [50, 51], attr)
    assert len(reconcile([a, b], class_params=cp)) == 2  # the texts with the class read as two things
    a.match_feature = np.array([0.95, 0.312, 0.0])  # its class-free text: cosine 0.95 to b's
    merged = reconcile([a, b], class_params=cp)
    assert len(merged) == 1
    both = named + attr  # the object's feature is made of the features with the class
    assert np.allclose(merged[0].feature, both / np.linalg.norm(both))


def test_part_of_merge_respects_classes():
    rng = np.random.default_rng(1)
    top = rng.uniform([-0.5, -0.5, 0.74], [0.5, 0.5, 0.76], size=(4000, 3))
    mug = rng.uniform([-0.04, -0.04, 0.74], [0.04, 0.04, 0.76], size=(80, 3))  # flat patch inside the top
    f = np.array([1.0, 0.0, 0.0])

    def rec(fid, pts, classes):
        r = _record(fid, pts.mean(0), pts.max(0) - pts.min(0), [0, 1, 2], f, classes)
        r.bbox_min_xyz, r.bbox_max_xyz = pts.min(0), pts.max(0)
        r.points_xyz, r.points_rgb = pts, np.full((len(pts), 3), 120, np.uint8)
        return r

    assert len(reconcile([rec(0, top, {}), rec(1, mug, {})], class_params=ClassVoteParams())) == 1
    objs = reconcile([rec(0, top, {"dining table": 2.0}), rec(1, mug, {"cup": 1.0})], class_params=ClassVoteParams())
    assert sorted(o.class_name for o in objs) == ["cup", "dining table"]
    # however many more votes the table has (it is larger: every view of it votes), the mug stays a mug
    objs = reconcile([rec(0, top, {"dining table": 120.0}), rec(1, mug, {"cup": 1.0})], class_params=ClassVoteParams())
    assert sorted(o.class_name for o in objs) == ["cup", "dining table"]


def test_a_part_whose_class_is_a_slip_joins_a_parent_of_its_size_when_all_on_it():
    # A chair (seat and back) and its back, tracked alone from behind in the same frames, which the
    # detector once called a refrigerator: every point of the back lies on the chair, and the chair's
    # votes outvote the slip. One chair. Below the attached share (a part touching it) or where the
    # rule is off, the classes keep them apart.
    rng = np.random.default_rng(2)
    seat = rng.uniform([0, 0, 0.42], [0.45, 0.45, 0.46], size=(1500, 3))
    back = rng.uniform([0, 0.41, 0.46], [0.45, 0.45, 0.9], size=(1500, 3))

    def rec(fid, pts, classes):
        r = _record(fid, pts.mean(0), pts.max(0) - pts.min(0), [0, 1, 2], [1.0, 0.0, 0.0], classes)
        r.bbox_min_xyz, r.bbox_max_xyz = pts.min(0), pts.max(0)
        r.points_xyz, r.points_rgb = pts, np.full((len(pts), 3), 120, np.uint8)
        return r

    chair = rec(0, np.vstack([seat, back]), {"chair": 15.7})
    alone = rec(1, back[::3], {"refrigerator": 0.83})
    cp = ClassVoteParams()
    objs = reconcile([chair, alone], ReconcileParams(twin_min_overlap=0.0), class_params=cp)
    assert [sorted(o.fragment_ids) for o in objs] == [[0, 1]] and objs[0].class_name == "chair"
    off = ReconcileParams(twin_min_overlap=0.0, part_whole_min_attached=2.0)
    assert len(reconcile([chair, alone], off, class_params=cp)) == 2
    # a back reaching 0.3 m above the chair's (a fifth of its points off it): apart
    taller = rec(1, np.vstack([back[::3], back[::6] + [0, 0, 0.3]]), {"refrigerator": 0.83})
    assert len(reconcile([chair, taller], ReconcileParams(twin_min_overlap=0.0), class_params=cp)) == 2
    taller.class_weights = {}  # ... which, with no class of its own, is a part (80 % on it)
    assert len(reconcile([chair, taller], ReconcileParams(twin_min_overlap=0.0), class_params=cp)) == 1


def test_a_whole_twin_joins_whatever_weak_classes_its_looks_were_given():
    # A cabinet mapped on the first visit (the detector called it a refrigerator, 5.7) and its front
    # and top tracked again ten minutes later, every point on the first, same colour (called a toilet,
    # 2.3): one cabinet, the refrigerator. Confident on both sides (3.5 each), a look partly off the
    # first (a quarter of it: not a whole twin), or the rule off: the classes keep them apart.
    rng = np.random.default_rng(3)
    lo, hi = np.array([0.0, 0.0, 0.0]), np.array([0.76, 0.48, 0.85])
    pts = rng.uniform(lo, hi, size=(6000, 3))
    face = rng.integers(0, 3, len(pts))
    pts[np.arange(len(pts)), face] = np.where(rng.random(len(pts)) < 0.5, lo[face], hi[face])  # on its faces

    def rec(fid, p, frames, classes):
        r = _record(fid, p.mean(0), p.max(0) - p.min(0), frames, [1.0, 0.0, 0.0], classes)
        r.bbox_min_xyz, r.bbox_max_xyz = p.min(0), p.max(0)
        r.points_xyz, r.points_rgb = p, np.full((len(p), 3), [220, 200, 40], np.uint8)
        return r

    first = rec(0, pts, range(0, 100), {"refrigerator": 5.7})
    seen = pts[(pts[:, 1] <= 0.01) | (pts[:, 2] >= 0.84)]  # front and top
    again = rec(1, seen, range(6000, 6030), {"toilet": 2.3})
    cp = ClassVoteParams()
    objs = reconcile([first, again], class_params=cp)
    assert [sorted(o.fragment_ids) for o in objs] == [[0, 1]] and objs[0].class_name == "refrigerator"
    assert len(reconcile([first, again], ReconcileParams(twin_whole_conflict_min_support=0.6), class_params=cp)) == 2
    first.class_weights, again.class_weights = {"refrigerator": 3.5}, {"toilet": 3.5}
    assert len(reconcile([first, again], class_params=cp)) == 2
    again.class_weights = {"toilet": 2.3}
    off = seen.copy()
    off[: len(off) // 4] += [0.0, -0.3, 0.0]  # a quarter of it 0.3 m in front of the cabinet
    assert len(reconcile([first, rec(1, off, range(6000, 6030), {"toilet": 2.3})], class_params=cp)) == 2
    assert len(reconcile([first, rec(1, off, range(6000, 6030), {})], class_params=cp)) == 1  # no class: a twin


# ------------------------------------------------------------------ the describe step

class _StubDetector:
    """Synthetic detections: a person box over the left half of every frame."""

    name = "stub"
    classes = COCO_CLASSES

    def __init__(self) -> None:
        self.calls = 0

    def detect(self, image_rgb):
        self.calls += 1
        h, w = image_rgb.shape[:2]
        return Detections(np.array([[0, 0, w / 2, h]], np.float32), np.array([PERSON], np.int32),
                          np.array([0.9], np.float32))


def _window_step(detector, detector_status=None):
    from daaam_cli.core.types import CameraIntrinsics, RGBDFrame
    from daaam_cli.describe.config import DescribeConfig
    from daaam_cli.describe.context import FragmentGeometry
    from daaam_cli.describe.pipeline import DescribeStep
    from daaam_cli.describe.windows import WindowProblem

    h, w = 60, 80
    K = CameraIntrinsics(fx=50.0, fy=50.0, cx=40.0, cy=30.0, width=w, height=h)
    frames = {i: RGBDFrame(index=i, stamp_ns=i * 10**8, rgb=np.full((h, w, 3), 128, np.uint8),
                           depth_m=np.ones((h, w), np.float32), intrinsics=K, T_world_cam=np.eye(4))
              for i in range(3)}
    masks = {0: _box_mask(h, w, 2, 2, 38, 58), 1: _box_mask(h, w, 50, 10, 70, 30)}  # rows 0/1: fragment 10 / 11
    obs_row = np.array([[0, 1]] * 3)
    problem = WindowProblem(window_index=0, frame_indices=np.arange(3), fragment_ids=np.array([10, 11]),
                            visible=np.ones((3, 2), bool), quality=np.array([[0.9, 0.9], [0.5, 0.5], [0.4, 0.4]]),
                            obs_row=obs_row)
    geo = {fid: FragmentGeometry(np.array([0.4, 0.3, 1.7]), 0.0, 1.7, np.zeros(2), np.ones(2), np.zeros(3))
           for fid in (10, 11)}
    kwargs = {"detector": detector}
    if detector_status is not None:
        kwargs["detector_status"] = detector_status
    step = DescribeStep(DescribeConfig(), frames.__getitem__, masks.__getitem__, geo, **kwargs)
    step.window(problem, 0, 2 * 10**8)
    return step


def test_describe_step_votes_on_selected_frames_and_names_the_class():
    pytest.importorskip("highspy")
    det = _StubDetector()
    step = _window_step(det, {"ran": True, "backend": "stub"})
    descriptions = step.finish()
    assert det.calls >= 1 and step.detected_frames == det.calls
    assert {v.fragment_id for v in step.class_votes} == {10}  # only the mask inside the person's box
    assert step.class_of(10) == "person" and step.class_of(11) is None
    by_fragment = {d.fragment_id: d for d in descriptions}
    assert by_fragment[10].class_name == "person" and by_fragment[10].text.startswith("a gray person")
    assert by_fragment[11].class_name is None and "object" in by_fragment[11].text
    # reconciliation's text is the class-free one: the same look without a detection reads alike
    assert by_fragment[10].match_text.startswith("a gray") and "object" in by_fragment[10].match_text
    assert "person" not in by_fragment[10].match_text
    assert by_fragment[11].match_text == by_fragment[11].text


def test_no_detector_weights_warns_once_and_the_step_goes_on(monkeypatch, tmp_path, caplog):
    from daaam_cli.models.config import DetectorConfig
    from daaam_cli.models.registry import load_detector

    monkeypatch.setenv("DAAAM_MODEL_DIR", str(tmp_path / "empty"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    with caplog.at_level(logging.WARNING):
        detector, status = load_detector(DetectorConfig())
    assert detector is None and status["ran"] is False
    assert "daaam models fetch yolox-nano" in status["reason"]
    warnings = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1 and "yolox-nano" in warnings[0].getMessage()
    pytest.importorskip("highspy")
    step = _window_step(None, status)
    assert step.class_votes == [] and all(d.class_name is None for d in step.finish())


def test_an_explicit_bad_model_file_is_an_error(tmp_path):
    from daaam_cli.errors import ModelFileError
    from daaam_cli.models.config import DetectorConfig
    from daaam_cli.models.registry import load_detector

    bad = tmp_path / "yolox_nano.onnx"
    bad.write_bytes(b"\x08\x07not an onnx model")
    with pytest.raises(ModelFileError, match="yolox_nano.onnx") as err:
        load_detector(DetectorConfig(model_path=str(bad)))
    assert "\n" not in str(err.value)
    with pytest.raises(ModelFileError, match="does not exist"):
        load_detector(DetectorConfig(model_path=str(tmp_path / "absent.onnx")))
    assert load_detector(DetectorConfig(backend="none"))[0] is None


def test_sizes_come_from_the_objects_own_points_not_a_leaked_blob():
    from daaam_cli.describe.context import fragment_geometry, main_cluster

    rng = np.random.default_rng(3)
    mug = rng.uniform([0, 0, 0.76], [0.08, 0.08, 0.86], size=(600, 3))  # on a table top at 0.76 m
    leak = rng.uniform([0.3, 0.0, 0.0], [0.35, 0.05, 0.05], size=(120, 3))  # a blob on the floor behind it
    kept = main_cluster(np.vstack([mug, leak]))
    assert len(kept) == 600
    g = fragment_geometry(np.vstack([mug, leak]), mug.mean(0), np.eye(3), 0.0)
    assert g.size_xyz_m[2] == pytest.approx(0.1, abs=0.01) and g.bottom_m > 0.7
    # two halves of one object, neither a clear main cluster: all points count
    halves = np.vstack([mug, mug + [0.5, 0, 0]])
    assert len(main_cluster(halves)) == len(halves)


def test_a_detected_person_is_dynamic_keeps_its_trajectory_and_never_merges_with_a_static_object():
    from daaam_cli.optimize.reconcile import moving_class_trajectory

    cp = ClassVoteParams()
    t = np.array([2.0, 0.0, 1.0])
    xyz = np.array([[2.0, 0, 0.9], [0.0, 0, 0.9], [np.nan, 0, 0.9]])
    traj = moving_class_trajectory({"person": 1.2, "chair": 0.1}, cp, t, xyz)
    assert traj == [(0.0, 0.0, 0.0, 0.9), (2.0, 2.0, 0.0, 0.9)]  # sorted in time, rows without depth dropped
    assert moving_class_trajectory({"chair": 1.0}, cp, t, xyz) is None
    assert moving_class_trajectory({"person": 0.1}, cp, t, xyz) is None  # too little support

    f = np.array([1.0, 0.0, 0.0])
    person = _record(0, [0, 0, 0.9], [0.5, 0.4, 1.7], [0, 1, 2], f, {"person": 1.2}, dynamic=True)
    person.trajectory = traj
    statue = _record(1, [0.02, 0, 0.9], [0.5, 0.4, 1.7], [40, 41], f)  # same place, later, same look
    objects = reconcile([person, statue], class_params=cp)
    assert len(objects) == 2
    moving = next(o for o in objects if o.dynamic)
    assert moving.class_name == "person" and moving.trajectory == traj


def test_votes_cover_the_boxes_pixels_with_depth_and_sizes_must_fit_the_class():
    from daaam_cli.core.classes import plausible_classes

    tv = np.array([[100, 50, 300, 170]], np.float32)
    valid = np.zeros((240, 320), bool)
    frame = _box_mask(240, 320, 100, 50, 300, 170) & ~_box_mask(240, 320, 105, 55, 295, 165)
    valid |= frame  # the black screen has no depth, its frame does
    tv_id = COCO_CLASSES.index("tv")
    assert mask_votes(frame, tv, np.array([tv_id]), np.array([0.8]), 0.2) == []
    votes = mask_votes(frame, tv, np.array([tv_id]), np.array([0.8]), 0.2, valid=valid)
    assert [v.class_id for v in votes] == [tv_id] and votes[0].overlap > 0.5  # valid px, at least box / 4
    assert plausible_classes({CUP: 1.0, TABLE: 0.5}, 1.3, COCO_CLASSES) == {TABLE: 0.5}
    assert plausible_classes({CUP: 1.0}, 0.12, COCO_CLASSES) == {CUP: 1.0}
    assert plausible_classes({CUP: 1.0}, None, COCO_CLASSES) == {CUP: 1.0}


def test_search_for_a_class_word_finds_objects_of_that_class():
    from daaam_cli.core.classes import query_classes
    from daaam_cli.core.scene_graph import ObjectNode, SceneGraph
    from daaam_cli.query import tools

    assert query_classes("a mug on the table", COCO_CLASSES) == {"cup"}
    assert query_classes("the sofa", COCO_CLASSES) == {"couch"}
    assert query_classes("a red box", COCO_CLASSES) == set()

    def obj(i, feature, cls):
        return ObjectNode(i, f"object {i}", np.zeros(3), np.zeros(3), np.ones(3), 0.0, 1.0, [(0.0, 1.0)],
                          feature=np.asarray(feature, float), class_name=cls)

    # the query's embedding is a little nearer the bowl, but the cup is what it names
    graph = SceneGraph(objects=[obj(0, [1.0, 0.0], "bowl"), obj(1, [0.95, 0.31], "cup"), obj(2, [0.0, 1.0], None)])
    embed = lambda texts: np.array([[1.0, 0.0]] * len(texts))  # noqa: E731
    assert [h["id"] for h in tools.semantic_search(graph, "a mug", embed, top_k=3)][:2] == [1, 0]
    assert [h["id"] for h in tools.semantic_search(graph, "something round", embed, top_k=3)][:2] == [0, 1]
    assert tools.semantic_search(graph, "a mug", embed, top_k=1)[0]["class_name"] == "cup"


def test_only_describers_that_name_classes_get_a_class_free_twin():
    from daaam_cli.models.attribute_describer import AttributeDescriber
    from daaam_cli.models.describer import BatchingDescriber, names_classes

    class _Vlm:  # describes what it sees, whatever the detector said
        name, max_batch = "vlm", 8

        def describe(self, items):
            return ["a thing"] * len(items)

    assert names_classes(AttributeDescriber()) and names_classes(BatchingDescriber(AttributeDescriber()))
    assert not names_classes(_Vlm()) and not names_classes(BatchingDescriber(_Vlm()))


def test_co_visible_tracks_of_one_confident_class_join_when_their_boxes_overlap():
    """Two tracks of one chair seen in the same frames (its back and its seat) are one chair; two
    chairs side by side, or a weakly named pair, stay two."""
    cp = ClassVoteParams()
    f = np.array([1.0, 0.0, 0.0])
    other = np.array([0.0, 1.0, 0.0])  # descriptions that do not agree (cosine 0): only the class joins them
    back = _record(0, [0, 0, 0.7], [0.5, 0.1, 0.6], [0, 1, 2], f, {"chair": 3.0})
    seat = _record(1, [0, 0.1, 0.45], [0.5, 0.45, 0.1], [1, 2, 3], other, {"chair": 2.0})
    seat.bbox_min_xyz, seat.bbox_max_xyz = np.array([-0.25, -0.05, 0.4]), np.array([0.25, 0.3, 0.5])
    back.bbox_min_xyz, back.bbox_max_xyz = np.array([-0.25, -0.1, 0.3]), np.array([0.25, 0.35, 1.0])
    merged = reconcile([back, seat], class_params=cp)
    assert len(merged) == 1 and merged[0].class_name == "chair"
    assert len(reconcile([back, seat], ReconcileParams(same_class_min_inside=0), class_params=cp)) == 2
    beside = _record(1, [0.6, 0, 0.6], [0.5, 0.45, 0.8], [1, 2, 3], other, {"chair": 2.0})
    assert len(reconcile([back, beside], class_params=cp)) == 2  # side by side: their boxes barely overlap
    seat.class_weights = {"chair": 0.3}  # one weak look: not confident enough to join across co-visibility
    assert len(reconcile([back, seat], class_params=cp)) == 2


def test_same_class_joins_never_grow_an_object_past_its_class_size():
    """Leaked fragment boxes overlapping in a chain: each pair overlaps, but joining them all would
    make a 3 m "chair" (a chair is at most 1.5 m); only what fits stays joined."""
    cp = ClassVoteParams()
    chain = [_record(k, [0.45 * k, 0, 0.5], [0.9, 0.5, 0.9], [0, 1, 2], np.eye(3)[k % 3], {"chair": 3.0})
             for k in range(6)]  # co-visible, unlike features: only the class join could join them
    merged = reconcile(chain, class_params=cp)
    assert len(merged) > 1
    for o in merged:
        assert (o.bbox_max_xyz - o.bbox_min_xyz).max() <= 1.5 + 1e-9


class _ShiftingDetector(_StubDetector):
    """A person box that moves with the frame index (encoded in the image's grey level): which
    fragment it covers changes from frame to frame, so the votes' order shapes the classes."""

    def detect(self, image_rgb):
        self.calls += 1
        h, w = image_rgb.shape[:2]
        k = int(image_rgb[0, 0, 0]) % 4
        box = [[0, 0, w / 2, h]] if k < 2 else [[w / 2, 0, w, h]]
        return Detections(np.array(box, np.float32), np.array([PERSON if k != 1 else CHAIR], np.int32),
                          np.array([0.9], np.float32))


def test_overlapped_windows_describe_as_one_window_at_a_time():
    """The stage's pipelined loop (frames read and detected in other threads, geometry made while
    they load) gives :meth:`DescribeStep.window`'s selections, votes and descriptions."""
    pytest.importorskip("highspy")
    from daaam_cli.core.types import CameraIntrinsics, RGBDFrame
    from daaam_cli.describe.config import DescribeConfig
    from daaam_cli.describe.context import FragmentGeometry
    from daaam_cli.describe.pipeline import DescribeStep
    from daaam_cli.describe.windows import WindowProblem

    h, w = 60, 80
    K = CameraIntrinsics(fx=50.0, fy=50.0, cx=40.0, cy=30.0, width=w, height=h)
    frames = {i: RGBDFrame(index=i, stamp_ns=i * 10**8, rgb=np.full((h, w, 3), i, np.uint8),
                           depth_m=np.ones((h, w), np.float32), intrinsics=K, T_world_cam=np.eye(4))
              for i in range(24)}
    masks = {0: _box_mask(h, w, 2, 2, 38, 58), 1: _box_mask(h, w, 50, 10, 70, 30)}
    rng = np.random.default_rng(3)
    problems = [WindowProblem(window_index=k, frame_indices=np.arange(4 * k, 4 * k + 4), fragment_ids=np.array([10, 11]),
                              visible=np.ones((4, 2), bool), quality=rng.uniform(0.2, 1.0, (4, 2)),
                              obs_row=np.array([[0, 1]] * 4)) for k in range(6)]
    geo = {fid: FragmentGeometry(np.array([0.4, 0.3, 1.7]), 0.0, 1.7, np.zeros(2), np.ones(2), np.zeros(3))
           for fid in (10, 11)}

    def described(overlapped: bool):
        step = DescribeStep(DescribeConfig(), frames.__getitem__, masks.__getitem__, {} if overlapped else geo,
                            detector=_ShiftingDetector(), detector_status={"ran": True})
        windows = [(p, p.window_index, p.window_index + 1) for p in problems]
        if overlapped:
            step.windows_overlapped(windows, lookahead=2, geometry=lambda: geo)
        else:
            for window in windows:
                step.window(*window)
        return ([vars(s) for s in step.selections], [vars(v) for v in step.class_votes],
                [vars(d) for d in step.finish()], step.detected_frames)

    one_at_a_time = described(False)
    assert one_at_a_time[1] and {v["class_name"] for v in one_at_a_time[1]} == {"person", "chair"}
    assert described(True) == one_at_a_time
