"""``ingest/frames.parquet``: one row per synchronised RGB-D frame (format ``daaam.frames``).

Images are stored encoded, losslessly with respect to the source: JPEG/PNG bytes are kept
as they came (no re-encoding), raw ROS images are stored raw (Parquet's zstd compresses
them). Columns are documented in ``docs/artifacts.md``.

File-level ``extra`` metadata: ``up_world`` (unit 3-vector of the world's up direction, or
null when the source does not know it), ``world_frame``, ``camera_frame``, ``source``,
``source_format``, ``streams``.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from daaam_cli.artifacts.parquet_io import TableHeader, TableWriter, iter_batches, read_header
from daaam_cli.core.types import CameraIntrinsics, RGBDFrame
from daaam_cli.errors import ArtifactError

FORMAT = "daaam.frames"
SCHEMA_VERSION = "1.1"  # 1.1: pose_ok, pose_confidence (estimated poses)
MAJOR = 1

RGB_ENCODINGS = ("jpeg", "png", "raw_rgb8")
DEPTH_ENCODINGS = ("png16", "raw_u16", "raw_f32")
# Instance-id images (simulator ground truth) are optional: "png16" or "raw_u16"/"raw_u32".
INSTANCE_ENCODINGS = ("png16", "raw_u16", "raw_u32")


def schema() -> Any:
    import pyarrow as pa

    return pa.schema([
        pa.field("frame_index", pa.int32(), nullable=False),
        pa.field("stamp_ns", pa.int64(), nullable=False),
        pa.field("T_world_cam", pa.list_(pa.float64(), 16), nullable=False),
        pa.field("fx", pa.float64(), nullable=False),
        pa.field("fy", pa.float64(), nullable=False),
        pa.field("cx", pa.float64(), nullable=False),
        pa.field("cy", pa.float64(), nullable=False),
        pa.field("width", pa.int32(), nullable=False),
        pa.field("height", pa.int32(), nullable=False),
        pa.field("distortion", pa.list_(pa.float64())),
        pa.field("rgb_encoding", pa.string(), nullable=False),
        pa.field("rgb_bytes", pa.binary(), nullable=False),
        pa.field("depth_encoding", pa.string(), nullable=False),
        pa.field("depth_unit_m", pa.float64(), nullable=False),
        pa.field("depth_bytes", pa.binary(), nullable=False),
        pa.field("rgb_stamp_ns", pa.int64()),
        pa.field("depth_stamp_ns", pa.int64()),
        pa.field("instance_encoding", pa.string()),
        pa.field("instance_bytes", pa.binary()),
        # Estimated poses only (null when the recording gave them): False where tracking failed
        # (T_world_cam is then NaN and readers skip the frame), and the tracker's confidence.
        pa.field("pose_ok", pa.bool_()),
        pa.field("pose_confidence", pa.float32()),
    ])


@dataclass
class EncodedFrame:
    """A frame as stored: images still encoded. Produced by sources, consumed by the writer.
    ``T_world_cam`` is None when the source has no pose for it (poses are then estimated)."""

    stamp_ns: int
    T_world_cam: np.ndarray | None
    intrinsics: CameraIntrinsics
    rgb_encoding: str
    rgb_bytes: bytes
    depth_encoding: str
    depth_unit_m: float
    depth_bytes: bytes
    rgb_stamp_ns: int | None = None
    depth_stamp_ns: int | None = None
    instance_encoding: str | None = None
    instance_bytes: bytes | None = None
    pose_ok: bool | None = None
    pose_confidence: float | None = None


_NO_POSE = [float("nan")] * 16


# -- decoding -------------------------------------------------------------------------------

def decode_rgb(encoding: str, data: bytes, width: int, height: int) -> np.ndarray:
    """(H, W, 3) uint8 RGB."""
    import cv2

    if encoding == "raw_rgb8":
        arr = np.frombuffer(data, dtype=np.uint8)
        if arr.size != width * height * 3:
            raise ArtifactError(f"raw_rgb8 image has {arr.size} bytes, expected {width * height * 3}")
        return arr.reshape(height, width, 3)
    if encoding in ("jpeg", "png"):
        bgr = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_COLOR)
        if bgr is None:
            raise ArtifactError(f"could not decode {encoding} colour image")
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    raise ArtifactError(f"unknown rgb encoding '{encoding}'; known: {', '.join(RGB_ENCODINGS)}")


# The largest 16-bit value is "no reading" (saturated / out of range) in 7-Scenes and other
# Kinect-style data; scaled it would be a bogus 65.5 m (mm) or 10 m (Replica), so it decodes to 0.
DEPTH_U16_INVALID = 65535


def decode_depth(encoding: str, data: bytes, unit_m: float, width: int, height: int) -> np.ndarray:
    """(H, W) float32 metres; invalid pixels (0, 65535 in 16-bit depth, NaN, inf) become 0."""
    import cv2

    if encoding == "png16":
        raw = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
        if raw is None or raw.dtype != np.uint16:
            raise ArtifactError("could not decode 16-bit PNG depth image")
        depth = raw.astype(np.float32) * np.float32(unit_m)
        depth[raw == DEPTH_U16_INVALID] = 0.0
    elif encoding == "raw_u16":
        raw = np.frombuffer(data, dtype=np.uint16)
        if raw.size != width * height:
            raise ArtifactError(f"raw_u16 depth has {raw.size} pixels, expected {width * height}")
        depth = raw.reshape(height, width).astype(np.float32) * np.float32(unit_m)
        depth[raw.reshape(height, width) == DEPTH_U16_INVALID] = 0.0
    elif encoding == "raw_f32":
        raw = np.frombuffer(data, dtype=np.float32)
        if raw.size != width * height:
            raise ArtifactError(f"raw_f32 depth has {raw.size} pixels, expected {width * height}")
        depth = raw.reshape(height, width) * np.float32(unit_m)
        depth = np.where(np.isfinite(depth), depth, 0.0).astype(np.float32)
    else:
        raise ArtifactError(f"unknown depth encoding '{encoding}'; known: {', '.join(DEPTH_ENCODINGS)}")
    return depth


def decode_instance(encoding: str, data: bytes, width: int, height: int) -> np.ndarray:
    """(H, W) int64 instance ids (0 = background)."""
    import cv2

    if encoding == "png16":
        raw = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
        if raw is None:
            raise ArtifactError("could not decode instance image")
        return raw.astype(np.int64)
    dtype = {"raw_u16": np.uint16, "raw_u32": np.uint32}.get(encoding)
    if dtype is None:
        raise ArtifactError(f"unknown instance encoding '{encoding}'")
    raw = np.frombuffer(data, dtype=dtype)
    if raw.size != width * height:
        raise ArtifactError(f"instance image has {raw.size} pixels, expected {width * height}")
    return raw.reshape(height, width).astype(np.int64)


# -- writing --------------------------------------------------------------------------------

class FramesWriter:
    """Streams :class:`EncodedFrame` s into ``frames.parquet`` (atomic, row-group batches)."""

    def __init__(self, path: Path, config_hash: str, extra: dict[str, Any], row_group_frames: int = 64,
                 row_group_bytes: int | None = None):
        """A row group is written once it holds ``row_group_frames`` frames or, with
        ``row_group_bytes``, once its frames' encoded images reach that many bytes (a random read
        of one frame decodes its whole group)."""
        header = TableHeader(format=FORMAT, schema_version=SCHEMA_VERSION, config_hash=config_hash, extra=extra)
        self._writer = TableWriter(path, schema(), header)
        self._pending: list[EncodedFrame] = []
        self._pending_bytes = 0
        self._row_group = max(1, row_group_frames)
        self._row_group_bytes = row_group_bytes
        self.count = 0

    def __enter__(self) -> FramesWriter:
        self._writer.__enter__()
        return self

    def add(self, frame: EncodedFrame) -> None:
        self._pending.append(frame)
        self._pending_bytes += len(frame.rgb_bytes) + len(frame.depth_bytes) + len(frame.instance_bytes or b"")
        if len(self._pending) >= self._row_group or (
                self._row_group_bytes is not None and self._pending_bytes >= self._row_group_bytes):
            self._flush()

    def _flush(self) -> None:
        if not self._pending:
            return
        fs = self._pending
        self._writer.write({
            "frame_index": [self.count + i for i in range(len(fs))],
            "stamp_ns": [int(f.stamp_ns) for f in fs],
            "T_world_cam": [_NO_POSE if f.T_world_cam is None else
                            np.asarray(f.T_world_cam, dtype=np.float64).reshape(16).tolist() for f in fs],
            "fx": [f.intrinsics.fx for f in fs],
            "fy": [f.intrinsics.fy for f in fs],
            "cx": [f.intrinsics.cx for f in fs],
            "cy": [f.intrinsics.cy for f in fs],
            "width": [f.intrinsics.width for f in fs],
            "height": [f.intrinsics.height for f in fs],
            "distortion": [list(f.intrinsics.distortion) for f in fs],
            "rgb_encoding": [f.rgb_encoding for f in fs],
            "rgb_bytes": [f.rgb_bytes for f in fs],
            "depth_encoding": [f.depth_encoding for f in fs],
            "depth_unit_m": [float(f.depth_unit_m) for f in fs],
            "depth_bytes": [f.depth_bytes for f in fs],
            "rgb_stamp_ns": [f.rgb_stamp_ns for f in fs],
            "depth_stamp_ns": [f.depth_stamp_ns for f in fs],
            "instance_encoding": [f.instance_encoding for f in fs],
            "instance_bytes": [f.instance_bytes for f in fs],
            "pose_ok": [f.pose_ok for f in fs],
            "pose_confidence": [f.pose_confidence for f in fs],
        })
        self.count += len(fs)
        self._pending = []
        self._pending_bytes = 0

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is None:
            self._flush()
            if self.count == 0:
                # An empty frames table is never a valid artifact.
                exc_type = ArtifactError
                err = ArtifactError("no frames to write")
                self._writer.__exit__(exc_type, err, None)
                raise err
        self._writer.__exit__(exc_type, exc, tb)


# -- reading --------------------------------------------------------------------------------

@dataclass(frozen=True)
class FramesInfo:
    path: Path
    num_frames: int
    extra: dict[str, Any]
    config_hash: str

    @property
    def up_world(self) -> np.ndarray | None:
        up = self.extra.get("up_world")
        return None if up is None else np.asarray(up, dtype=np.float64)

    @property
    def platform(self) -> str:
        """What carried the camera, as the source knows it: "handheld" | "robot" | "unknown"."""
        return str(self.extra.get("platform") or "unknown")


def frames_info(path: Path) -> FramesInfo:
    import pyarrow.parquet as pq

    header = read_header(path)
    if header.format != FORMAT or header.major != MAJOR:
        from daaam_cli.artifacts.parquet_io import check_header

        check_header(path, FORMAT, MAJOR)
    n = pq.ParquetFile(path).metadata.num_rows
    return FramesInfo(Path(path), n, header.extra, header.config_hash)


def iter_frames(
    path: Path,
    with_images: bool = True,
    batch_size: int = 32,
    start: int = 0,
    stop: int | None = None,
) -> Iterator[RGBDFrame]:
    """Decode frames in order. ``with_images=False`` skips image decoding (empty arrays).
    Frames whose estimated pose failed (``pose_ok`` false) are skipped."""
    cols = None if with_images else [
        "frame_index", "stamp_ns", "T_world_cam", "fx", "fy", "cx", "cy", "width", "height", "distortion",
        *_pose_columns(path),
    ]
    for batch in iter_batches(path, FORMAT, MAJOR, columns=cols, batch_size=batch_size):
        rows = batch.to_pydict()
        ok = rows.get("pose_ok") or [None] * batch.num_rows
        for i in range(batch.num_rows):
            if ok[i] is False:
                continue
            idx = rows["frame_index"][i]
            if idx < start:
                continue
            if stop is not None and idx >= stop:
                return
            w, h = rows["width"][i], rows["height"][i]
            intr = CameraIntrinsics(rows["fx"][i], rows["fy"][i], rows["cx"][i], rows["cy"][i], w, h,
                                    tuple(rows["distortion"][i] or ()))
            T = np.asarray(rows["T_world_cam"][i], dtype=np.float64).reshape(4, 4)
            extras: dict[str, np.ndarray] = {}
            if with_images:
                rgb = decode_rgb(rows["rgb_encoding"][i], rows["rgb_bytes"][i], w, h)
                depth = decode_depth(rows["depth_encoding"][i], rows["depth_bytes"][i], rows["depth_unit_m"][i], w, h)
                if rows["instance_bytes"][i] is not None:
                    extras["instance_ids"] = decode_instance(rows["instance_encoding"][i], rows["instance_bytes"][i], w, h)
            else:
                rgb = np.zeros((0, 0, 3), np.uint8)
                depth = np.zeros((0, 0), np.float32)
            yield RGBDFrame(idx, int(rows["stamp_ns"][i]), T, intr, rgb, depth, extras)


def _pose_columns(path: Path) -> list[str]:
    """``pose_ok`` when the file has it (schema ≥ 1.1)."""
    import pyarrow.parquet as pq

    return ["pose_ok"] if "pose_ok" in pq.read_schema(path).names else []


def read_poses(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(stamps_ns (N,), T_world_cam (N, 4, 4)) of the posed frames, without touching the images."""
    from daaam_cli.artifacts.parquet_io import read_table

    table = read_table(path, FORMAT, MAJOR, columns=["stamp_ns", "T_world_cam", *_pose_columns(path)])
    stamps = table.column("stamp_ns").to_numpy()
    T = np.asarray(table.column("T_world_cam").combine_chunks().flatten().to_numpy(), dtype=np.float64)
    T = T.reshape(-1, 4, 4)
    if "pose_ok" in table.column_names:
        keep = np.asarray([v is not False for v in table.column("pose_ok").to_pylist()])
        stamps, T = stamps[keep], T[keep]
    return stamps, T


def rewrite_poses(src: Path, dst: Path, config_hash: str, extra: dict[str, Any], T_world_cam: np.ndarray,
                  ok: np.ndarray, confidence: np.ndarray) -> None:
    """``dst``: the frames of ``src`` (row group by row group) with new poses, ``pose_ok`` and
    ``pose_confidence`` (NaN poses where not ok). Written atomically."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    pf = pq.ParquetFile(src)
    header = TableHeader(format=FORMAT, schema_version=SCHEMA_VERSION, config_hash=config_hash, extra=extra)
    with TableWriter(dst, schema(), header) as writer:
        start = 0
        for g in range(pf.num_row_groups):
            table = pf.read_row_group(g)
            n = table.num_rows
            rows = slice(start, start + n)
            T = np.where(ok[rows, None, None], T_world_cam[rows], np.nan).reshape(n, 16)
            table = table.set_column(table.schema.get_field_index("T_world_cam"), "T_world_cam",
                                     pa.array(list(T), type=pa.list_(pa.float64(), 16)))
            table = table.set_column(table.schema.get_field_index("pose_ok"), "pose_ok",
                                     pa.array(ok[rows].tolist(), type=pa.bool_()))
            table = table.set_column(table.schema.get_field_index("pose_confidence"), "pose_confidence",
                                     pa.array(confidence[rows].astype(np.float32), type=pa.float32()))
            writer.write_arrow(table)
            start += n


# what a frame read back needs (the instance images are the map's, through the frame stream)
_READ_COLUMNS = ("frame_index", "stamp_ns", "T_world_cam", "fx", "fy", "cx", "cy", "width", "height",
                 "distortion", "rgb_encoding", "rgb_bytes", "depth_encoding", "depth_unit_m", "depth_bytes")


class FrameReader:
    """Random access to single frames of ``frames.parquet``. It caches one row group (of the
    columns a frame needs), so reading frames in index order reads each group once."""

    def __init__(self, path: Path):
        import pyarrow.parquet as pq

        from daaam_cli.artifacts.parquet_io import check_header

        check_header(path, FORMAT, MAJOR)
        self.path = Path(path)
        self._pf = pq.ParquetFile(path)
        sizes = [self._pf.metadata.row_group(k).num_rows for k in range(self._pf.num_row_groups)]
        self._starts = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        names = set(self._pf.schema_arrow.names)
        self._columns = [c for c in _READ_COLUMNS if c in names]
        self._cached: tuple[int, Any] | None = None
        self.num_frames = int(self._starts[-1])

    def intrinsics(self) -> CameraIntrinsics:
        """The first frame's camera, read from the small columns only (no image is decoded)."""
        if self.num_frames == 0:
            raise ArtifactError(f"'{self.path}' holds no frames")
        names = ["fx", "fy", "cx", "cy", "width", "height", "distortion"]
        row = self._pf.read_row_group(0, columns=[n for n in names if n in self._columns]).slice(0, 1).to_pylist()[0]
        return CameraIntrinsics(row["fx"], row["fy"], row["cx"], row["cy"], row["width"], row["height"],
                                tuple(row.get("distortion") or ()))

    def get(self, frame_index: int) -> RGBDFrame:
        if not 0 <= frame_index < self.num_frames:
            raise ArtifactError(f"frame {frame_index} is not in '{self.path}' ({self.num_frames} frames)")
        group = int(np.searchsorted(self._starts, frame_index, side="right") - 1)
        if self._cached is None or self._cached[0] != group:
            self._cached = (group, self._pf.read_row_group(group, columns=self._columns))
        table = self._cached[1]
        i = frame_index - int(self._starts[group])

        def value(name: str) -> Any:
            return table.column(name)[i].as_py()

        w, h = value("width"), value("height")
        intr = CameraIntrinsics(value("fx"), value("fy"), value("cx"), value("cy"), w, h,
                                tuple(value("distortion") or ()))
        T = np.asarray(value("T_world_cam"), dtype=np.float64).reshape(4, 4)
        rgb = decode_rgb(value("rgb_encoding"), value("rgb_bytes"), w, h)
        depth = decode_depth(value("depth_encoding"), value("depth_bytes"), value("depth_unit_m"), w, h)
        return RGBDFrame(value("frame_index"), int(value("stamp_ns")), T, intr, rgb, depth, {})


def decode_encoded(frame: EncodedFrame, index: int) -> RGBDFrame:
    """An :class:`EncodedFrame` (as a source yields it) decoded into an :class:`RGBDFrame`."""
    w, h = frame.intrinsics.width, frame.intrinsics.height
    extras: dict[str, np.ndarray] = {}
    if frame.instance_bytes is not None and frame.instance_encoding is not None:
        extras["instance_ids"] = decode_instance(frame.instance_encoding, frame.instance_bytes, w, h)
    return RGBDFrame(index, int(frame.stamp_ns), np.asarray(frame.T_world_cam, dtype=np.float64).reshape(4, 4),
                     frame.intrinsics, decode_rgb(frame.rgb_encoding, frame.rgb_bytes, w, h),
                     decode_depth(frame.depth_encoding, frame.depth_bytes, frame.depth_unit_m, w, h), extras)
