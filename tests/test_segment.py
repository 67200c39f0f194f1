"""Segmenters: geometric (default), ground-truth oracle, FastSAM (optional extra)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from conftest import shared_data
from frames_7scenes import load_frame, up_world_7scenes
from render_helpers import look_at, moving_camera_poses, table_scene, three_box_scene

from daaam_cli.errors import ConfigError, InputError, MissingExtraError
from daaam_cli.mapping.config import SegmenterConfig
from daaam_cli.mapping.segment import SEGMENTERS, Segment, Segmenter, make_segmenter, mask_box_xyxy

SEVEN_SCENES = "7scenes_redkitchen_tsdf"


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max((a | b).sum(), 1))


@pytest.fixture(scope="module")
def box_frames():
    scene = three_box_scene()
    poses = moving_camera_poses(30)
    return [scene.render(poses[i], index=i) for i in (0, 12, 13, 29)]


def test_registry_builds_by_name_and_refuses_unknown_names():
    assert set(SEGMENTERS) == {"geometric", "oracle", "fastsam"}
    seg = make_segmenter(SegmenterConfig())
    assert isinstance(seg, Segmenter)
    assert type(seg).__name__ == "GeometricSegmenter"
    with pytest.raises(ConfigError, match="unknown segmenter 'sam9'.*geometric, oracle, fastsam"):
        make_segmenter(SegmenterConfig(name="sam9"))
    with pytest.raises(ConfigError, match="up_world must be a non-zero 3-vector"):
        make_segmenter(SegmenterConfig(up_world=[0.0, 0.0, 0.0]))


def test_segment_modules_import_no_heavy_libraries():
    code = ("import sys, daaam_cli.mapping.segment, daaam_cli.mapping.track, "
            "daaam_cli.mapping.segmenters.geometric, daaam_cli.mapping.segmenters.fastsam; "
            "bad = [m for m in ('torch', 'open3d', 'ultralytics') if m in sys.modules]; "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_geometric_finds_each_box_once_and_leaves_the_floor_in_the_background(box_frames):
    seg = make_segmenter(SegmenterConfig(name="geometric"))
    for frame in box_frames:
        segs = seg.segment(frame)
        ids = frame.extras["instance_ids"]
        for gid in (1, 2, 3):
            gt = ids == gid
            ious = [_iou(s.mask, gt) for s in segs]
            assert max(ious) >= 0.7, (frame.index, gid, max(ious))
            assert sum(i >= 0.3 for i in ious) == 1, (frame.index, gid, ious)  # one segment, not pieces
        covered = np.zeros_like(ids, dtype=bool)
        for s in segs:
            covered |= s.mask
            assert s.area_px == s.mask.sum() and 0.0 <= s.score <= 1.0
            np.testing.assert_array_equal(s.box_xyxy, mask_box_xyxy(s.mask))
        floor_and_walls = (ids == 0) & (frame.depth_m > 0)
        assert covered[floor_and_walls].mean() < 0.02, frame.index
    assert np.allclose(seg.up_world, [0, 0, 1], atol=0.02)  # estimated: no up direction was given
    assert seg.floor_height_m == pytest.approx(0.0, abs=0.03)


def test_geometric_separates_objects_from_the_table_they_stand_on():
    scene = table_scene()
    seg = make_segmenter(SegmenterConfig(), up_world=(0.0, 0.0, 1.0))
    frame = scene.render(look_at(np.array([0.2, -0.3, 1.3]), np.array([2.0, 0.0, 0.6])))
    segs = seg.segment(frame)
    ids = frame.extras["instance_ids"]
    best = {gid: max(_iou(s.mask, ids == gid) for s in segs) for gid in (1, 2, 3, 4)}
    assert best[1] >= 0.8, best  # the table top with its legs
    assert best[2] >= 0.6, best  # the mug on it
    assert best[3] >= 0.7, best  # the box on it
    assert best[4] >= 0.7, best  # the chair beside it


def test_geometric_returns_nothing_without_valid_depth(box_frames):
    frame = box_frames[0]
    frame = type(frame)(frame.index, frame.stamp_ns, frame.T_world_cam, frame.intrinsics, frame.rgb,
                        np.zeros_like(frame.depth_m))
    assert make_segmenter().segment(frame) == []


def test_oracle_returns_the_exact_instance_masks(box_frames):
    seg = make_segmenter(SegmenterConfig(name="oracle"))
    frame = box_frames[1]
    ids = frame.extras["instance_ids"].copy()
    ids[:5, :5] = 77  # a 25-pixel instance is below the minimum area
    frame.extras["instance_ids"] = ids
    segs = seg.segment(frame)
    assert sorted(s.gt_id for s in segs) == [1, 2, 3]
    for s in segs:
        np.testing.assert_array_equal(s.mask, ids == s.gt_id)
        assert s.score == 1.0 and s.class_hint is None and s.area_px == (ids == s.gt_id).sum()


def test_oracle_without_instance_ids_says_what_to_do():
    frame = load_frame(shared_data(SEVEN_SCENES), 0)
    with pytest.raises(InputError, match=r"no ground-truth instance ids.*daaam sim.*segmenter geometric"):
        make_segmenter(SegmenterConfig(name="oracle")).segment(frame)


def test_geometric_on_7scenes_finds_table_mugs_and_leaves_the_carpet():
    folder = shared_data(SEVEN_SCENES)
    seg = make_segmenter(SegmenterConfig())
    results = {}
    for index in (0, 200, 400, 600, 900):
        frame = load_frame(folder, index)
        results[index] = seg.segment(frame)
        assert 3 <= len(results[index]) <= 60, (index, len(results[index]))
    up = up_world_7scenes(folder)
    assert np.degrees(np.arccos(np.clip(seg.up_world @ up, -1, 1))) < 5.0  # estimated from planes

    def at(index: int, x: int, y: int) -> list[Segment]:
        return [s for s in results[index] if s.mask[y, x]]

    table = at(0, 400, 300)
    assert len(table) == 1 and table[0].area_px > 30000  # the table top is one large segment
    assert at(0, 60, 400) == []  # carpet: background
    # the mugs (masks follow the depth image, which 7-Scenes does not register to the colour)
    for index, (x0, y0, x1, y1) in ((200, (320, 380, 430, 480)), (400, (30, 130, 150, 230))):
        mugs = [s for s in results[index] if 800 < s.area_px < 8000 and s.box_xyxy[0] >= x0
                and s.box_xyxy[1] >= y0 and s.box_xyxy[2] <= x1 and s.box_xyxy[3] <= y1]
        assert mugs, index


def test_fastsam_without_ultralytics_names_the_extra():
    try:
        import ultralytics  # noqa: F401
    except ImportError:
        pass
    else:
        pytest.skip("ultralytics is installed here")
    with pytest.raises(MissingExtraError, match=r"pip install 'daaam\[fastsam\]'.*AGPL"):
        make_segmenter(SegmenterConfig(name="fastsam", weights_path="/nonexistent/FastSAM-s.pt"))


def test_fastsam_segments_a_real_frame(box_frames):
    pytest.importorskip("ultralytics", reason="FastSAM needs the optional extra daaam[fastsam] "
                        "(ultralytics, AGPL, needs torchvision, which the pinned CPU torch here lacks)")
    import os

    weights = os.environ.get("DAAAM_FASTSAM_WEIGHTS")
    if not weights or not os.path.isfile(weights):
        pytest.skip("set DAAAM_FASTSAM_WEIGHTS to a local FastSAM-s.pt to run this test")
    seg = make_segmenter(SegmenterConfig(name="fastsam", weights_path=weights))
    segs = seg.segment(box_frames[0])
    assert segs and all(s.mask.shape == box_frames[0].depth_m.shape for s in segs)


def _wall_scene():
    from render_helpers import Box, TinyScene

    return TinyScene([
        Box((3.025, 0.0, 1.3), (0.05, 8.0, 2.6), (205, 200, 185), 9),  # the wall, front face x = 3.0
        Box((2.5, 0.4, 1.0), (0.6, 0.8, 2.0), (120, 60, 40), 3),  # tall cabinets on either side of
        Box((2.5, 1.7, 1.0), (0.6, 1.0, 2.0), (60, 60, 120), 4),  # a 0.4 m strip of wall
        Box((2.85, 1.0, 1.0), (0.2, 0.2, 0.2), (220, 200, 30), 2),  # a box 0.25 m in front of it
    ], walls=False)


def test_geometric_remembers_walls_and_drops_a_narrow_strip_of_one():
    scene = _wall_scene()
    wide = scene.render(look_at(np.array([0.2, -2.0, 1.4]), np.array([3.0, -1.0, 1.2])), index=0)
    close = scene.render(look_at(np.array([1.5, 1.0, 1.2]), np.array([3.0, 1.0, 1.0])), index=1)
    strip = close.extras["instance_ids"] == 9

    def strip_covered(seg) -> float:
        cov = np.zeros_like(strip)
        for s in seg.segment(close):
            cov |= s.mask
        return cov[strip].mean()

    fresh = make_segmenter(SegmenterConfig(), up_world=(0.0, 0.0, 1.0))
    assert strip.mean() > 0.05 and strip_covered(fresh) > 0.5  # alone, the strip looks like an object
    seg = make_segmenter(SegmenterConfig(), up_world=(0.0, 0.0, 1.0))
    seg.segment(wide)  # the same wall seen wide: background, remembered
    assert strip_covered(seg) < 0.1
    segs = seg.segment(close)
    box = close.extras["instance_ids"] == 2
    assert max(_iou(s.mask, box) for s in segs) >= 0.6  # the box in front of the wall stays
    off = make_segmenter(SegmenterConfig(wall_plane_tol_m=0.0), up_world=(0.0, 0.0, 1.0))
    off.segment(wide)
    assert strip_covered(off) > 0.5


def test_geometric_does_not_remember_a_row_of_low_cabinet_fronts_as_a_wall():
    """Cabinets side by side, their fronts in one plane 2.4 m wide and 0.9 m tall: background while
    seen that wide, but no wall to remember, or every later view of one of them would drop it."""
    from render_helpers import Box, TinyScene

    scene = TinyScene([Box((3.25, y, 0.45), (0.5, 0.8, 0.9), (60, 60, 140), k)
                       for k, y in ((3, -0.8), (4, 0.0), (5, 0.8))], walls=False)
    wide = scene.render(look_at(np.array([0.0, 0.0, 1.3]), np.array([3.0, 0.0, 0.45])), index=0)
    close = scene.render(look_at(np.array([2.0, 0.0, 1.2]), np.array([3.0, 0.0, 0.45])), index=1)
    cabinet = close.extras["instance_ids"] == 4
    seg = make_segmenter(SegmenterConfig(), up_world=(0.0, 0.0, 1.0))
    seg.segment(wide)
    assert not seg._walls
    assert cabinet.mean() > 0.05 and max(_iou(s.mask, cabinet) for s in seg.segment(close)) >= 0.5
