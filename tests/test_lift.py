"""Camera maths and 3D lifting of tracked masks, checked against an exactly rendered room."""

from __future__ import annotations

import numpy as np
import pytest
from synth_room import cached_sequence

from daaam_cli.core.camera import backproject, in_image, pixel_rays, project, transform_points
from daaam_cli.core.types import CameraIntrinsics, RGBDFrame
from daaam_cli.mapping.lift import FragmentAccumulator, LiftConfig


@pytest.fixture(scope="module")
def room():
    # y-down world (like 7-Scenes), yawed: nothing may assume z-up or axis-aligned rooms
    return cached_sequence("y_down", n_frames=48)


def _lift(seq, dilate_px: int = 0, cfg: LiftConfig | None = None):
    import cv2

    acc = FragmentAccumulator(cfg)
    for f, inst in zip(seq.frames, seq.instance_ids, strict=True):
        for box in seq.boxes:
            m = inst == box.instance_id
            if m.sum() < 30:
                continue
            if dilate_px:
                m = cv2.dilate(m.astype(np.uint8), np.ones((2 * dilate_px + 1,) * 2, np.uint8)).astype(bool)
            acc.add(f.index, f.stamp_ns, box.instance_id, m, f)
    return {fr.track_id: fr for fr in acc.finalize()}


def _true_aabb_world(seq, box, alpha_index: int = 0):
    c = seq.box_centres_world[box.instance_id][alpha_index]
    half = np.asarray(box.size_xyz) / 2
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
    corners_w = corners @ seq.T_world_scene[:3, :3].T + c
    return corners_w.min(axis=0), corners_w.max(axis=0)


# -- camera -------------------------------------------------------------------------------------

def test_backproject_then_project_returns_the_pixels():
    K = CameraIntrinsics(fx=300.0, fy=310.0, cx=80.5, cy=60.2, width=160, height=120)
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.5, 4.0, (120, 160)).astype(np.float32)
    depth[rng.random((120, 160)) < 0.1] = 0.0
    depth[5, 7] = np.nan
    mask = np.zeros((120, 160), bool)
    mask[20:90, 30:140] = True
    T = np.eye(4)
    T[:3, :3] = np.array([[0, -1, 0], [0, 0, -1], [1, 0, 0]]).T  # any rotation
    T[:3, 3] = [1.0, -2.0, 0.5]
    for stride in (1, 3):
        pts, uv = backproject(depth, K, mask=mask, stride=stride, return_pixels=True)
        ok = mask & (depth > 0)
        assert pts.dtype == np.float32 and len(pts) == ok[::stride, ::stride].sum()
        assert np.all(ok[uv[:, 1], uv[:, 0]])
        world = transform_points(T, pts.astype(np.float64))
        uv2, z = project(world, T, K)
        np.testing.assert_allclose(uv2, uv, atol=1e-3)
        np.testing.assert_allclose(z, depth[uv[:, 1], uv[:, 0]], rtol=1e-5)
        assert in_image(uv2, K).all()
    assert pixel_rays(K) is pixel_rays(K)  # cached grids
    uv_back, _ = project(np.array([[1.0, -2.0, 0.0]]), T, K)  # behind the camera
    assert np.isnan(uv_back).all() and not in_image(uv_back, K).any()


# -- lifting ------------------------------------------------------------------------------------

def test_static_boxes_centroids_within_3cm_and_bboxes_contain_them(room):
    frags = _lift(room)
    for box in room.boxes:
        if box.path_end_xyz is not None:
            continue
        fr = frags[box.instance_id]
        truth = room.box_centres_world[box.instance_id][0]
        err = np.linalg.norm(fr.centroid_xyz - truth)
        assert err < 0.03, (box.name, err)
        lo, hi = _true_aabb_world(room, box)
        # the 2-98 % percentile box (widened for the cut share) of voxelised surface points: on a
        # box yawed against the world axes the extreme corner is a sliver that percentiles cut
        tol = 0.04
        assert np.all(fr.bbox_min_xyz <= lo + tol) and np.all(fr.bbox_max_xyz >= hi - tol), box.name
        assert np.all(fr.extent_xyz <= (hi - lo) + 0.05), box.name
        assert not fr.is_dynamic and fr.trajectory_xyz is None, box.name
        assert fr.points_xyz.dtype == np.float32 and fr.points_rgb.shape == fr.points_xyz.shape
        # per-observation timeline
        assert fr.num_obs == len(fr.obs_frame_index) == len(fr.obs_centroid_xyz) == len(fr.obs_pixel_area)
        assert fr.first_frame_index == fr.obs_frame_index[0] and fr.last_frame_index == fr.obs_frame_index[-1]
        assert np.all(np.diff(fr.obs_stamp_ns) > 0) and np.all(fr.obs_pixel_area >= 30)
        # per-observation centroids lie on the visible surface, inside the box
        c = fr.obs_centroid_xyz[np.isfinite(fr.obs_centroid_xyz).all(axis=1)]
        assert np.all((c >= lo - 0.03) & (c <= hi + 0.03))
    ids = [fr.fragment_id for fr in frags.values()]
    assert sorted(ids) == list(range(len(ids)))


def test_masks_bleeding_onto_the_background_are_cleaned_by_the_depth_band(room):
    """Masks that spill onto background seen past the outline (4 px rims whose depth is more
    than 0.4 m behind the object's back) are cleaned by the depth gap / band rules; without
    them the centroids are pulled away."""
    import cv2

    def lift(cfg):
        acc = FragmentAccumulator(cfg)
        for f, inst in zip(room.frames, room.instance_ids, strict=True):
            for box in room.boxes[1:4]:
                m = inst == box.instance_id
                if m.sum() < 300:  # a rim larger than the object itself would win the median
                    continue
                rim = cv2.dilate(m.astype(np.uint8), np.ones((9, 9), np.uint8)).astype(bool) & ~m
                far = rim & (f.depth_m > f.depth_m[m].max() + 0.4)
                acc.add(f.index, f.stamp_ns, box.instance_id, m | far, f)
        return {fr.track_id: fr for fr in acc.finalize()}

    errs_on, errs_off = [], []
    for cfg, errs in ((LiftConfig(), errs_on), (LiftConfig(depth_band_rel=100.0, depth_band_min_m=100.0, depth_gap_m=100.0), errs_off)):
        frags = lift(cfg)
        for box in room.boxes[1:4]:
            errs.append(np.linalg.norm(frags[box.instance_id].centroid_xyz - room.box_centres_world[box.instance_id][0]))
    assert max(errs_on) < 0.03, errs_on
    assert max(errs_off) > 0.05, errs_off  # the test has teeth


def test_one_frame_that_leaked_onto_a_neighbour_leaves_no_island(room):
    """A segment joined to a separate object in one frame (the mug beside a bottle) adds an
    island of voxels no other view confirms: it is dropped, the object's box stays its own.
    Without the filter (min_voxel_views 1) the box grows to take in the neighbour."""
    by_name = {b.name: b for b in room.boxes}

    def lift(target, leak, cfg):
        a, b = by_name[target], by_name[leak]
        both = [k for k, inst in enumerate(room.instance_ids)
                if (inst == a.instance_id).sum() >= 30 and (inst == b.instance_id).sum() >= 30]
        worst = max(both, key=lambda k: int((room.instance_ids[k] == b.instance_id).sum()))
        acc = FragmentAccumulator(cfg)
        for k, (f, inst) in enumerate(zip(room.frames, room.instance_ids, strict=True)):
            m = inst == a.instance_id
            if m.sum() >= 30:
                acc.add(f.index, f.stamp_ns, a.instance_id, m | (inst == b.instance_id) if k == worst else m, f)
        return acc.finalize()[0]

    for target, leak in (("box_floor", "box_on_table"), ("crate", "box_on_table"), ("box_floor", "crate")):
        clean = _lift(room)[by_name[target].instance_id]
        kept = lift(target, leak, LiftConfig())
        np.testing.assert_allclose(kept.extent_xyz, clean.extent_xyz, atol=0.01)
        assert abs(len(kept.points_xyz) - len(clean.points_xyz)) <= 0.01 * len(clean.points_xyz)
        grown = lift(target, leak, LiftConfig(min_voxel_views=1))
        assert grown.extent_xyz.max() > clean.extent_xyz.max() + 0.3, (target, leak)  # the test has teeth


def test_moving_box_is_dynamic_with_a_trajectory(room):
    frags = _lift(room)
    mover = next(b for b in room.boxes if b.path_end_xyz is not None)
    fr = frags[mover.instance_id]
    assert fr.is_dynamic and fr.displacement_m > 1.0
    assert fr.trajectory_xyz is not None and fr.trajectory_stamp_ns is not None
    assert fr.trajectory_xyz.shape == (len(fr.trajectory_stamp_ns), 3) and len(fr.trajectory_stamp_ns) >= 8
    truth = room.box_centres_world[mover.instance_id]  # per frame; frame k has stamp k * 0.1 s
    idx = (fr.trajectory_stamp_ns // 100_000_000).astype(int)
    err = np.linalg.norm(fr.trajectory_xyz - truth[idx], axis=1)
    assert np.median(err) < 0.15  # a visible-surface median of a 25 cm box
    # its geometry is that of the last position
    assert np.linalg.norm(fr.centroid_xyz - truth[fr.last_frame_index]) < 0.15
    assert np.all(fr.extent_xyz < 0.6)


def test_short_tracks_are_not_fragments(room):
    acc = FragmentAccumulator()
    seen = [(f, inst == 2) for f, inst in zip(room.frames, room.instance_ids, strict=True) if (inst == 2).sum() >= 30]
    for f, m in seen[:5]:
        acc.add(f.index, f.stamp_ns, 77, m, f)
    for f, m in seen[:9]:
        acc.add(f.index, f.stamp_ns, 78, m, f)
    assert [fr.track_id for fr in acc.finalize(min_obs=8)] == [78]
    assert acc.track_ids == []


def test_observations_without_depth_count_but_give_no_centroid(room):
    f0 = room.frames[0]
    empty = RGBDFrame(f0.index, f0.stamp_ns, f0.T_world_cam, f0.intrinsics, f0.rgb,
                      np.zeros_like(f0.depth_m))
    acc = FragmentAccumulator()
    mask = room.instance_ids[0] == 1
    obs = acc.add(0, 0, 5, mask, empty)
    assert np.isnan(obs.centroid_xyz).all() and obs.pixel_area == mask.sum() and obs.num_valid_px == 0
    for k in range(1, 9):
        acc.add(k, k, 5, mask, f0 if k > 4 else empty)
    (fr,) = acc.finalize()
    assert fr.num_obs == 9 and np.isnan(fr.obs_centroid_xyz[:5]).all() and np.isfinite(fr.centroid_xyz).all()
    # a track that never had depth is dropped
    for k in range(9):
        acc.add(k, k, 6, mask, empty)
    assert acc.finalize() == []


def test_finalize_by_track_continues_fragment_ids(room):
    acc = FragmentAccumulator(LiftConfig(min_obs=2))
    f = room.frames[0]
    for tid in (1, 3):
        m = room.instance_ids[0] == tid
        acc.add(0, 0, tid, m, f)
        acc.add(1, 1, tid, m, f)
    first = acc.finalize(track_ids=[3])
    rest = acc.finalize()
    assert [fr.fragment_id for fr in first + rest] == [0, 1] and [fr.track_id for fr in first + rest] == [3, 1]


def test_fragment_points_are_capped():
    K = CameraIntrinsics(fx=200.0, fy=200.0, cx=79.5, cy=59.5, width=160, height=120)
    depth = np.full((120, 160), 1.0, np.float32)
    rgb = np.zeros((120, 160, 3), np.uint8)
    acc = FragmentAccumulator(LiftConfig(voxel_size_m=0.002, max_points_per_fragment=500, min_obs=1))
    mask = np.ones((120, 160), bool)
    for k in range(6):
        T = np.eye(4)
        T[0, 3] = 0.3 * k  # a wall slid sideways: many distinct voxels
        acc.add(k, k, 1, mask, RGBDFrame(k, k, T, K, rgb, depth))
    (fr,) = acc.finalize()
    assert fr.num_points == 500


def test_merge_tracks_folds_observations_in_frame_order():
    from daaam_cli.core.types import CameraIntrinsics, RGBDFrame
    from daaam_cli.mapping.lift import FragmentAccumulator

    K = CameraIntrinsics(100.0, 100.0, 32.0, 24.0, 64, 48)
    depth = np.full((48, 64), 2.0, np.float32)
    mask = np.zeros((48, 64), bool)
    mask[16:32, 24:40] = True
    acc = FragmentAccumulator()
    for i in range(10):
        frame = RGBDFrame(i, i * 100, np.eye(4), K, np.zeros((48, 64, 3), np.uint8), depth)
        acc.add(i, i * 100, 1 if i % 2 == 0 else 2, mask, frame)
    acc.merge_tracks(2, 1)
    frags = acc.finalize(min_obs=8)
    assert len(frags) == 1 and frags[0].num_obs == 10
    assert frags[0].obs_frame_index.tolist() == list(range(10))
    np.testing.assert_allclose(frags[0].centroid_xyz[2], 2.0, atol=0.05)


def _views_and_check(seq):
    from daaam_cli.mapping.views import make_view, seen_through_votes

    views = [make_view(f) for f in seq.frames]
    return views, lambda pts, seen: seen_through_votes(views, pts, seen)


def test_motion_check_keeps_a_mover_dynamic_and_rejects_a_track_that_jumped_between_static_objects(room):
    views, check = _views_and_check(room)
    mover = next(b for b in room.boxes if b.path_end_xyz is not None)
    a, b = (next(x for x in room.boxes if x.name == n) for n in ("crate", "table"))
    half = 4  # the crate is in view in frames 0-7, 22-23 and 38-41, the table in 0-23
    results = {}
    for with_check in (False, True):
        # 48 frames see the crate again only briefly: fewer votes than the default minimum
        acc = FragmentAccumulator(LiftConfig(motion_min_votes=20), seen_through=check if with_check else None)
        for k, (f, inst) in enumerate(zip(room.frames, room.instance_ids, strict=True)):
            m = inst == mover.instance_id
            if m.sum() >= 30:
                acc.add(f.index, f.stamp_ns, mover.instance_id, m, f)
            # track 99 follows the crate, then jumps to the table 2.9 m away (a tracker error); the
            # crate is seen again, still in its place, once the track is on the table
            m = inst == (a.instance_id if k < half else b.instance_id)
            if m.sum() >= 30:
                acc.add(f.index, f.stamp_ns, 99, m, f)
        results[with_check] = {fr.track_id: fr for fr in acc.finalize()}
    # without the check the jump reads as motion
    assert results[False][99].is_dynamic and results[False][99].motion_votes is None
    jumped, moved = results[True][99], results[True][mover.instance_id]
    t, c = jumped.motion_votes
    assert not jumped.is_dynamic and t + c >= 20 and t < 0.2 * (t + c), jumped.motion_votes
    assert jumped.trajectory_xyz is None and np.all(jumped.extent_xyz > 0.5)  # both boxes' points kept
    # the mover: its old places are seen through, or too few votes to overrule the centroid test
    t, c = moved.motion_votes
    assert moved.is_dynamic and (t + c < 20 or t >= 0.2 * (t + c)), moved.motion_votes


def test_seen_through_votes_on_a_wall_and_the_space_in_front_of_it():
    from daaam_cli.mapping.views import DepthView, seen_through_votes

    K = np.array([[100.0, 0, 80], [0, 100.0, 60], [0, 0, 1]])
    wall = DepthView(2_000_000_000, np.eye(4), K, (160, 120), np.full((8, 10), 3.0, np.float32), 16)
    hidden = DepthView(2_000_000_000, np.eye(4), K, (160, 120), np.full((8, 10), 1.0, np.float32), 16)
    on_wall = np.array([[0.0, 0.0, 3.05], [0.3, 0.2, 2.95]])
    in_front = np.array([[0.0, 0.0, 2.0], [0.2, -0.1, 1.5]])
    seen = np.zeros(2, np.int64)
    assert seen_through_votes([wall], on_wall, seen) == (0, 2)
    assert seen_through_votes([wall], in_front, seen) == (2, 0)
    assert seen_through_votes([hidden], in_front, seen) == (0, 0)  # occluded: no vote
    # views before (or within after_s of) the last observation do not vote
    assert seen_through_votes([wall], in_front, np.full(2, 1_500_000_000)) == (0, 0)


def test_retired_tracks_wait_on_disk_and_come_back_exactly(room, tmp_path):
    """Closing a track (its tracker retired it) merges its voxel chunks and, with a spill folder,
    moves them to disk; the fragments are the same as when everything stays in memory."""

    def lift(spill):
        acc = FragmentAccumulator(spill_dir=spill)
        for k, (f, inst) in enumerate(zip(room.frames, room.instance_ids, strict=True)):
            for box in room.boxes:
                m = inst == box.instance_id
                if m.sum() >= 30:
                    acc.add(f.index, f.stamp_ns, box.instance_id, m, f)
            if k == 30:  # retire every track half-way; the later views reopen them from disk
                for tid in acc.track_ids:
                    acc.close(tid)
        spilled = acc.spilled
        waiting = len(list(spill.iterdir())) if spill is not None else 0
        frags = acc.finalize()
        left = len(list(spill.iterdir())) if spill is not None else 0
        acc.cleanup()
        return frags, spilled, (waiting, left)

    in_memory, _, _ = lift(None)
    on_disk, spilled, files = lift(tmp_path / "spill")
    assert spilled == len(room.boxes) and files == (len(room.boxes), 0)  # every store came back, its file went
    assert not (tmp_path / "spill").exists()
    assert len(on_disk) == len(in_memory)
    for a, b in zip(in_memory, on_disk, strict=True):
        assert a.track_id == b.track_id and a.num_obs == b.num_obs
        np.testing.assert_array_equal(a.points_xyz, b.points_xyz)
        np.testing.assert_array_equal(a.centroid_xyz, b.centroid_xyz)


def test_masks_lifted_ahead_make_the_fragments_the_accumulator_makes_from_the_masks(room):
    """The map's prepare process lifts each mask (lift_mask) and the accumulator only adds the
    voxels: the fragments are those it makes lifting the masks itself, to the bit."""
    from daaam_cli.mapping.lift_mask import lift_mask

    seq, cfg = room, LiftConfig(max_points_per_fragment=500)  # small: the voxel store compacts often
    ahead, itself = FragmentAccumulator(cfg), FragmentAccumulator(cfg)
    for f, inst in zip(seq.frames, seq.instance_ids, strict=True):
        for box in seq.boxes:
            m = inst == box.instance_id
            lifted = lift_mask(cfg, m, f)
            a = ahead.add(f.index, f.stamp_ns, box.instance_id, None, f, lifted=lifted)
            b = itself.add(f.index, f.stamp_ns, box.instance_id, m, f)
            assert a.num_valid_px == b.num_valid_px and a.pixel_area == b.pixel_area
            assert (lifted.keys is None) == (a.num_valid_px < cfg.min_valid_pixels)
    got, want = ahead.finalize(), itself.finalize()
    assert len(got) == len(want) > 0
    for g, w in zip(got, want, strict=True):
        assert g.track_id == w.track_id
        assert np.array_equal(g.points_xyz, w.points_xyz) and np.array_equal(g.points_rgb, w.points_rgb)
        assert np.array_equal(g.obs_centroid_xyz, w.obs_centroid_xyz, equal_nan=True)
        assert np.array_equal(g.centroid_xyz, w.centroid_xyz, equal_nan=True)
    with pytest.raises(ValueError, match="needs a mask"):
        ahead.add(0, 0, 1, None, seq.frames[0])
