"""Revisits in the map step: a retired track on a surface the map holds joins that surface's
track (one fragment, the whole timeline); another object, another colour, a mover or another
class does not. Checked on an exactly rendered room, and on the index alone."""

from __future__ import annotations

import numpy as np
import pytest
from synth_room import cached_sequence

from daaam_cli.mapping.revisit import RevisitConfig, RevisitIndex


@pytest.fixture(scope="module")
def room():
    return cached_sequence("z_up", n_frames=48)


def _step(tmp_path=None, **revisit):
    from daaam_cli.mapping.pipeline import MapStep
    from daaam_cli.mapping.stage_config import MapConfig

    cfg = MapConfig()
    for k, v in revisit.items():
        setattr(cfg.revisit, k, v)
    return MapStep(cfg, spill_dir=tmp_path)


def _feed(step, room, track_id, instance_id, frames, recolour=None):
    for k in frames:
        f, inst = room.frames[k], room.instance_ids[k]
        mask = inst == instance_id
        if mask.sum() < 30:
            continue
        if recolour is not None:
            from dataclasses import replace

            rgb = f.rgb.copy()
            rgb[mask] = recolour
            f = replace(f, rgb=rgb)
        step.lifter.add(f.index, f.stamp_ns, track_id, mask, f)


def test_a_revisit_joins_the_finished_track_of_its_surface(room, tmp_path):
    step = _step(tmp_path)
    _feed(step, room, 1, 1, range(0, 12))  # the table, first visit
    step._retire(1)
    n_first = step.lifter.num_observations(1)
    _feed(step, room, 7, 1, range(8, 24))  # the table again, from elsewhere, a new track
    n_second = step.lifter.num_observations(7)
    step._retire(7)
    assert step.resolve_track(7) == 1 and step.revisit_joins == 1
    assert step.lifter.num_observations(1) == n_first + n_second  # one timeline
    assert 7 not in step.lifter.track_ids
    frags = {f.track_id: f for f in step.lifter.finalize()}
    assert set(frags) == {1} and frags[1].first_frame_index == 0 and frags[1].last_frame_index >= 20


def test_a_glimpse_before_the_first_long_track_starts_the_timeline(room, tmp_path):
    step = _step(tmp_path)
    _feed(step, room, 1, 1, range(0, 5))  # the table, glimpsed: too short to be a fragment of its own
    step._retire(1)
    _feed(step, room, 2, 3, range(0, 4))  # the box on it, glimpsed too, never seen again
    step._retire(2)
    _feed(step, room, 7, 1, range(5, 20))  # the table, properly, in a track of its own
    own = step.lifter.cloud(7)[0]
    step._retire(7)
    assert step.resolve_track(7) == 1 and step.resolve_track(2) == 2 and step.glimpses_taken_in == 1
    frags = step.lifter.finalize(step.cfg.tracker.min_obs_per_track)
    assert [f.track_id for f in frags] == [1]  # the box's glimpse alone is still no fragment
    assert frags[0].first_frame_index == 0 and frags[0].last_frame_index >= 18
    assert frags[0].num_obs == 5 + 15
    # its surface is the long track's (less islands one view saw), none of the glimpse's
    n_own = min(len(own), step.cfg.lift.max_points_per_fragment)
    assert 0.99 * n_own <= len(frags[0].points_xyz) <= n_own
    # a glimpse seen alongside the long track (a segment's leak, not a sighting) is not taken in
    step = _step(tmp_path / "d")
    _feed(step, room, 1, 1, range(8, 12))
    step._retire(1)
    _feed(step, room, 7, 1, range(5, 20))
    step._retire(7)
    assert step.resolve_track(7) == 7 and step.glimpses_taken_in == 0
    # two glimpses of one surface do not make an object between them
    step = _step(tmp_path / "c")
    _feed(step, room, 1, 1, range(0, 4))
    step._retire(1)
    _feed(step, room, 3, 1, range(1, 5))
    step._retire(3)
    assert step.resolve_track(3) == 3 and step.lifter.finalize(step.cfg.tracker.min_obs_per_track) == []
    # ... unless revisit.join_glimpses says they may (two tracks of one surface, seen together)
    step = _step(tmp_path / "e", join_glimpses=True)
    _feed(step, room, 1, 1, range(0, 4))
    step._retire(1)
    _feed(step, room, 3, 1, range(1, 5))
    step._retire(3)
    assert step.resolve_track(3) == 1 and step.glimpses_taken_in == 1
    assert [f.num_obs for f in step.lifter.finalize(step.cfg.tracker.min_obs_per_track)] == [8]
    # without the glimpse's surface the late track stays alone
    step = _step(tmp_path / "b")
    _feed(step, room, 2, 3, range(0, 4))
    step._retire(2)
    _feed(step, room, 7, 1, range(5, 20))
    step._retire(7)
    frags = step.lifter.finalize(step.cfg.tracker.min_obs_per_track)
    assert [(f.track_id, f.first_frame_index) for f in frags] == [(7, 5)]


def _index_without_looking(step, track_id):
    """Retire a track as if its surface had coincided with nothing yet (as when it saw another side
    of an object than its glimpse did), then index it as a finished track."""
    step.cfg.revisit.enabled = False
    step._retire(track_id)
    step.cfg.revisit.enabled = True
    step.revisits.put(track_id, *step.lifter.cloud(track_id))
    step.lifter.close(track_id)


def test_a_glimpse_no_track_took_in_is_offered_again_at_the_end(room, tmp_path):
    step = _step(tmp_path)
    _feed(step, room, 1, 1, range(0, 5))  # the table, glimpsed
    step._retire(1)
    _feed(step, room, 2, 3, range(0, 4))  # the box on it, glimpsed, never seen again
    step._retire(2)
    _feed(step, room, 7, 1, range(5, 20))  # the table's long track, which did not take the glimpse in
    _index_without_looking(step, 7)
    assert step.resolve_track(1) == 1 and step.glimpses_taken_in == 0
    step._take_in_glimpses()
    assert step.resolve_track(1) == 7 and step.resolve_track(2) == 2 and step.glimpses_taken_in == 1
    frags = step.lifter.finalize(step.cfg.tracker.min_obs_per_track)
    assert [f.track_id for f in frags] == [7] and frags[0].first_frame_index == 0 and frags[0].num_obs == 5 + 15
    # a glimpse seen alongside the track stays out at the end too
    step = _step(tmp_path / "b")
    _feed(step, room, 1, 1, range(8, 12))
    step._retire(1)
    _feed(step, room, 7, 1, range(5, 20))
    _index_without_looking(step, 7)
    step._take_in_glimpses()
    assert step.resolve_track(1) == 1 and step.glimpses_taken_in == 0


def test_another_object_or_colour_or_class_stays_apart(room, tmp_path):
    step = _step(tmp_path)
    _feed(step, room, 1, 1, range(0, 12))  # the table
    step._retire(1)
    _feed(step, room, 2, 3, range(0, 24))  # the box on the table: touching, not the same surface
    step._retire(2)
    _feed(step, room, 3, 1, range(8, 24), recolour=(40, 160, 60))  # a green thing where the table was
    step._retire(3)
    assert step.revisit_joins == 0 and {step.resolve_track(t) for t in (1, 2, 3)} == {1, 2, 3}
    # the same surface, but the detector's votes name another class, confidently
    step = _step(tmp_path / "b")
    _feed(step, room, 1, 1, range(0, 12))
    for k in range(3):
        step._tally.add(1, 60, 0.9, k)  # dining table
    step._retire(1)
    _feed(step, room, 4, 1, range(8, 24))
    for k in range(3):
        step._tally.add(4, 57, 0.9, 30 + k)  # couch
    step._retire(4)
    assert step.revisit_joins == 0


def test_a_mover_is_never_joined_and_the_join_can_be_switched_off(room, tmp_path):
    step = _step(tmp_path)
    _feed(step, room, 1, 5, range(0, 24))  # the mover travels across the room
    assert step.lifter.displacement_m(1) > step.cfg.lift.dynamic_threshold_m
    step._retire(1)
    assert len(step.revisits) == 0
    off = _step(tmp_path / "off", enabled=False)
    _feed(off, room, 1, 1, range(0, 12))
    off._retire(1)
    _feed(off, room, 7, 1, range(8, 24))
    off._retire(7)
    assert off.revisit_joins == 0 and set(off.lifter.track_ids) == {1, 7}


def test_index_matches_a_partial_view_and_not_a_look_alike_beside_it():
    rng = np.random.default_rng(0)
    grid = np.stack(np.meshgrid(np.arange(0, 1.2, 0.02), np.arange(0, 0.8, 0.02)), -1).reshape(-1, 2)
    top = np.c_[grid, np.full(len(grid), 0.75)] + rng.normal(0, 0.003, (len(grid), 3))
    red = np.tile([200.0, 40, 40], (len(top), 1))
    index = RevisitIndex(RevisitConfig())
    index.put(1, top, red)
    half = top[top[:, 0] < 0.9]  # the part seen from one end
    assert index.match(half, red[: len(half)]) == 1
    assert index.match(half + [0.0, 0.5, 0.0], red[: len(half)]) is None  # a look-alike table half a metre on
    assert index.match(half, np.tile([40.0, 40, 200], (len(half), 1))) is None  # another colour
    assert index.match(half, red[: len(half)], conflicts=lambda tid: True) is None
    mug = np.c_[rng.uniform(0.5, 0.58, (300, 2)), rng.uniform(0.76, 0.85, 300)]
    assert index.match(mug, red[:300]) is None  # on the table top, not the table top
    index.remove(1)
    assert index.match(half, red[: len(half)]) is None and len(index) == 0


def test_a_glimpse_whose_place_is_seen_empty_later_is_kept(room, tmp_path):
    """The box on the table glimpsed for half a second, then taken away: its glimpse becomes a
    fragment (the old place is remembered) with the time its place was seen empty. A glimpse of a
    box that is still there, one too short, one that moved while seen, or one gone a second later
    (it passed through the view) stays out."""
    from dataclasses import replace

    from synth_room import default_boxes, render_sequence

    from daaam_cli.mapping.views import make_view

    gone = render_sequence("z_up", 48, boxes=[b for b in default_boxes() if b.instance_id != 3])
    later = [replace(f, stamp_ns=f.stamp_ns + 40 * 10**9) for f in gone.frames]  # the robot back 40 s later

    def glimpsed(path, views, frames=range(0, 5), instance=3):
        step = _step(path)
        _feed(step, room, 2, instance, frames)  # glimpsed: too short to be a fragment of its own
        step._retire(2)
        step._views = [make_view(f) for f in views]
        return step

    step = glimpsed(tmp_path / "a", later)
    assert step._gone_glimpses() == {2}
    step.cfg.revisit.gone_glimpses = False
    assert step._gone_glimpses() == set()
    step.cfg.revisit.gone_glimpses = True
    frags = step.lifter.finalize(step.cfg.tracker.min_obs_per_track, keep=step._gone_glimpses())
    assert [(f.track_id, f.num_obs) for f in frags] == [(2, 5)]
    box = room.box_centres_world[3][0]
    assert np.linalg.norm(frags[0].points_xyz.mean(axis=0) - box) < 0.1
    assert 40.0e9 <= step._absences(frags)[frags[0].fragment_id] <= 40.5e9  # the first view back
    # the box still there: its place is never seen empty, the glimpse stays out
    step = glimpsed(tmp_path / "b", room.frames[5:])
    assert step._gone_glimpses() == set()
    assert step.lifter.finalize(step.cfg.tracker.min_obs_per_track, keep=step._gone_glimpses()) == []
    # three looks are not enough to keep a glimpse (revisit.gone_glimpse_min_obs)
    assert glimpsed(tmp_path / "c", later, frames=range(0, 3))._gone_glimpses() == set()
    # seen empty 1.6 s after the glimpse: it passed through the view (revisit.gone_glimpse_min_gap_s)
    step = glimpsed(tmp_path / "d", gone.frames[5:])
    assert step._first_seen_empty([step.revisits.points(2)[0]], [step.lifter.last_stamp_ns(2)]) == [2 * 10**9]
    assert step._gone_glimpses() == set()
    # the mover, glimpsed while it crossed the floor, is gone from where it was: it moved while seen
    step = glimpsed(tmp_path / "e", later, instance=5)
    assert step.lifter.centre_spread_m(2) > 0.3 and step._gone_glimpses() == set()
