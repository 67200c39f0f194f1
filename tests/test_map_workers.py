"""map.workers: the map's per-frame preparation (segmentation, detection, depth views) in a child
process gives exactly what one process gives; errors and early exits are handled. Whole runs with
one and two workers are compared byte for byte in test_pipeline (the killed-run test)."""

from __future__ import annotations

import dataclasses
import multiprocessing as mp

import numpy as np
import pytest
from render_helpers import moving_camera_poses, three_box_scene

from daaam_cli.core.config_fields import config_hash
from daaam_cli.errors import InputError
from daaam_cli.mapping.prepare import FramePreparer, map_workers, prepared_frames
from daaam_cli.mapping.stage_config import MapConfig


def _prepare_children() -> list:
    """The map's prepare processes still alive (describe's text embedder child, shared by the
    process once a test started it, is not one)."""
    return [p for p in mp.active_children() if p.name == "daaam-map-prepare"]


@pytest.fixture(scope="module")
def frames():
    scene = three_box_scene()
    return [scene.render(T, index=i, stamp_ns=i * 100_000_000) for i, T in enumerate(moving_camera_poses(10))]


def test_a_child_process_prepares_exactly_what_this_process_does(frames):
    cfg = MapConfig()
    one = list(prepared_frames(FramePreparer(cfg, (0.0, 0.0, 1.0)), frames, workers=1))
    two = list(prepared_frames(FramePreparer(cfg, (0.0, 0.0, 1.0)), iter(frames), workers=2))
    assert len(one) == len(two) == len(frames)
    assert sum(len(p.segments) for p in one) >= len(frames)  # the boxes are found
    for a, b, frame in zip(one, two, frames, strict=True):
        assert b.frame is frame  # the caller's own frame comes back with its segments
        assert (a.valid_px, a.guided, a.detector_status, a.detector_classes) == (
            b.valid_px, b.guided, b.detector_status, b.detector_classes)
        assert a.floor_height_m == b.floor_height_m and a.segmenter_up == b.segmenter_up
        assert len(a.segments) == len(b.segments)
        for s, t in zip(a.segments, b.segments, strict=True):
            assert np.array_equal(s.mask, t.mask) and np.array_equal(s.box_xyxy, t.box_xyxy)
            assert (s.score, s.area_px, s.class_hint, s.gt_id) == (t.score, t.area_px, t.class_hint, t.gt_id)
        assert np.array_equal(a.view.depth_small, b.view.depth_small)
        assert (a.dets is None) == (b.dets is None)
        if a.dets is not None:
            assert np.array_equal(a.dets.boxes_xyxy, b.dets.boxes_xyxy)
    assert not _prepare_children()


def test_colour_for_absence_is_kept_once_per_period_and_only_when_asked(frames):
    # off by default (map.lift.absence_colour_change 0); on, the first frame of each
    # absence_every_s period keeps block-mean colour, alike in a child process
    assert all(p.view.rgb_small is None for p in prepared_frames(FramePreparer(MapConfig()), frames, workers=1))
    cfg = MapConfig()
    cfg.lift.absence_colour_change, cfg.lift.absence_every_s = 0.06, 0.5
    one = list(prepared_frames(FramePreparer(cfg), frames, workers=1))
    two = list(prepared_frames(FramePreparer(cfg), iter(frames), workers=2))
    kept = [i for i, p in enumerate(one) if p.view.rgb_small is not None]
    assert kept == [0, 5]  # frames 0.1 s apart: one per half second
    h, w = frames[0].depth_m.shape
    block = one[0].view.rgb_scale
    assert one[0].view.rgb_small.shape == (h // block, w // block, 3)
    assert np.allclose(one[0].view.rgb_small[0, 0], frames[0].rgb[:block, :block].reshape(-1, 3).mean(axis=0), atol=1)
    for a, b in zip(one, two, strict=True):
        assert (a.view.rgb_small is None) == (b.view.rgb_small is None)
        if a.view.rgb_small is not None:
            assert np.array_equal(a.view.rgb_small, b.view.rgb_small) and a.view.rgb_scale == b.view.rgb_scale
    assert not _prepare_children()


def test_masks_survive_the_trip_whatever_their_boxes_say():
    from daaam_cli.mapping.prepare import _pack, _unpack
    from daaam_cli.mapping.segment import Segment

    frame = three_box_scene().render(moving_camera_poses(2)[0])
    cfg = MapConfig()
    prepared = FramePreparer(cfg).prepare(frame)
    mask = np.zeros(frame.depth_m.shape, bool)
    mask[10:20, 30:50] = True
    mask[200, 300] = True  # outside the (wrong) box below
    odd = Segment(mask=mask, box_xyxy=np.array([30.0, 10.0, 50.0, 20.0]), score=0.5, area_px=int(mask.sum()))
    edge = Segment.from_mask(np.pad(np.ones((5, 5), bool), ((0, mask.shape[0] - 5), (0, mask.shape[1] - 5))), 0.9)
    prepared = dataclasses.replace(prepared, segments=[odd, edge, *prepared.segments])
    back = _unpack(_pack(prepared), frame)
    for s, t in zip(prepared.segments, back.segments, strict=True):
        assert np.array_equal(s.mask, t.mask)


def test_an_error_in_the_child_is_raised_in_the_caller(frames):
    cfg = MapConfig()
    cfg.segmenter.name = "oracle"
    without_ids = [dataclasses.replace(f, extras={}) for f in frames]
    with pytest.raises(InputError, match="no ground-truth instance ids"):
        list(prepared_frames(FramePreparer(cfg), without_ids, workers=2))
    assert not _prepare_children()


def test_leaving_the_loop_early_stops_the_child(frames):
    gen = prepared_frames(FramePreparer(MapConfig()), iter(frames * 5), workers=2, ahead=2)
    first = next(gen)
    assert first.frame is frames[0]
    gen.close()
    assert not _prepare_children()


def test_the_number_of_workers_is_not_part_of_the_map_fingerprint():
    assert 1 <= map_workers(0) <= 2 and map_workers(3) == 3
    assert config_hash(MapConfig(workers=1)) == config_hash(MapConfig(workers=2)) == config_hash(MapConfig())
    assert config_hash(MapConfig(frame_stride=2)) != config_hash(MapConfig())


class _RecordingDetector:
    """A deterministic stand-in for the detector: boxes from the image's content, and a log of
    which frame (by its mean) each call saw and in which thread."""

    classes = ("thing",)

    def __init__(self) -> None:
        self.calls: list[tuple[float, str]] = []

    def detect(self, rgb):
        import threading

        from daaam_cli.models.detector import Detections

        self.calls.append((float(rgb.mean()), threading.current_thread().name))
        v = float(rgb.mean())
        return Detections(np.array([[v, v, v + 10.0, v + 10.0]]), np.array([0]), np.array([0.9]), self.classes)


@pytest.mark.parametrize("ahead", [0, 2])
def test_stream_detects_ahead_in_a_thread_and_gives_what_prepare_gives(frames, monkeypatch, ahead):
    import daaam_cli.models.registry as registry

    made: list[_RecordingDetector] = []

    def load(_cfg):
        made.append(_RecordingDetector())
        return made[-1], {"ran": True, "backend": "test"}

    monkeypatch.setattr(registry, "load_detector", load)
    cfg = MapConfig()
    cfg.detector.every_n_frames = 2
    blank = dataclasses.replace(frames[0], depth_m=np.zeros_like(frames[0].depth_m))  # no segments: no detector yet
    sequence = [blank, blank, *frames]
    one = FramePreparer(cfg, (0.0, 0.0, 1.0))
    plain = [one.prepare(f) for f in sequence]
    streamed = list(FramePreparer(cfg, (0.0, 0.0, 1.0)).stream(iter(sequence), ahead=ahead))
    assert len(made) == 2 and len(streamed) == len(sequence)
    for a, b in zip(plain, streamed, strict=True):
        assert b.frame is a.frame and a.guided == b.guided and a.detector_status == b.detector_status
        assert (a.dets is None) == (b.dets is None)
        if a.dets is not None:
            assert np.array_equal(a.dets.boxes_xyxy, b.dets.boxes_xyxy)
        assert set(a.ticks_s) == set(b.ticks_s)
        assert len(a.segments) == len(b.segments)
        assert all(np.array_equal(s.mask, t.mask) for s, t in zip(a.segments, b.segments, strict=True))
    assert [p.dets is not None for p in streamed] == [False, False] + [i % 2 == 0 for i in range(len(frames))]
    assert made[0].calls and [m for m, _ in made[0].calls] == [m for m, _ in made[1].calls]  # same frames, same order
    assert {name for _, name in made[1].calls} == {"daaam-map-detect_0"}  # one thread of its own
