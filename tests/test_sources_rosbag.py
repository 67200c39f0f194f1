"""ROS 1 / ROS 2 / MCAP sources: real pose bags, image bags written from real 7-Scenes frames, bad input."""

from __future__ import annotations

import shutil
from pathlib import Path

import bagfactory as bf
import numpy as np
import pytest
from conftest import shared_data

from daaam_cli.artifacts import layout
from daaam_cli.artifacts.frames import frames_info, iter_frames
from daaam_cli.sources.rosbag import StreamPairer, read_transforms
from daaam_cli.sources.sync import pair_stamps

EVO = "tum_trajectories_and_bags_evo"
MS = 1_000_000


# -- real pose / tf bags ---------------------------------------------------------------------

def test_ros1_and_ros2_tf_bags_give_the_same_tree() -> None:
    ros1 = read_transforms(shared_data(f"{EVO}/bags/tf_example.bag"))
    ros2 = read_transforms(shared_data(f"{EVO}/bags/tf_example_ros2"))
    for tree in (ros1, ros2):
        assert tree.frames == ["base_footprint", "base_link", "odom"]
        assert tree.roots() == ["odom"]
        assert tree.is_static_chain("base_footprint", "base_link")
    stamps = ros1.sample_stamps("odom", "base_link")
    assert len(stamps) == 517  # one sample per /tf message (MANIFEST)
    np.testing.assert_array_equal(stamps, ros2.sample_stamps("odom", "base_link"))
    # The first /tf message, as the bag holds it: odom → base_footprint at 1714741164.177519307.
    first = ros1.lookup("odom", "base_footprint", 1714741164_177519307, 0)
    np.testing.assert_allclose(first[:3, 3], [1.1603796887148006, -2.942426888388735, 0.0])
    yaw = np.arctan2(first[1, 0], first[0, 0])
    np.testing.assert_allclose(yaw, 2 * np.arctan2(0.6808039454578293, 0.7324656905610344))
    for s in stamps[::25]:
        np.testing.assert_array_equal(ros1.lookup("odom", "base_link", int(s), 0),
                                      ros2.lookup("odom", "base_link", int(s), 0))


def test_mcap_odometry_is_the_same_edge_as_tf_and_amcl_agrees_with_the_chain() -> None:
    bag = shared_data(f"{EVO}/bags/nav2_turtlebot.mcap")
    tf = read_transforms(bag)  # /odom repeats the /tf edge odom → base_link: kept from /tf, noted
    assert tf.roots() == ["map"]
    assert tf.chain_frames("map", "oakd_rgb_camera_optical_frame")[:3] == ["map", "odom", "base_link"]
    assert any("/odom" in n for n in tf.notes)
    odom = read_transforms(bag, pose_topic="/odom")  # the Odometry topic wins the edge
    stamps = odom.sample_stamps("odom", "base_link")
    assert len(stamps) == 2639
    for s in stamps[::50]:
        np.testing.assert_allclose(odom.lookup("odom", "base_link", int(s), 0),
                                   tf.lookup("odom", "base_link", int(s), 0), atol=1e-12)
    # /amcl_pose (PoseWithCovarianceStamped, map → robot) against the tf chain map → odom → base_link.
    amcl = read_transforms(bag, pose_topic="/amcl_pose", camera_frame="amcl_robot")
    errors = []
    for s in amcl.sample_stamps("map", "amcl_robot"):
        T_tf = tf.lookup("map", "base_link", int(s), 200 * MS)
        if T_tf is not None:
            errors.append(np.linalg.norm(amcl.lookup("map", "amcl_robot", int(s), 0)[:3, 3] - T_tf[:3, 3]))
    assert len(errors) > 100
    assert np.median(errors) < 0.05 and max(errors) < 0.2


def test_ros1_posestamped_topics() -> None:
    bag = shared_data(f"{EVO}/bags/ROS_example.bag")
    tree = read_transforms(bag, pose_topic="groundtruth", camera_frame="body")
    stamps = tree.sample_stamps("groundtruth", "body")
    assert len(stamps) == 12765
    assert 888 < (stamps[-1] - stamps[0]) / 1e9 < 890  # 889 s (MANIFEST)
    xyz = np.stack([tree.lookup("groundtruth", "body", int(s), 0)[:3, 3] for s in stamps[::10]])
    path_m = np.linalg.norm(np.diff(xyz, axis=0), axis=1).sum()
    assert 250 < path_m < 350  # "about 300 m outdoor path"


@pytest.mark.parametrize("storage,kind", [("ros1", "tf"), ("sqlite3", "odom"), ("mcap_file", "pose_stamped")])
def test_tum_ground_truth_round_trips_through_every_bag_format(tmp_path: Path, storage: str, kind: str) -> None:
    """The TUM fr1/xyz ground truth written as /tf, Odometry or PoseStamped reads back unchanged."""
    stamps, T = bf.read_tum(shared_data(f"{EVO}/trajectories/freiburg1_xyz-groundtruth.txt"))
    stamps, T = stamps[:600], T[:600]
    bag = bf.write_trajectory_bag(tmp_path / bf.bag_name(storage), storage, stamps, T, kind=kind)
    tree = read_transforms(bag, camera_frame="kinect")
    assert tree.chain_frames("world", "kinect") == ["world", "kinect"]
    np.testing.assert_array_equal(tree.sample_stamps("world", "kinect"), stamps)
    got = np.stack([tree.lookup("world", "kinect", int(s), 0) for s in stamps])
    np.testing.assert_allclose(got, T, atol=1e-9)
    # Between the 100 Hz samples the interpolated pose stays between its neighbours.
    mid = tree.lookup("world", "kinect", int((stamps[10] + stamps[11]) // 2), 20 * MS)
    step = np.linalg.norm(T[11, :3, 3] - T[10, :3, 3])
    assert np.linalg.norm(mid[:3, 3] - T[10, :3, 3]) <= step + 1e-9


# -- image bags from real frames, end to end through the CLI ---------------------------------

@pytest.fixture(scope="module")
def scene() -> bf.SceneFrames:
    if not (bf.SEVEN_SCENES / "frames").is_dir():
        pytest.skip(f"test data '{bf.SEVEN_SCENES}' is absent")
    return bf.load_7scenes(10, start=100, step=3)


CASES = [
    ("ros1", "rgb8", "16UC1", "tf", 0),
    ("ros1", "png", "32FC1", "odom", 0),
    ("sqlite3", "jpeg", "32FC1", "odom", 0),
    ("sqlite3", "bgr8", "16UC1", "tf", 16),  # padded rows (step > width * bpp)
    ("mcap", "bgr8", "compressedDepth", "tf", 0),
    ("mcap_file", "mono8", "16UC1", "pose_stamped", 0),
    ("mcap_file", "jpeg", "16UC1", "tf", 0),
]


@pytest.mark.parametrize("storage,rgb,depth,pose,padding", CASES)
def test_image_bag_ingests_with_poses_intrinsics_and_images(daaam, scene, tmp_path: Path, storage: str,  # noqa: ANN001
                                                            rgb: str, depth: str, pose: str, padding: int) -> None:
    spec = bf.BagSpec(storage=storage, rgb=rgb, depth=depth, pose=pose, row_padding=padding,
                      instance=storage == "mcap_file")
    bag = bf.write_bag(tmp_path / bf.bag_name(storage), scene, spec)
    run = tmp_path / "run"
    rc, out, err = daaam("ingest", bag.path, "--out", run)
    assert rc == 0, err
    frames_path = run / "ingest" / "frames.parquet"
    info = frames_info(frames_path)
    assert info.num_frames == len(scene)
    assert info.extra["source_format"] == ("mcap" if storage == "mcap_file" else "rosbag")
    assert info.extra["world_frame"] == bf.WORLD and info.extra["camera_frame"] == bf.CAMERA
    assert info.extra["up_world"] == [0.0, 0.0, 1.0] and info.platform == "unknown"
    assert info.extra["streams"]["rgb"] == bag.topics["rgb"]
    assert info.extra["streams"]["depth"] == bag.topics["depth"]
    assert info.extra["streams"]["camera_info"] == bf.INFO_TOPIC
    for i, f in enumerate(iter_frames(frames_path)):
        assert f.stamp_ns == bag.stamps_ns[i]
        np.testing.assert_allclose(f.T_world_cam, bag.T_world_cam[i], atol=5e-4)  # quaternions of 7-Scenes R
        assert (f.intrinsics.fx, f.intrinsics.fy, f.intrinsics.cx, f.intrinsics.cy) == (585.0, 585.0, 320.0, 240.0)
        assert (f.intrinsics.width, f.intrinsics.height) == (640, 480)
        expected_rgb = scene.rgb(i)
        if rgb == "mono8":
            import cv2

            expected_rgb = np.repeat(cv2.cvtColor(expected_rgb, cv2.COLOR_RGB2GRAY)[..., None], 3, axis=2)
        np.testing.assert_array_equal(f.rgb, expected_rgb)
        np.testing.assert_allclose(f.depth_m, scene.depth_mm[i].astype(np.float32) / 1000, rtol=1e-6)
        if spec.instance:
            np.testing.assert_array_equal(f.extras["instance_ids"], scene.depth_mm[i] // 500)
    assert "frames" in out and "10" in out


def test_dropped_frames_are_counted(daaam, scene, tmp_path: Path) -> None:  # noqa: ANN001
    import json

    bag = bf.write_bag(tmp_path / "rec.bag", scene, bf.BagSpec(pose="tf", pose_until=6))
    rc, _, err = daaam("ingest", bag.path, "--out", tmp_path / "run")
    assert rc == 0, err
    summary = json.loads((tmp_path / "run" / layout.INGEST_SUMMARY).read_text())
    # Frame 6 is 33 ms after the last pose sample: held (tolerance 50 ms); 7, 8, 9 are dropped.
    assert frames_info(tmp_path / "run" / layout.FRAMES).num_frames == 7
    assert summary["frames"] == 7 and summary["candidates"] == 10
    assert summary["dropped_no_pose"] == 3 and summary["dropped_no_pair"] == 0


def test_one_worker_reads_without_the_reader_thread_and_writes_the_same_frames(daaam, scene, tmp_path: Path,  # noqa: ANN001
                                                                             monkeypatch) -> None:
    from daaam_cli.sources.rosbag import reader

    bag = bf.write_bag(tmp_path / "rec.mcap", scene, bf.BagSpec(storage="mcap_file"))
    rc, _, err = daaam("ingest", bag.path, "--out", tmp_path / "two")
    assert rc == 0, err

    def no_thread(*_a, **_k):  # noqa: ANN002, ANN003, ANN202
        raise AssertionError("one worker started the reader thread")

    monkeypatch.setattr(reader, "_prefetched", no_thread)
    rc, _, err = daaam("ingest", bag.path, "--out", tmp_path / "one", "--set", "runtime.workers=1")
    assert rc == 0, err
    assert (tmp_path / "one" / layout.FRAMES).read_bytes() == (tmp_path / "two" / layout.FRAMES).read_bytes()


def test_max_frames_stops_the_reader_thread(daaam, scene, tmp_path: Path) -> None:  # noqa: ANN001
    import threading

    bag = bf.write_bag(tmp_path / "rec.mcap", scene, bf.BagSpec(storage="mcap_file"))
    before = threading.active_count()
    rc, _, err = daaam("ingest", bag.path, "--out", tmp_path / "run", "--max-frames", "3")
    assert rc == 0, err
    assert frames_info(tmp_path / "run" / layout.FRAMES).num_frames == 3
    assert threading.active_count() == before


def test_ambiguous_colour_topics_ask_for_the_flag(daaam, scene, tmp_path: Path) -> None:  # noqa: ANN001
    bag = bf.write_bag(tmp_path / "rec.bag", scene, bf.BagSpec(second_rgb_topic="/camera2/color/image_raw"))
    rc, _, err = daaam("ingest", bag.path, "--out", tmp_path / "run")
    assert rc == 2
    assert "/camera2/color/image_raw" in err and bf.RGB_TOPIC in err and "--rgb-topic" in err
    rc, _, err = daaam("ingest", bag.path, "--out", tmp_path / "run", "--rgb-topic", bf.RGB_TOPIC)
    assert rc == 0, err


def test_stamps_reordered_within_the_window_come_out_sorted(daaam, scene, tmp_path: Path) -> None:  # noqa: ANN001
    stamps = list(1_700_000_000_000_000_000 + 33 * MS * np.arange(len(scene)))
    stamps[4], stamps[5] = stamps[5], stamps[4]  # header stamps out of bag order by one frame
    bag = bf.write_bag(tmp_path / "rec.bag", scene, bf.BagSpec(stamps_ns=stamps))
    rc, _, err = daaam("ingest", bag.path, "--out", tmp_path / "run")
    assert rc == 0, err
    got = [f.stamp_ns for f in iter_frames(tmp_path / "run" / "ingest" / "frames.parquet", with_images=False)]
    assert got == sorted(stamps)


def test_stream_pairer_matches_pair_stamps_in_any_bag_order() -> None:
    rng = np.random.default_rng(3)
    rgb = np.cumsum(rng.integers(25, 40, size=300)) * MS
    depth = np.sort(rgb + rng.integers(-15, 15, size=300) * MS)
    depth = np.delete(depth, rng.choice(300, size=30, replace=False))  # some colour images have no depth
    expected = [(int(rgb[i]), int(depth[j])) for i, j in pair_stamps(rgb, depth, 10 * MS)]
    # Bag order: receive time = stamp + up to 200 ms of latency.
    msgs = [("a", int(s)) for s in rgb] + [("b", int(s)) for s in depth]
    order = np.argsort([s + rng.integers(0, 200) * MS for _, s in msgs])
    pairer = StreamPairer(10 * MS)
    events = []
    for k in order:
        stream, stamp = msgs[k]
        events += pairer.push(stream, stamp, stamp)
    events += pairer.flush()
    assert [(a, b) for kind, a, b, _ in events if kind == "pair"] == expected
    assert sum(kind == "drop_a" for kind, *_ in events) == len(rgb) - len(expected)
    assert sum(kind == "drop_b" for kind, *_ in events) == len(depth) - len(expected)
    stamps = [s for *_, s in events if _[0] != "drop_b"]
    assert stamps == sorted(stamps)


@pytest.mark.parametrize("storage", ["ros1", "sqlite3", "mcap_file"])
def test_fast_image_parser_agrees_with_rosbags(scene, tmp_path: Path, storage: str) -> None:  # noqa: ANN001
    from rosbags.highlevel import AnyReader

    from daaam_cli.sources.rosbag import parse_image_message

    frames = bf.load_7scenes(2, start=100)
    for rgb in ("jpeg", "bgr8"):
        bag = bf.write_bag(tmp_path / bf.bag_name(storage, rgb), frames,
                           bf.BagSpec(storage=storage, rgb=rgb, instance=True, row_padding=3))
        with AnyReader([bag.path]) as reader:
            conns = [c for c in reader.connections if c.msgtype.endswith("Image")]
            assert len(conns) == 3
            for conn, _, raw in reader.messages(connections=conns):
                fast = parse_image_message(raw, conn.msgtype, storage == "ros1")
                ref = reader.deserialize(raw, conn.msgtype)
                assert fast is not None
                assert (fast.header.stamp.sec, fast.header.stamp.nanosec, fast.header.frame_id) == (
                    ref.header.stamp.sec, ref.header.stamp.nanosec, ref.header.frame_id)
                if conn.msgtype.endswith("CompressedImage"):
                    assert fast.format == ref.format
                else:
                    assert (fast.height, fast.width, fast.encoding, fast.is_bigendian, fast.step) == (
                        ref.height, ref.width, ref.encoding, ref.is_bigendian, ref.step)
                np.testing.assert_array_equal(fast.data, ref.data)
                assert parse_image_message(raw[: len(raw) // 2], conn.msgtype, storage == "ros1") is None


# -- bad input ------------------------------------------------------------------------------

def assert_refused(daaam, src: Path, run: Path, *words: str, args: tuple[str, ...] = ()) -> str:  # noqa: ANN001
    rc, _, err = daaam("ingest", src, "--out", run, *args)
    assert rc == 2, err
    assert "Traceback" not in err
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert str(src) in err
    for w in words:
        assert w in err, err
    assert not run.exists()
    return err


@pytest.mark.parametrize("name", ["ROS_example.bag", "nav2_turtlebot.mcap"])
def test_truncated_real_bag(daaam, tmp_path: Path, name: str) -> None:  # noqa: ANN001
    data = shared_data(f"{EVO}/bags/{name}").read_bytes()
    cut = tmp_path / name
    cut.write_bytes(data[: len(data) // 2])
    assert_refused(daaam, cut, tmp_path / "run", "cannot read the recording")


def test_truncated_ros2_sqlite_bag(daaam, tmp_path: Path) -> None:  # noqa: ANN001
    src = shared_data(f"{EVO}/bags/tf_example_ros2")
    bag = tmp_path / "tf_example_ros2"
    bag.mkdir()
    shutil.copy(src / "metadata.yaml", bag)
    data = (src / "tf_example.db3").read_bytes()
    (bag / "tf_example.db3").write_bytes(data[: len(data) // 2])
    assert_refused(daaam, bag, tmp_path / "run", "cannot read the recording")


@pytest.mark.parametrize("storage", ["ros1", "mcap_file"])
def test_truncated_image_bag(daaam, scene, tmp_path: Path, storage: str) -> None:  # noqa: ANN001
    bag = bf.write_bag(tmp_path / bf.bag_name(storage), scene, bf.BagSpec(storage=storage))
    data = bag.path.read_bytes()
    bag.path.write_bytes(data[: len(data) // 2])
    assert_refused(daaam, bag.path, tmp_path / "run", "cannot read the recording")


def test_garbage_file_with_bag_suffix(daaam, tmp_path: Path) -> None:  # noqa: ANN001
    bad = tmp_path / "junk.bag"
    bad.write_bytes(b"this is not a rosbag\n" * 100)
    assert_refused(daaam, bad, tmp_path / "run", "cannot read the recording")


def test_missing_topic_lists_the_available_ones(daaam, scene, tmp_path: Path) -> None:  # noqa: ANN001
    bag = bf.write_bag(tmp_path / "rec.bag", scene, bf.BagSpec())
    err = assert_refused(daaam, bag.path, tmp_path / "run", "topic '/camera/depth' not in", "available:",
                         f"{bf.DEPTH_TOPIC} (sensor_msgs/msg/Image", f"{bf.INFO_TOPIC} (sensor_msgs/msg/CameraInfo",
                         args=("--depth-topic", "/camera/depth"))
    assert "/tf (tf2_msgs/msg/TFMessage)" in err


def test_depth_with_a_colour_encoding(daaam, scene, tmp_path: Path) -> None:  # noqa: ANN001
    bag = bf.write_bag(tmp_path / "rec.bag", scene, bf.BagSpec(depth="rgb8"))
    assert_refused(daaam, bag.path, tmp_path / "run", bf.DEPTH_TOPIC, "'rgb8'", "16UC1")


def test_clock_jump_back_is_refused_as_non_monotonic(daaam, scene, tmp_path: Path) -> None:  # noqa: ANN001
    stamps = list(1_700_000_000_000_000_000 + 33 * MS * np.arange(len(scene)))
    stamps[5:] = [s - 2_000 * MS for s in stamps[5:]]  # the clock jumps back 2 s after frame 4
    bag = bf.write_bag(tmp_path / "rec.bag", scene, bf.BagSpec(stamps_ns=stamps))
    assert_refused(daaam, bag.path, tmp_path / "run", "not increasing")


def test_no_camera_info_and_no_pose(daaam, scene, tmp_path: Path) -> None:  # noqa: ANN001
    bag = bf.write_bag(tmp_path / "a.bag", scene, bf.BagSpec(camera_info=False))
    assert_refused(daaam, bag.path, tmp_path / "run", "CameraInfo")
    bag = bf.write_bag(tmp_path / "b.bag", scene, bf.BagSpec(pose="none"))
    # With --poses given a bag without poses is refused; by default (auto) they are estimated
    # (tests/test_poses.py).
    assert_refused(daaam, bag.path, tmp_path / "run", f"no pose source for the camera frame '{bf.CAMERA}'",
                   args=("--poses", "given"))
