"""The transform tree: chains through common ancestors, static + moving edges, interpolation."""

from __future__ import annotations

import numpy as np
import pytest

from daaam_cli.core.geometry import T_from_pose, invert_T, is_rigid, make_T
from daaam_cli.sources.tf_tree import TfTree, normalize_frame

MS = 1_000_000


def rot_z(deg: float) -> np.ndarray:
    a = np.deg2rad(deg)
    return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1.0]])


def random_T(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    return T_from_pose(rng.normal(size=3), q / np.linalg.norm(q))


def robot_tree() -> TfTree:
    """map →(static) odom →(moving, 0 and 100 ms) base_link →(static) camera, base_link →(static) lidar."""
    tree = TfTree()
    tree.add_static("map", "odom", make_T(rot_z(90), [1.0, 2.0, 0.0]))
    tree.add_sample("odom", "base_link", 0, make_T(np.eye(3), [0.0, 0.0, 0.0]))
    tree.add_sample("odom", "base_link", 100 * MS, make_T(rot_z(20), [1.0, 0.0, 0.0]))
    tree.add_static("base_link", "camera", make_T(np.eye(3), [0.2, 0.0, 0.5]))
    tree.add_static("base_link", "lidar", make_T(rot_z(180), [0.0, 0.0, 0.8]))
    return tree


def test_chain_composes_static_and_moving_edges_at_a_sample() -> None:
    tree = robot_tree()
    T = tree.lookup("map", "camera", 100 * MS, 10 * MS)
    expected = make_T(rot_z(90), [1, 2, 0]) @ make_T(rot_z(20), [1, 0, 0]) @ make_T(np.eye(3), [0.2, 0, 0.5])
    np.testing.assert_allclose(T, expected, atol=1e-12)
    assert tree.chain_frames("map", "camera") == ["map", "odom", "base_link", "camera"]
    assert tree.chain_sources("map", "camera") == ["/tf_static", "/tf"]


def test_moving_edge_is_interpolated_between_samples() -> None:
    tree = robot_tree()
    T = tree.lookup("odom", "base_link", 50 * MS, 60 * MS)
    assert T is not None
    np.testing.assert_allclose(T[:3, 3], [0.5, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(T[:3, :3], rot_z(10), atol=1e-9)  # slerp halfway


def test_lookup_outside_the_tolerance_is_none_and_static_chains_need_no_samples() -> None:
    tree = robot_tree()
    assert tree.lookup("map", "camera", 50 * MS, 40 * MS) is None  # both neighbours 50 ms away
    assert tree.lookup("map", "camera", 130 * MS, 20 * MS) is None  # past the end by 30 ms
    assert tree.lookup("map", "camera", 115 * MS, 20 * MS) is not None  # end sample held
    np.testing.assert_allclose(tree.lookup("camera", "lidar", 10**15, 0),
                               invert_T(make_T(np.eye(3), [0.2, 0, 0.5])) @ make_T(rot_z(180), [0, 0, 0.8]))
    assert tree.is_static_chain("camera", "lidar")
    assert not tree.is_static_chain("map", "camera")


def test_lookup_between_branches_goes_through_the_common_ancestor() -> None:
    tree = robot_tree()
    T_lidar_cam = tree.lookup("lidar", "camera", 0, 0)
    T_map_cam = tree.lookup("map", "camera", 0, 0)
    T_map_lidar = tree.lookup("map", "lidar", 0, 0)
    np.testing.assert_allclose(T_lidar_cam, invert_T(T_map_lidar) @ T_map_cam, atol=1e-12)
    np.testing.assert_allclose(tree.lookup("camera", "lidar", 0, 0) @ T_lidar_cam, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(tree.lookup("camera", "camera", 0, 0), np.eye(4))


def test_random_trees_compose_consistently() -> None:
    """lookup(a, c) = lookup(a, b) @ lookup(b, c) for any three frames of a random tree."""
    rng = np.random.default_rng(7)
    tree = TfTree()
    names = [f"f{i}" for i in range(12)]
    for i in range(1, len(names)):
        parent = names[int(rng.integers(0, i))]
        if i % 3:
            tree.add_static(parent, names[i], random_T(rng))
        else:
            for k in range(4):
                tree.add_sample(parent, names[i], k * 100 * MS, random_T(rng))
    assert tree.roots() == ["f0"]
    for _ in range(40):
        a, b, c = rng.choice(names, size=3)
        stamp = int(rng.integers(0, 300)) * MS
        T_ab, T_bc, T_ac = (tree.lookup(x, y, stamp, 100 * MS) for x, y in ((a, b), (b, c), (a, c)))
        assert is_rigid(T_ac)
        np.testing.assert_allclose(T_ab @ T_bc, T_ac, atol=1e-9)


def test_frame_names_lose_the_ros1_leading_slash() -> None:
    tree = TfTree()
    tree.add_static("/odom", "/base_link", np.eye(4))
    assert normalize_frame("/odom") == "odom"
    assert tree.frames == ["base_link", "odom"]
    assert "/base_link" in tree and tree.parent("base_link") == "odom"


def test_second_parent_loop_and_duplicate_source_are_ignored_with_a_note() -> None:
    tree = robot_tree()
    tree.add_sample("map", "base_link", 0, np.eye(4), source="/amcl")  # base_link already has parent odom
    tree.add_static("camera", "map", np.eye(4))  # would close a loop
    tree.add_sample("odom", "base_link", 0, np.eye(4), source="/odom")  # same edge, another topic
    assert tree.parent("base_link") == "odom" and tree.parent("map") is None
    assert len(tree.notes) == 3
    assert any("second parent 'map'" in n for n in tree.notes)
    assert any("loop" in n for n in tree.notes)
    assert any("/odom" in n and "already comes from /tf" in n for n in tree.notes)
    assert len(tree.sample_stamps("odom", "base_link")) == 2


def test_a_later_static_message_replaces_the_edge() -> None:
    tree = TfTree()
    tree.add_static("base_link", "camera", np.eye(4))
    tree.add_static("base_link", "camera", make_T(np.eye(3), [0, 0, 1.0]))
    np.testing.assert_allclose(tree.lookup("base_link", "camera", 0, 0)[:3, 3], [0, 0, 1.0])


def test_disconnected_frames() -> None:
    tree = robot_tree()
    tree.add_static("earth", "gps", np.eye(4))
    assert tree.roots() == ["earth", "map"]
    assert tree.root_of("camera") == "map"
    assert not tree.can_transform("gps", "camera")
    assert tree.chain_frames("gps", "camera") == []
    with pytest.raises(KeyError):
        tree.lookup("gps", "camera", 0, 0)
    assert "map → odom (/tf_static)" in tree.describe()
    assert "odom → base_link (/tf, 2 samples)" in tree.describe()
