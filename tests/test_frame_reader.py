"""Random access to frames.parquet: the frames the stream decodes, each row group read once in index order."""

from __future__ import annotations

import numpy as np

from daaam_cli.artifacts.frames import EncodedFrame, FrameReader, FramesWriter, iter_frames
from daaam_cli.core.types import CameraIntrinsics


def _write(path, n=10, w=8, h=6):
    rng = np.random.default_rng(0)
    with FramesWriter(path, "hash", {}, row_group_frames=4) as writer:
        for k in range(n):
            T = np.eye(4)
            T[:3, 3] = [k, 0.5 * k, 0]
            writer.add(EncodedFrame(
                1_000_000 * k, T, CameraIntrinsics(5.0, 5.0, 4.0, 3.0, w, h), "raw_rgb8",
                rng.integers(0, 255, (h, w, 3), dtype=np.uint8).tobytes(), "raw_u16", 0.001,
                rng.integers(1, 4000, (h, w), dtype=np.uint16).tobytes(),
                instance_encoding="raw_u16", instance_bytes=np.full((h, w), 7, np.uint16).tobytes()))


def test_reader_gives_the_streamed_frames_in_any_order_and_reads_each_group_once_in_order(tmp_path):
    path = tmp_path / "frames.parquet"
    _write(path)
    streamed = {f.index: f for f in iter_frames(path)}
    reader = FrameReader(path)
    reads = []
    read_row_group = reader._pf.read_row_group

    def counted(group, columns=None):
        reads.append((group, tuple(columns or ())))
        return read_row_group(group, columns=columns)

    reader._pf.read_row_group = counted
    for k in [7, 2, 9, 0, 5]:
        got, want = reader.get(k), streamed[k]
        assert got.index == k and got.stamp_ns == want.stamp_ns
        assert np.array_equal(got.rgb, want.rgb) and np.array_equal(got.depth_m, want.depth_m)
        assert np.array_equal(got.T_world_cam, want.T_world_cam) and got.intrinsics == want.intrinsics
    reads.clear()
    for k in range(10):
        reader.get(k)
    assert [g for g, _ in reads] == [0, 1, 2]  # 4 frames a group: each group once
    assert all("instance_bytes" not in cols for _, cols in reads)  # the map's, never read here


def test_row_groups_close_at_a_byte_budget_and_intrinsics_read_no_image(tmp_path):
    path = tmp_path / "frames.parquet"
    w, h = 8, 6
    per_frame = 3 * w * h + 2 * w * h  # raw RGB + raw 16-bit depth
    with FramesWriter(path, "hash", {}, row_group_frames=64, row_group_bytes=3 * per_frame) as writer:
        for k in range(10):
            writer.add(EncodedFrame(k, np.eye(4), CameraIntrinsics(5.0, 6.0, 4.0, 3.0, w, h), "raw_rgb8",
                                    bytes(3 * w * h), "raw_u16", 0.001, bytes(2 * w * h)))
    reader = FrameReader(path)
    assert [reader._pf.metadata.row_group(g).num_rows for g in range(reader._pf.num_row_groups)] == [3, 3, 3, 1]
    assert [f.index for f in iter_frames(path)] == list(range(10))
    columns_read = []
    read_row_group = reader._pf.read_row_group

    def recorded(group, columns=None):
        columns_read.append(columns)
        return read_row_group(group, columns=columns)

    reader._pf.read_row_group = recorded
    assert reader.intrinsics() == CameraIntrinsics(5.0, 6.0, 4.0, 3.0, w, h)
    assert columns_read and all(c is not None and "rgb_bytes" not in c and "depth_bytes" not in c
                                for c in columns_read)
