"""Tracker: BoT-SORT-style association with pose-compensated camera motion and a 3D check."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import shared_data
from frames_7scenes import load_frames
from render_helpers import Box, TinyScene, moving_camera_poses, three_box_scene

from daaam_cli.mapping.config import SegmenterConfig, TrackerConfig
from daaam_cli.mapping.segment import Segment, make_segmenter
from daaam_cli.mapping.track import KalmanXYWH, Tracker, box_iou


@pytest.fixture(scope="module")
def box_sequence():
    """30 rendered frames of three boxes; the camera slides and turns 10°, −10°, +8° at frames 12–15."""
    scene = three_box_scene()
    return [scene.render(T, index=i, stamp_ns=i * 100_000_000) for i, T in enumerate(moving_camera_poses(30))]


def _gt_id(frame, seg: Segment) -> int:
    values, counts = np.unique(frame.extras["instance_ids"][seg.mask], return_counts=True)
    return int(values[np.argmax(counts)])


def _run(frames, segmenter_name: str, config: TrackerConfig | None = None):
    seg = make_segmenter(SegmenterConfig(name=segmenter_name))
    tracker = Tracker(config)
    history: dict[int, list[int]] = {}
    for frame in frames:
        for ts in tracker.step(frame, seg.segment(frame)):
            history.setdefault(_gt_id(frame, ts.segment), []).append(ts.track_id)
    return tracker, history


def _id_switches(ids: list[int]) -> int:
    return sum(a != b for a, b in zip(ids[:-1], ids[1:], strict=True))


def test_box_iou_and_kalman_constant_velocity():
    assert box_iou(np.array([[0, 0, 10, 10]]), np.array([[5, 0, 15, 10], [20, 20, 30, 30]])) == pytest.approx(
        np.array([[1 / 3, 0.0]]))
    kf = KalmanXYWH()
    mean, cov = kf.initiate(np.array([100.0, 50.0, 20.0, 10.0]))
    for k in range(1, 15):
        mean, cov = kf.predict(mean, cov)
        mean, cov = kf.update(mean, cov, np.array([100.0 + 5 * k, 50.0, 20.0, 10.0]))
    mean, _ = kf.predict(mean, cov)
    assert mean[0] == pytest.approx(100.0 + 5 * 15, abs=1.0)  # learned the 5 px/frame velocity
    assert mean[4] == pytest.approx(5.0, abs=0.3)


@pytest.mark.parametrize("segmenter_name", ["oracle", "geometric"])
def test_one_id_per_box_through_a_fast_turn(box_sequence, segmenter_name):
    tracker, history = _run(box_sequence, segmenter_name)
    assert sorted(history) == [1, 2, 3]
    for gid, ids in history.items():
        assert len(ids) == 30, (gid, len(ids))  # tracked in every frame
        assert _id_switches(ids) == 0, (gid, ids)
    assert tracker.counts.created == 3 and tracker.counts.removed == 0
    assert all(t.n_obs == 30 and not t.lost for t in tracker.tracks)


def test_a_walking_person_keeps_its_id_while_the_camera_turns():
    seg = make_segmenter(SegmenterConfig(name="oracle"))
    tracker = Tracker()
    ids = []
    for i, T in enumerate(moving_camera_poses(30)):
        # 1.7 m tall "person" crossing at 0.8 m/s (0.08 m per frame at 10 Hz)
        scene = TinyScene([Box((2.0, -0.75, 0.225), (0.5, 0.4, 0.45), (200, 40, 40), 1),
                           Box((3.0, -1.2 + 0.08 * i, 0.85), (0.3, 0.4, 1.7), (230, 180, 40), 2)], walls=False)
        frame = scene.render(T, index=i)
        ids += [t.track_id for t in tracker.step(frame, seg.segment(frame)) if t.segment.gt_id == 2]
    assert len(ids) == 30 and set(ids) == {2}
    assert tracker.counts.created == 2


def test_outputs_carry_world_centroids_and_new_flags(box_sequence):
    seg = make_segmenter(SegmenterConfig(name="oracle"))
    tracker = Tracker()
    first = tracker.step(box_sequence[0], seg.segment(box_sequence[0]))
    second = tracker.step(box_sequence[1], seg.segment(box_sequence[1]))
    assert all(t.is_new for t in first) and not any(t.is_new for t in second)
    centres = {1: (2.0, -0.75, 0.225), 2: (2.5, 0.0, 0.35), 3: (1.9, 0.8, 0.15)}
    for ts in second:
        # the median of the visible surface lies within half a box of the box centre
        assert np.linalg.norm(ts.centroid_xyz - centres[ts.segment.gt_id]) < 0.3


def test_lost_track_is_removed_after_track_buffer_frames(box_sequence):
    config = TrackerConfig()
    seg = make_segmenter(SegmenterConfig(name="oracle"))
    tracker = Tracker(config)
    for frame in box_sequence[:3]:
        tracker.step(frame, seg.segment(frame))
    assert len(tracker.tracks) == 3
    for k in range(config.track_buffer):
        assert tracker.step(box_sequence[3], []) == []
        assert len(tracker.tracks) == 3 and all(t.lost for t in tracker.tracks), k
        assert tracker.removed == []
    tracker.step(box_sequence[3], [])
    assert tracker.tracks == [] and tracker.counts.removed == 3
    assert sorted(t.track_id for t in tracker.removed) == [1, 2, 3]


def test_lost_track_is_recovered_within_the_buffer(box_sequence):
    seg = make_segmenter(SegmenterConfig(name="oracle"))
    tracker = Tracker()
    for frame in box_sequence[:5]:
        tracker.step(frame, seg.segment(frame))
    for frame in box_sequence[5:15]:  # the camera keeps moving (and turns) while nothing is detected
        tracker.step(frame, [])
    out = tracker.step(box_sequence[15], seg.segment(box_sequence[15]))
    assert sorted((t.segment.gt_id, t.track_id) for t in out) == [(1, 1), (2, 2), (3, 3)]
    assert tracker.counts.created == 3


def test_3d_check_rejects_a_segment_far_behind_the_track(box_sequence):
    seg = make_segmenter(SegmenterConfig(name="oracle"))
    tracker = Tracker()
    tracker.step(box_sequence[0], seg.segment(box_sequence[0]))
    frame = box_sequence[1]
    moved = dataclasses.replace(frame, depth_m=frame.depth_m.copy())
    moved.depth_m[frame.extras["instance_ids"] == 2] += 3.0  # same pixels, 3 m farther away
    out = {t.segment.gt_id: t for t in tracker.step(moved, seg.segment(moved))}
    assert out[1].track_id == 1 and out[3].track_id == 3
    assert out[2].is_new and out[2].track_id == 4


def test_low_score_segments_extend_tracks_but_start_none(box_sequence):
    seg = make_segmenter(SegmenterConfig(name="oracle"))
    tracker = Tracker()
    tracker.step(box_sequence[0], [s for s in seg.segment(box_sequence[0]) if s.gt_id != 3])
    low = [dataclasses.replace(s, score=0.3) for s in seg.segment(box_sequence[1])]
    out = tracker.step(box_sequence[1], low)
    assert sorted((t.segment.gt_id, t.track_id) for t in out) == [(1, 1), (2, 2)]  # box 3: no new track
    assert tracker.counts.matched_low == 2 and tracker.counts.created == 2


def test_7scenes_tracks_stay_alive_over_30_frames():
    frames = load_frames(shared_data("7scenes_redkitchen_tsdf"), range(0, 30))
    seg = make_segmenter(SegmenterConfig())
    tracker = Tracker()
    first = last = set()
    for i, frame in enumerate(frames):
        ids = {t.track_id for t in tracker.step(frame, seg.segment(frame))}
        if i == 0:
            first = ids
        last = ids
    assert len(first) >= 10
    assert len(first & last) >= 0.6 * len(first)  # most tracks of the first frame are still tracked
    long_tracks = [t for t in tracker.tracks if t.n_obs >= TrackerConfig().min_obs_per_track]
    assert len(long_tracks) >= 15
    assert tracker.counts.created <= 3 * len(first)


def test_a_duplicate_track_is_merged_into_the_older_one(box_sequence):
    seg = make_segmenter(SegmenterConfig(name="oracle"))
    tracker = Tracker()
    first = seg.segment(box_sequence[0])
    tracker.step(box_sequence[0], first + [dataclasses.replace(first[0])])  # box 1 twice: tracks 1 and 4
    assert tracker.counts.created == 4
    out = tracker.step(box_sequence[1], seg.segment(box_sequence[1]))
    assert sorted((t.segment.gt_id, t.track_id) for t in out) == [(1, 1), (2, 2), (3, 3)]
    assert [(t.track_id, t.merged_into) for t in tracker.removed] == [(4, 1)]
    assert tracker.counts.merged == 1 and len(tracker.tracks) == 3
