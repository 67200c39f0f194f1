"""Sightings: segments too small to track count on the timeline of the object they land on, and
nowhere else. Checked on an exactly rendered room (where a sighting lands) and on point sets
(which object takes it)."""

from __future__ import annotations

import numpy as np
import pytest
from synth_room import cached_sequence

from daaam_cli.mapping.config import SegmenterConfig
from daaam_cli.mapping.sightings import Sighting, SightingsConfig, assign_sightings, sightings_of


@pytest.fixture(scope="module")
def room():
    return cached_sequence("z_up", n_frames=48, moving=False)


def _box_in_world(room, name):
    box = next(b for b in room.boxes if b.name == name)
    c = room.T_world_scene[:3, :3] @ np.asarray(box.centre_xyz) + room.T_world_scene[:3, 3]
    return c, np.asarray(box.size_xyz)


def test_a_sighting_lies_on_the_pixels_it_was_made_of(room):
    # 40 pixels of the blue box on the table (a far glimpse): its centroid lies on the box, its colour is
    # the box's, its size across is that of 40 pixels at its depth
    k = 10
    frame, inst = room.frames[k], room.instance_ids[k]
    ys, xs = np.nonzero(inst == 3)
    order = np.argsort(np.hypot(ys - ys.mean(), xs - xs.mean()))[:40]
    mask = np.zeros(inst.shape, bool)
    mask[ys[order], xs[order]] = True
    (s,) = sightings_of(frame, [mask])
    centre, size = _box_in_world(room, "box_on_table")
    assert np.all(np.abs(s.centroid_xyz - centre) <= size / 2 + 0.01)
    blue = np.array([40, 60, 200]) / 300.0
    assert np.abs(s.chroma - blue).max() < 0.05
    assert s.size_m == pytest.approx(np.sqrt(40) * s.depth_m / frame.intrinsics.fx)
    assert s.stamp_ns == frame.stamp_ns and s.frame_index == frame.index
    assert sightings_of(frame, [np.zeros(inst.shape, bool)]) == []  # no pixels with depth: no sighting


def _sighting(xyz, rgb, t_ns, size=0.05, depth=3.0):
    rgb = np.asarray(rgb, float)
    return Sighting(0, t_ns, np.asarray(xyz, float), rgb / rgb.sum(), size, depth)


def test_a_sighting_goes_to_the_object_it_lands_on_whose_colour_it_has():
    rng = np.random.default_rng(0)
    cabinet = rng.uniform([0, 0, 0], [0.5, 0.5, 0.9], (3000, 3))
    cabinet[:, 2] = np.where(rng.random(3000) < 0.5, 0.9, cabinet[:, 2])  # its top, and its inside
    mug = rng.uniform([0.2, 0.2, 0.9], [0.3, 0.3, 1.0], (400, 3))  # a mug standing on it
    purple, orange = np.array([130, 50, 180], np.uint8), np.array([230, 120, 20], np.uint8)
    pts = [cabinet, mug]
    rgb = [np.tile(purple, (len(cabinet), 1)), np.tile(orange, (len(mug), 1))]
    cfg = SightingsConfig()
    seen = [_sighting([0.25, 0.25, 0.95], orange, 10),  # the mug from afar
            _sighting([0.25, 0.25, 0.95], purple, 11),  # the cabinet's top behind it (its colour)
            _sighting([0.1, 0.1, 0.9], purple, 12),  # the cabinet's top
            _sighting([0.1, 0.1, 0.9], orange, 13),  # an orange thing on the cabinet that is not the mug
            _sighting([2.0, 2.0, 0.9], orange, 14),  # nothing there
            _sighting([0.25, 0.25, 0.95], orange, 15, size=0.4)]  # 4 times the mug: not a look at it
    stamps = assign_sightings(seen, pts, rgb, [None, None], cfg)
    assert stamps[0].tolist() == [11, 12] and stamps[1].tolist() == [10]
    # depth noise grows with range: 6 cm off lands at 3 m (4 + 3 cm of reach), not at 1 m
    off = [_sighting([0.25, 0.25, 1.06], orange, 20, depth=3.0), _sighting([0.25, 0.25, 1.06], orange, 21, depth=1.0)]
    assert assign_sightings(off, pts, rgb, [None, None], cfg)[1].tolist() == [20]
    # after its place was seen empty, a sighting there is not of it
    assert assign_sightings(seen, pts, rgb, [None, 10], cfg)[1].tolist() == []
    assert assign_sightings([], pts, rgb, [None, None], cfg)[1].tolist() == []
    # a mug whose track took in a strip of the cabinet beside it (a leak: half its points purple): the
    # colour where the sighting lands is the mug's
    strip = rng.uniform([0.3, 0.2, 0.9], [0.4, 0.3, 0.92], (400, 3))
    leaky = [cabinet, np.vstack([mug, strip])]
    leaky_rgb = [rgb[0], np.vstack([rgb[1], np.tile(purple, (400, 1))])]
    assert assign_sightings(seen[:1], leaky, leaky_rgb, [None, None], cfg)[1].tolist() == [10]


def test_a_segment_below_the_minimum_is_a_sighting_not_a_segment():
    from daaam_cli.mapping.segmenters.geometric import GeometricSegmenter

    labels = np.zeros((240, 320), np.int32)
    labels[20:70, 20:70] = 1  # 2500 pixels: a segment
    labels[150:156, 200:207] = 2  # 42 pixels: 75 needed at 320×240, 25 for a sighting
    labels[200:204, 100:104] = 3  # 16: neither
    valid = np.ones((240, 320), bool)
    segs = GeometricSegmenter(SegmenterConfig())._segments(labels, 240, 320, valid)
    assert [(s.area_px, s.sighting) for s in segs] == [(2500, False), (42, True)]
    off = GeometricSegmenter(SegmenterConfig(sighting_min_area_px=0))._segments(labels, 240, 320, valid)
    assert [(s.area_px, s.sighting) for s in off] == [(2500, False)]


def test_the_map_step_gives_sightings_to_the_objects_they_land_on(room):
    # The room mapped with segments kept from 1000 pixels (640×480) on, sightings from 100: the smaller
    # segments of the map's objects land on them, and count on their timelines only
    from daaam_cli.mapping.pipeline import MapStep
    from daaam_cli.mapping.stage_config import MapConfig

    cfg = MapConfig()
    cfg.segmenter.min_area_px = 1000
    step = MapStep(cfg, up_world=room.up_world)
    for f in room.frames:
        step.step(f)
    result = step.finish()
    assert result.sightings > 0 and result.sighting_stamps_ns
    by_id = {f.fragment_id: f for f in result.fragments}
    stamps = {f.stamp_ns for f in room.frames}
    for fid, seen in result.sighting_stamps_ns.items():
        assert not by_id[fid].is_dynamic and set(seen.tolist()) <= stamps
    # without the segmenter's small segments, only the glimpses no track took in are sightings; with
    # sightings off, none
    cfg.segmenter.sighting_min_area_px = 0
    step = MapStep(cfg, up_world=room.up_world)
    for f in room.frames:
        step.step(f)
    glimpses_only = step.finish()
    assert step.sightings == [] and 0 < glimpses_only.sightings < result.sightings
    cfg.sightings.enabled = False
    step = MapStep(cfg, up_world=room.up_world)
    for f in room.frames[:8]:
        step.step(f)
    off = step.finish()
    assert off.sightings == 0 and off.sighting_stamps_ns == {}
