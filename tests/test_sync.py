"""RGB↔depth pairing and pose interpolation (daaam_cli.sources.sync)."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from daaam_cli.core.geometry import make_T
from daaam_cli.sources.sync import PoseTrack, pair_stamps

MS = 1_000_000


def test_pair_stamps_exact_hits():
    stamps = np.array([0, 33, 66, 100]) * MS
    assert pair_stamps(stamps, stamps, 0) == [(0, 0), (1, 1), (2, 2), (3, 3)]


def test_pair_stamps_tolerance_and_nearest():
    rgb = np.array([0, 33, 66, 100]) * MS
    depth = np.array([5, 40, 90]) * MS  # 66 is 24 ms from both 40 and 90 → beyond 20 ms
    assert pair_stamps(rgb, depth, 20 * MS) == [(0, 0), (1, 1), (3, 2)]
    assert pair_stamps(rgb, depth, 4 * MS) == []
    assert pair_stamps(rgb, np.array([], dtype=np.int64), 20 * MS) == []


def test_pair_stamps_one_to_one_closest_wins():
    rgb = np.array([0, 10, 12]) * MS
    depth = np.array([11]) * MS  # 10 and 12 both 1 ms away; 0 is 11 ms away
    pairs = pair_stamps(rgb, depth, 20 * MS)
    assert len(pairs) == 1 and pairs[0][1] == 0 and pairs[0][0] in (1, 2)
    depth_used = [j for _, j in pair_stamps(np.arange(10) * MS, np.array([4, 5]) * MS, 20 * MS)]
    assert sorted(depth_used) == [0, 1]  # each depth image at most once


def _track() -> tuple[PoseTrack, np.ndarray, np.ndarray]:
    R0 = Rotation.from_euler("xyz", [0.1, -0.2, 0.3])
    R1 = Rotation.from_euler("xyz", [0.5, 0.4, -0.6])
    T0 = make_T(R0.as_matrix(), [0.0, 1.0, 2.0])
    T1 = make_T(R1.as_matrix(), [1.0, 3.0, -2.0])
    return PoseTrack.from_samples([100 * MS, 200 * MS], [T0, T1]), T0, T1


def test_pose_track_exact_hit_returns_sample():
    track, T0, T1 = _track()
    assert np.array_equal(track.at(100 * MS, 0), T0)
    assert np.array_equal(track.at(200 * MS, 0), T1)


def test_pose_track_midpoint_is_slerp():
    track, T0, T1 = _track()
    T = track.at(150 * MS, 60 * MS)
    assert T is not None
    np.testing.assert_allclose(T[:3, 3], (T0[:3, 3] + T1[:3, 3]) / 2, atol=1e-12)
    from scipy.spatial.transform import Slerp

    key = Rotation.from_matrix(np.stack([T0[:3, :3], T1[:3, :3]]))
    expected = Slerp([0.0, 1.0], key)([0.5]).as_matrix()[0]
    np.testing.assert_allclose(T[:3, :3], expected, atol=1e-9)
    np.testing.assert_allclose(T[3], [0, 0, 0, 1])


def test_pose_track_out_of_tolerance_is_none():
    track, T0, T1 = _track()
    assert track.at(150 * MS, 40 * MS) is None  # neighbours 50 ms away
    assert track.at(60 * MS, 30 * MS) is None  # 40 ms before the first sample
    assert np.array_equal(track.at(80 * MS, 30 * MS), T0)  # held within tolerance at the ends
    assert np.array_equal(track.at(220 * MS, 30 * MS), T1)
    assert track.at(231 * MS, 30 * MS) is None
    assert PoseTrack.from_samples([], np.zeros((0, 4, 4))).at(0, 10**9) is None


def test_pose_track_sorts_and_drops_duplicate_stamps():
    track, T0, T1 = _track()
    t = PoseTrack.from_samples([200 * MS, 100 * MS, 100 * MS], [T1, T0, T1])
    assert list(t.stamps_ns) == [100 * MS, 200 * MS]
    assert np.array_equal(t.T[0], T0)
