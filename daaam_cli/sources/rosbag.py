"""ROS 1 bags, ROS 2 bags (folder, ``.db3``, ``.mcap``) and plain MCAP files, read through rosbags.

Two passes keep memory bounded:

1. the small topics: ``/tf``, ``/tf_static`` and pose topics (``nav_msgs/Odometry``,
   ``geometry_msgs/PoseStamped`` / ``PoseWithCovarianceStamped`` / ``TransformStamped``) are
   read whole into a :class:`~daaam_cli.sources.tf_tree.TfTree`; the first message of each
   image topic (encoding, frame) and of the CameraInfo topic is peeked at;
2. :meth:`RosbagSource.frames` streams the image and CameraInfo messages once, in a reader
   thread, pairs colour with depth by header stamp (:class:`StreamPairer`, the streaming form
   of :func:`~daaam_cli.sources.sync.pair_stamps`) and looks the camera pose up in the tree.
   Image messages are parsed without copying their pixels (:func:`parse_image_message`,
   rosbags' deserialiser as the fallback).

Images stay encoded as they came: raw ``Image`` data as ``raw_rgb8`` / ``raw_u16`` /
``raw_f32`` (BGR and mono converted to RGB, row padding removed), ``CompressedImage`` bytes as
``jpeg`` / ``png`` / ``png16``.

Stamps: header stamps, never receive times. Messages arrive in receive order, so the pairer
holds a short window (:data:`REORDER_SLACK_NS`) and emits frames sorted by stamp. A header
stamp that jumps back by more than that window is a broken clock: the pairer restarts and
the frames come out in bag order, so the stage's stamp check refuses the recording.
"""

from __future__ import annotations

import bisect
import contextlib
import queue
import struct
import threading
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from daaam_cli.artifacts.frames import EncodedFrame
from daaam_cli.core.geometry import quat_wxyz_to_matrix
from daaam_cli.core.types import CameraIntrinsics
from daaam_cli.errors import DaaamError, InputError
from daaam_cli.sources.base import SourceInfo, SourceStats
from daaam_cli.sources.sync import pair_stamps
from daaam_cli.sources.tf_tree import TfTree, normalize_frame

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
ODOMETRY = "nav_msgs/msg/Odometry"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
POSE_COV_STAMPED = "geometry_msgs/msg/PoseWithCovarianceStamped"
TRANSFORM_STAMPED = "geometry_msgs/msg/TransformStamped"
POSE_TYPES = (ODOMETRY, POSE_STAMPED, POSE_COV_STAMPED, TRANSFORM_STAMPED)
IMAGE_TYPES = (IMAGE, COMPRESSED)

COLOUR_ENCODINGS = ("rgb8", "bgr8", "rgba8", "bgra8", "mono8", "8UC3", "8UC1")
DEPTH_ENCODINGS = ("16UC1", "mono16", "32FC1")
INSTANCE_ENCODINGS = ("16UC1", "mono16", "32SC1", "32UC1", "8UC1", "mono8")
INSTANCE_WORDS = ("instance", "segmentation", "label")

REORDER_SLACK_NS = 500_000_000  # how far header stamps may run behind bag order
PREFETCH_FRAMES = 8  # frames read ahead of the consumer, at least (see RosbagSource.frames)
_NS = 1_000_000_000


def _norm_type(msgtype: str) -> str:
    """``sensor_msgs/Image`` → ``sensor_msgs/msg/Image``."""
    parts = msgtype.split("/")
    return f"{parts[0]}/msg/{parts[-1]}" if len(parts) == 2 else msgtype


def _stamp_ns(header: Any) -> int:
    return int(header.stamp.sec) * _NS + int(header.stamp.nanosec)


# -- reading with one error boundary ---------------------------------------------------------

class _Bag:
    """An open rosbags reader whose failures become :class:`InputError` naming the file."""

    def __init__(self, path: Path):
        self.path = path
        self._reader: Any = None

    def _fail(self, err: BaseException, doing: str) -> InputError:
        text = " ".join(str(a) for a in err.args) or type(err).__name__
        return InputError(f"'{self.path}': cannot read the recording (rosbags, {doing}: {text}); "
                          "the file may be truncated, corrupt or not a ROS bag / MCAP file")

    def __enter__(self) -> _Bag:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore

        try:
            self._reader = AnyReader([self.path], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
            self._reader.open()
        except DaaamError:
            raise
        except Exception as err:  # rosbags raises many types for broken files
            self._reader = None
            raise self._fail(err, "opening it") from None
        return self

    def __exit__(self, *exc: object) -> None:
        if self._reader is not None and self._reader.stack is not None:
            with contextlib.suppress(Exception):
                self._reader.close()

    @property
    def connections(self) -> list[Any]:
        return list(self._reader.connections)

    @property
    def is_ros1(self) -> bool:
        return not self._reader.is2

    def messages(self, connections: list[Any]) -> Iterator[tuple[Any, int, bytes]]:
        if not connections:
            return
        it = self._reader.messages(connections=connections)
        try:
            while True:
                try:
                    item = next(it)
                except StopIteration:
                    return
                except Exception as err:
                    raise self._fail(err, "reading messages") from None
                yield item
        finally:
            with contextlib.suppress(Exception):
                it.close()

    def deserialize(self, raw: bytes, conn: Any) -> Any:
        try:
            return self._reader.deserialize(raw, conn.msgtype)
        except Exception as err:
            raise self._fail(err, f"decoding a {conn.msgtype} message on '{conn.topic}'") from None

    def first(self, conn: Any) -> Any | None:
        for c, _, raw in self.messages([conn]):
            return self.deserialize(raw, c)
        return None


# -- fast image message parsing -------------------------------------------------------------

_U32 = struct.Struct("<I")


class _Stamp:
    __slots__ = ("sec", "nanosec")

    def __init__(self, sec: int, nanosec: int):
        self.sec, self.nanosec = sec, nanosec


class _Header:
    __slots__ = ("stamp", "frame_id")

    def __init__(self, stamp: _Stamp, frame_id: str):
        self.stamp, self.frame_id = stamp, frame_id


class _ImageMsg:
    """The fields of ``sensor_msgs/Image`` / ``CompressedImage`` the decoder uses; ``data`` is a
    zero-copy view into the raw message."""

    __slots__ = ("header", "height", "width", "encoding", "is_bigendian", "step", "format", "data")


def parse_image_message(raw: bytes, msgtype: str, ros1: bool) -> _ImageMsg | None:
    """Parse an Image or CompressedImage without copying its pixels (ROS 1 or little-endian CDR).

    Returns None when the bytes do not lay out exactly as the standard message (the caller
    then deserialises with rosbags).
    """
    buf = memoryview(raw)
    n = len(buf)
    u32 = _U32.unpack_from
    try:
        if ros1:
            base, pos = 0, 4  # seq
        else:
            if n < 4 or bytes(buf[:2]) != b"\x00\x01":  # CDR little-endian
                return None
            base, pos = 4, 4

        def align4(p: int) -> int:
            return p if ros1 else base + ((p - base + 3) & ~3)

        def string(p: int) -> tuple[str, int]:
            p = align4(p)
            (size,) = u32(buf, p)
            p += 4
            if p + size > n:
                raise ValueError
            text = bytes(buf[p:p + size])
            if not ros1:
                text = text[:-1] if text.endswith(b"\x00") else text
            return text.decode(), p + size

        sec, nsec = struct.unpack_from("<iI", buf, pos)
        frame_id, pos = string(pos + 8)
        msg = _ImageMsg()
        msg.header = _Header(_Stamp(sec, nsec), frame_id)
        if msgtype == IMAGE:
            pos = align4(pos)
            msg.height, msg.width = struct.unpack_from("<II", buf, pos)
            msg.encoding, pos = string(pos + 8)
            msg.is_bigendian = buf[pos]
            pos = align4(pos + 1)
            (msg.step,) = u32(buf, pos)
            pos += 4
            msg.format = ""
        elif msgtype == COMPRESSED:
            msg.format, pos = string(pos)
            msg.height = msg.width = msg.step = msg.is_bigendian = 0
            msg.encoding = ""
        else:
            return None
        pos = align4(pos)
        (size,) = u32(buf, pos)
        pos += 4
        if not (0 <= n - (pos + size) <= (0 if ros1 else 3)):
            return None
        msg.data = np.frombuffer(raw, dtype=np.uint8, count=size, offset=pos)
        return msg
    except (struct.error, ValueError, UnicodeDecodeError, IndexError):
        return None


# -- topic selection -------------------------------------------------------------------------

@dataclass
class TopicInfo:
    topic: str
    msgtype: str
    count: int
    connections: list[Any] = field(default_factory=list)
    encoding: str = ""  # Image.encoding or CompressedImage.format of the first message
    frame_id: str = ""

    @property
    def label(self) -> str:
        enc = f", {self.encoding}" if self.encoding else ""
        return f"{self.topic} ({self.msgtype}{enc})"


def _is_depth(t: TopicInfo) -> bool:
    name = t.topic.lower()
    return ("depth" in name or t.encoding in DEPTH_ENCODINGS or "compresseddepth" in t.encoding.lower())


def _is_instance(t: TopicInfo) -> bool:
    name = t.topic.lower()
    return any(w in name for w in INSTANCE_WORDS)


def _is_colour(t: TopicInfo) -> bool:
    if _is_instance(t) or _is_depth(t):
        return False
    name = t.topic.lower()
    if t.msgtype == COMPRESSED:
        return True
    return t.encoding in COLOUR_ENCODINGS or any(w in name for w in ("color", "colour", "rgb", "image"))


def _drop_transport_duplicates(cands: list[TopicInfo]) -> list[TopicInfo]:
    """``/x`` and ``/x/compressed`` are the same stream: keep the raw one."""
    names = {c.topic for c in cands}
    return [c for c in cands if not any(c.topic == f"{n}/{s}" for n in names
                                        for s in ("compressed", "compressedDepth"))]


def _namespace(topic: str) -> str:
    for suffix in ("/compressed", "/compressedDepth"):
        if topic.endswith(suffix):
            topic = topic[: -len(suffix)]
    return topic.rsplit("/", 1)[0]


class _Topics:
    """The bag's topics and the choice of which plays which role."""

    def __init__(self, path: Path, bag: _Bag):
        self.path = path
        self.by_name: dict[str, TopicInfo] = {}
        for c in bag.connections:
            msgtype = _norm_type(c.msgtype)
            t = self.by_name.setdefault(c.topic, TopicInfo(c.topic, msgtype, 0))
            t.count += int(c.msgcount)
            t.connections.append(c)
        for t in self.by_name.values():
            if t.msgtype in IMAGE_TYPES and t.count:
                msg = bag.first(t.connections[0])
                if msg is not None:
                    t.encoding = str(msg.encoding if t.msgtype == IMAGE else msg.format)
                    t.frame_id = normalize_frame(str(msg.header.frame_id))

    def of_type(self, *msgtypes: str) -> list[TopicInfo]:
        return [t for t in self.by_name.values() if t.msgtype in msgtypes]

    def available(self, msgtypes: Iterable[str] | None = None) -> str:
        ts = sorted(self.by_name.values(), key=lambda t: t.topic)
        if msgtypes is not None:
            ts = [t for t in ts if t.msgtype in tuple(msgtypes)] or ts
        return ", ".join(t.label for t in ts) or "none"

    def explicit(self, topic: str, flag: str, msgtypes: tuple[str, ...]) -> TopicInfo:
        t = self.by_name.get(topic)
        if t is None:
            raise InputError(f"topic '{topic}' not in '{self.path}'; available: {self.available()}")
        if t.msgtype not in msgtypes:
            raise InputError(f"topic '{topic}' in '{self.path}' is {t.msgtype}, expected "
                             f"{' or '.join(msgtypes)} for {flag}; candidates: {self.available(msgtypes)}")
        return t

    def choose(self, role: str, flag: str, cands: list[TopicInfo], prefer: list[Any]) -> TopicInfo:
        """One candidate, narrowed by the ``prefer`` predicates in turn; else an InputError."""
        cands = _drop_transport_duplicates(cands)
        for pred in prefer:
            if len(cands) <= 1:
                break
            narrowed = [c for c in cands if pred(c)]
            if narrowed:
                cands = narrowed
        if len(cands) == 1:
            return cands[0]
        if not cands:
            raise InputError(f"'{self.path}' has no {role} image topic; image topics: "
                             f"{self.available(IMAGE_TYPES)}; pass {flag} TOPIC")
        raise InputError(f"'{self.path}' has several {role} image topics: "
                         f"{', '.join(c.label for c in cands)}; pass {flag} TOPIC to choose one")


# -- image payloads --------------------------------------------------------------------------

def _rows(data: Any, height: int, width: int, bytes_per_pixel: int, step: int) -> np.ndarray:
    """The image's pixel bytes as (H, W * bpp) uint8 without row padding."""
    arr = np.frombuffer(data, dtype=np.uint8) if not isinstance(data, np.ndarray) else data.view(np.uint8)
    row = width * bytes_per_pixel
    step = step or row
    if arr.size < step * (height - 1) + row or step < row:
        raise ValueError(f"{arr.size} bytes for {width}×{height} × {bytes_per_pixel} B (step {step})")
    if step == row:
        return arr[: height * row].reshape(height, row)
    return np.lib.stride_tricks.as_strided(arr, (height, row), (step, 1))


_PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


class _Decoder:
    """Turns image messages into stored encodings; errors name the file and the topic."""

    def __init__(self, path: Path, depth_scale: float | None):
        self.path = path
        self.depth_scale = depth_scale

    def _bad(self, topic: str, what: str) -> InputError:
        return InputError(f"'{self.path}': topic '{topic}': {what}")

    def colour(self, topic: str, msgtype: str, msg: Any) -> tuple[str, bytes, tuple[int, int] | None]:
        """(encoding, bytes, (width, height) or None when compressed)."""
        if msgtype == COMPRESSED:
            data = bytes(msg.data)
            if data[:2] == b"\xff\xd8":
                return "jpeg", data, None
            if data[:8] == _PNG_MAGIC:
                return "png", data, None
            raise self._bad(topic, f"compressed colour format '{msg.format}' is neither JPEG nor PNG")
        enc = str(msg.encoding)
        h, w, step = int(msg.height), int(msg.width), int(msg.step)
        try:
            if enc == "rgb8":
                rows = _rows(msg.data, h, w, 3, step)
                return "raw_rgb8", rows.tobytes(), (w, h)
            if enc in ("bgr8", "8UC3"):
                px = _rows(msg.data, h, w, 3, step).reshape(h, w, 3)
                return "raw_rgb8", np.ascontiguousarray(px[..., ::-1]).tobytes(), (w, h)
            if enc in ("rgba8", "bgra8"):
                px = _rows(msg.data, h, w, 4, step).reshape(h, w, 4)
                px = px[..., :3] if enc == "rgba8" else px[..., 2::-1]
                return "raw_rgb8", np.ascontiguousarray(px).tobytes(), (w, h)
            if enc in ("mono8", "8UC1"):
                px = _rows(msg.data, h, w, 1, step)
                return "raw_rgb8", np.repeat(px[:, :, None], 3, axis=2).tobytes(), (w, h)
        except ValueError as err:
            raise self._bad(topic, f"malformed {enc} image: {err}") from None
        raise self._bad(topic, f"colour encoding '{enc}' is not supported; expected one of "
                        f"{', '.join(COLOUR_ENCODINGS)} or a JPEG/PNG CompressedImage")

    def depth(self, topic: str, msgtype: str, msg: Any) -> tuple[str, float, bytes, tuple[int, int] | None]:
        """(encoding, metres per unit, bytes, size or None)."""
        mm = self.depth_scale if self.depth_scale is not None else 1e-3
        if msgtype == COMPRESSED:
            fmt = str(msg.format)
            data = bytes(msg.data)
            if "compresseddepth" in fmt.lower():
                if "rvl" in fmt.lower():
                    raise self._bad(topic, f"compressedDepth format '{fmt}' (RVL) is not supported; "
                                    "record the raw depth or the PNG compressedDepth transport")
                start = data.find(_PNG_MAGIC, 0, 64)
                if start < 0:
                    raise self._bad(topic, f"compressedDepth message ('{fmt}') holds no PNG image")
                if fmt.split(";")[0].strip() == "32FC1":
                    return self._inverse_depth_png(topic, data, start)
                return "png16", mm, data[start:], None
            if data[:8] == _PNG_MAGIC:
                return "png16", mm, data, None
            raise self._bad(topic, f"depth encoding '{fmt}' is not a depth format; expected 16UC1, 32FC1, "
                            "mono16 or a compressedDepth PNG")
        enc = str(msg.encoding)
        h, w, step = int(msg.height), int(msg.width), int(msg.step)
        if enc not in DEPTH_ENCODINGS:
            raise self._bad(topic, f"depth encoding '{enc}' is not a depth format; expected 16UC1 (mm), "
                            "32FC1 (m) or mono16; pass --depth-topic with the depth image topic")
        big = bool(msg.is_bigendian)
        try:
            if enc == "32FC1":
                rows = _rows(msg.data, h, w, 4, step)
                px = rows.reshape(-1).view(">f4" if big else "<f4") if step == w * 4 else \
                    np.ascontiguousarray(rows).reshape(-1).view(">f4" if big else "<f4")
                return "raw_f32", 1.0, px.astype("<f4", copy=False).tobytes(), (w, h)
            rows = _rows(msg.data, h, w, 2, step)
            if big:
                return "raw_u16", mm, np.ascontiguousarray(rows).view(">u2").astype("<u2").tobytes(), (w, h)
            return "raw_u16", mm, rows.tobytes(), (w, h)
        except ValueError as err:
            raise self._bad(topic, f"malformed {enc} depth image: {err}") from None

    def _inverse_depth_png(self, topic: str, data: bytes, start: int) -> tuple[str, float, bytes, None]:
        import cv2

        # compressed_depth_image_transport stores 32FC1 as quantised inverse depth:
        # depth = depthQuantA / (v - depthQuantB), v = 0 invalid; the floats follow an int32 format field.
        quant_a, quant_b = np.frombuffer(data[4:12], dtype="<f4")
        v = cv2.imdecode(np.frombuffer(data[start:], np.uint8), cv2.IMREAD_UNCHANGED)
        if v is None:
            raise self._bad(topic, "compressedDepth PNG does not decode")
        v = v.astype(np.float32)
        with np.errstate(divide="ignore", invalid="ignore"):
            depth = np.where(v > 0, quant_a / (v - quant_b), 0.0).astype(np.float32)
        return "raw_f32", 1.0, depth.tobytes(), None

    def instance(self, topic: str, msgtype: str, msg: Any) -> tuple[str, bytes]:
        if msgtype == COMPRESSED:
            data = bytes(msg.data)
            if data[:8] == _PNG_MAGIC:
                return "png16", data
            raise self._bad(topic, f"instance image format '{msg.format}' is not PNG")
        enc = str(msg.encoding)
        h, w, step = int(msg.height), int(msg.width), int(msg.step)
        if enc not in INSTANCE_ENCODINGS:
            raise self._bad(topic, f"instance encoding '{enc}' is not supported; expected {', '.join(INSTANCE_ENCODINGS)}")
        big = bool(msg.is_bigendian)
        if enc in ("8UC1", "mono8"):
            return "raw_u16", _rows(msg.data, h, w, 1, step).astype("<u2").tobytes()
        bpp = 2 if enc in ("16UC1", "mono16") else 4
        rows = np.ascontiguousarray(_rows(msg.data, h, w, bpp, step)).reshape(-1)
        dt = {2: "u2", 4: "u4"}[bpp]
        px = rows.view((">" if big else "<") + dt).astype("<" + dt, copy=False)
        return ("raw_u16" if bpp == 2 else "raw_u32"), px.tobytes()


# -- streaming pairing -----------------------------------------------------------------------

class StreamPairer:
    """Pairs two stamp-tagged streams in bag order with the result of :func:`pair_stamps`.

    Items are held until no later message can change their fate: header stamps may run up to
    ``slack_ns`` behind the newest stamp seen on any stream. ``push`` and ``flush`` return
    ``("pair", a_item, b_item, a_stamp)`` and ``("drop_a" | "drop_b", item, None, stamp)``
    events sorted by the ``a`` stamp. A stamp more than ``slack_ns`` older than its stream's
    newest is a clock jump: everything pending is emitted and pairing restarts.
    """

    def __init__(self, tolerance_ns: int, slack_ns: int = REORDER_SLACK_NS):
        self.tol = int(tolerance_ns)
        self.slack = max(int(slack_ns), 4 * self.tol)
        self._pending: dict[str, list[tuple[int, int, Any]]] = {"a": [], "b": []}
        self._newest: dict[str, int | None] = {"a": None, "b": None}
        self._seq = 0
        self._next_settle = -(2**63)

    def push(self, stream: str, stamp_ns: int, item: Any) -> list[tuple[str, Any, Any, int]]:
        out: list[tuple[str, Any, Any, int]] = []
        newest = self._newest[stream]
        if newest is not None and stamp_ns < newest - self.slack:
            out = self.flush()
        self._seq += 1
        bisect.insort(self._pending[stream], (int(stamp_ns), self._seq, item))
        if self._newest[stream] is None or stamp_ns > self._newest[stream]:  # type: ignore[operator]
            self._newest[stream] = int(stamp_ns)
        horizon = max(v for v in self._newest.values() if v is not None) - self.slack - 2 * self.tol
        if horizon >= self._next_settle:  # settle in batches: pair_stamps runs over the whole window
            out.extend(self._settle(horizon))
            self._next_settle = horizon + self.slack // 8
        return out

    def flush(self) -> list[tuple[str, Any, Any, int]]:
        out = self._settle(None)
        self._newest = {"a": None, "b": None}
        self._next_settle = -(2**63)
        return out

    def _settle(self, horizon: int | None) -> list[tuple[str, Any, Any, int]]:
        a, b = self._pending["a"], self._pending["b"]
        oldest = min((x[0][0] for x in (a, b) if x), default=None)
        if oldest is None or (horizon is not None and oldest > horizon):
            return []
        pairs = pair_stamps(np.array([x[0] for x in a], np.int64), np.array([x[0] for x in b], np.int64), self.tol)
        b_of = dict(pairs)
        a_of = {j: i for i, j in pairs}
        events: list[tuple[int, int, tuple[str, Any, Any, int]]] = []
        done_a: set[int] = set()
        done_b: set[int] = set()
        for i, (sa, seq, item) in enumerate(a):
            if horizon is not None and sa > horizon:
                continue
            j = b_of.get(i)
            if j is None:
                events.append((sa, seq, ("drop_a", item, None, sa)))
                done_a.add(i)
            elif horizon is None or b[j][0] <= horizon + self.tol:
                events.append((sa, seq, ("pair", item, b[j][2], sa)))
                done_a.add(i)
                done_b.add(j)
        for j, (sb, seq, item) in enumerate(b):
            if j in done_b or (horizon is not None and sb > horizon) or j in a_of:
                continue
            events.append((sb, seq, ("drop_b", item, None, sb)))
            done_b.add(j)
        self._pending["a"] = [x for i, x in enumerate(a) if i not in done_a]
        self._pending["b"] = [x for j, x in enumerate(b) if j not in done_b]
        events.sort(key=lambda e: (e[0], e[1]))
        return [e[2] for e in events]


# -- the source ------------------------------------------------------------------------------

def _is_rep103_world(frame: str, camera_frame: str) -> bool:
    # REP-103: ROS body and world frames are x forward, y left, z up; only optical frames
    # (suffix ``_optical_frame``) are z forward. A ROS world frame is therefore z-up.
    return frame != camera_frame and "optical" not in frame.lower()


class _CameraInfos:
    """Intrinsics over time; a frame uses the latest CameraInfo at or before its stamp."""

    # CameraInfo bytes after the header's sequence number / CDR prefix and stamp: equal
    # tails mean equal contents, so the stream of identical messages is parsed only once.
    _TAIL = 12

    def __init__(self) -> None:
        self.stamps: list[int] = []
        self.intrinsics: list[CameraIntrinsics] = []
        self._last_tail: bytes | None = None

    def add_raw(self, raw: bytes, parse: Callable[[bytes], Any]) -> None:
        tail = bytes(raw[self._TAIL:])
        if tail == self._last_tail:
            return
        self._last_tail = tail
        msg = parse(raw)
        k = _intrinsics_from(msg)
        if k is None:
            return
        stamp = _stamp_ns(msg.header)
        i = bisect.bisect_right(self.stamps, stamp)
        if i > 0 and self.intrinsics[i - 1] == k:
            return
        self.stamps.insert(i, stamp)
        self.intrinsics.insert(i, k)

    @property
    def changes(self) -> int:
        return max(0, len({(k.fx, k.fy, k.cx, k.cy, k.width, k.height) for k in self.intrinsics}) - 1)

    def at(self, stamp_ns: int) -> CameraIntrinsics:
        k = bisect.bisect_right(self.stamps, stamp_ns) - 1
        return self.intrinsics[max(k, 0)]


def _intrinsics_from(msg: Any) -> CameraIntrinsics | None:
    def field_(name: str) -> Any:
        return getattr(msg, name.lower(), None) if hasattr(msg, name.lower()) else getattr(msg, name, None)

    K = np.asarray(field_("K"), dtype=np.float64).reshape(-1)
    P = np.asarray(field_("P"), dtype=np.float64).reshape(-1)
    D = field_("D")
    if K.size == 9 and K[0] > 0 and K[4] > 0:
        fx, fy, cx, cy = K[0], K[4], K[2], K[5]
    elif P.size == 12 and P[0] > 0 and P[5] > 0:
        fx, fy, cx, cy = P[0], P[5], P[2], P[6]
    else:
        return None
    dist = tuple(float(x) for x in (np.asarray(D, dtype=np.float64).reshape(-1) if D is not None else ()))
    if dist and not any(dist):
        dist = ()
    return CameraIntrinsics(float(fx), float(fy), float(cx), float(cy), int(msg.width), int(msg.height), dist)


class RosbagSource:
    """A ROS bag or MCAP file as a :class:`~daaam_cli.sources.base.Source`."""

    def __init__(self, path: Path, cfg: Any, format_name: str):
        self.path = Path(path)
        self.cfg = cfg
        self.stats = SourceStats()
        self._decoder = _Decoder(self.path, cfg.depth_scale)
        # The reader stays open for pass 2: opening builds the bag's typestore and compiles
        # its deserialisers, which costs as much as reading the small topics.
        bag = _Bag(self.path).__enter__()
        self._open_bag: _Bag | None = bag
        try:
            topics = _Topics(self.path, bag)
            self._select(topics)
            self.tree = read_transforms_from(bag, topics, cfg.pose_topic, self.camera_frame)
            self._infos = self._read_camera_info(bag, topics)
            self.stats.notes.extend(self.tree.notes)
            self.world_frame = self._choose_world(topics)
        except BaseException:
            self.close()
            raise
        streams = {"rgb": self.rgb.topic, "depth": self.depth.topic, "camera_info": self.info_topic}
        if self.instance is not None:
            streams["instance"] = self.instance.topic
        tf_topics = [t.topic for t in topics.of_type(TF_MESSAGE)]
        if tf_topics:
            streams["tf"] = ", ".join(sorted(tf_topics))
        pose_sources = [x for x in self.tree.chain_sources(self.world_frame, self.camera_frame)
                         if x not in tf_topics]
        if pose_sources:
            streams["pose"] = ", ".join(pose_sources)
        self.stats.notes.append(
            f"camera pose chain: {' → '.join(self.tree.chain_frames(self.world_frame, self.camera_frame))}")
        up = None
        if _is_rep103_world(self.world_frame, self.camera_frame):
            up = [0.0, 0.0, 1.0]
        else:
            self.stats.notes.append(f"world frame '{self.world_frame}' is an optical/camera frame: up unknown")
        self.info = SourceInfo(self.path, format_name, streams, self.world_frame, self.camera_frame, up)

    def close(self) -> None:
        """Close the reader kept open after pass 1 (``frames()`` closes it when done)."""
        if self._open_bag is not None:
            self._open_bag.__exit__(None, None, None)
            self._open_bag = None

    def __del__(self) -> None:
        with contextlib.suppress(Exception):
            self.close()

    # -- pass 1 -----------------------------------------------------------------------------

    def _select(self, topics: _Topics) -> None:
        cfg = self.cfg
        images = topics.of_type(*IMAGE_TYPES)
        if cfg.rgb_topic:
            self.rgb = topics.explicit(cfg.rgb_topic, "--rgb-topic", IMAGE_TYPES)
        else:
            self.rgb = topics.choose("colour", "--rgb-topic", [t for t in images if _is_colour(t)], [
                lambda t: any(w in t.topic.lower() for w in ("color", "colour", "rgb")),
                lambda t: t.msgtype == IMAGE,
            ])
        if cfg.depth_topic:
            self.depth = topics.explicit(cfg.depth_topic, "--depth-topic", IMAGE_TYPES)
        else:
            self.depth = topics.choose("depth", "--depth-topic", [
                t for t in images if _is_depth(t) and not _is_instance(t) and t.topic != self.rgb.topic], [
                lambda t: "aligned" in t.topic.lower() or (bool(t.frame_id) and t.frame_id == self.rgb.frame_id),
                lambda t: t.msgtype == IMAGE,
            ])
        if self.depth.topic == self.rgb.topic:
            raise InputError(f"'{self.path}': colour and depth are the same topic '{self.rgb.topic}'")
        self.instance: TopicInfo | None = None
        if cfg.instance_topic:
            self.instance = topics.explicit(cfg.instance_topic, "--set ingest.instance_topic=", IMAGE_TYPES)
        else:
            found = [t for t in images if _is_instance(t) and t.topic not in (self.rgb.topic, self.depth.topic)]
            if len(found) == 1:
                self.instance = found[0]
            elif len(found) > 1:
                self.stats.notes.append("several instance topics (" + ", ".join(t.topic for t in found)
                                        + "); none used, set ingest.instance_topic")
        if self.depth.msgtype == IMAGE and self.depth.encoding and self.depth.encoding not in DEPTH_ENCODINGS:
            raise InputError(f"'{self.path}': depth topic '{self.depth.topic}' has encoding '{self.depth.encoding}', "
                             "expected 16UC1 (mm), 32FC1 (m) or mono16; pass --depth-topic with the depth image topic")
        if self.depth.frame_id and self.rgb.frame_id and self.depth.frame_id != self.rgb.frame_id:
            self.stats.notes.append(f"depth images are in frame '{self.depth.frame_id}', colour in "
                                    f"'{self.rgb.frame_id}': assumed registered to the colour camera")
        cam = cfg.camera_frame or self.rgb.frame_id
        if not cam:
            raise InputError(f"'{self.path}': the colour images on '{self.rgb.topic}' carry no frame_id; "
                             "pass --camera-frame FRAME")
        self.camera_frame = normalize_frame(cam)
        infos = topics.of_type(CAMERA_INFO)
        if cfg.camera_info_topic:
            self.info_topic = topics.explicit(cfg.camera_info_topic, "--camera-info-topic", (CAMERA_INFO,)).topic
        elif not infos:
            raise InputError(f"'{self.path}' has no sensor_msgs/CameraInfo topic, so the intrinsics are unknown; "
                             f"topics: {topics.available()}")
        else:
            ns = _namespace(self.rgb.topic)
            same = [t for t in infos if _namespace(t.topic) == ns]
            if len(same) == 1 or len(infos) == 1:
                self.info_topic = (same or infos)[0].topic
            else:
                def common(t: TopicInfo) -> int:
                    n = 0
                    for a, b in zip(ns.split("/"), _namespace(t.topic).split("/"), strict=False):
                        if a != b:
                            break
                        n += 1
                    return n

                best = max(common(t) for t in infos)
                top = [t for t in infos if common(t) == best]
                if len(top) != 1:
                    raise InputError(f"'{self.path}': cannot tell which CameraInfo belongs to '{self.rgb.topic}': "
                                     f"{', '.join(t.topic for t in top)}; pass --camera-info-topic TOPIC")
                self.info_topic = top[0].topic

    def _read_camera_info(self, bag: _Bag, topics: _Topics) -> _CameraInfos:
        """The first CameraInfo with a valid K or P; the rest stream with the images in pass 2."""
        infos = _CameraInfos()
        for conn, _, raw in bag.messages(topics.by_name[self.info_topic].connections):
            infos.add_raw(raw, lambda r, c=conn: bag.deserialize(r, c))
            if infos.intrinsics:
                return infos
        raise InputError(f"'{self.path}': CameraInfo topic '{self.info_topic}' has no message with a valid K "
                         "or P matrix")

    def _choose_world(self, topics: _Topics) -> str:
        tree, cam = self.tree, self.camera_frame
        if cam not in tree:
            poses = topics.of_type(*POSE_TYPES)
            hint = (f"; pose topics: {', '.join(t.label for t in poses)} (pass --pose-topic)" if poses else "")
            raise InputError(
                f"'{self.path}': no pose source for the camera frame '{cam}': tf frames found: "
                f"{', '.join(tree.frames) or 'none'}{hint}; pass --camera-frame FRAME if the camera is one of them")
        if self.cfg.world_frame:
            world = normalize_frame(self.cfg.world_frame)
            if world not in tree:
                raise InputError(f"'{self.path}': world frame '{world}' is not in the transform tree; frames: "
                                 f"{', '.join(tree.frames)}")
            if not tree.can_transform(world, cam):
                raise InputError(f"'{self.path}': no transform chain between world frame '{world}' and camera frame "
                                 f"'{cam}'; tree: {tree.describe()}")
            return world
        world = tree.root_of(cam)
        if world == cam:
            raise InputError(f"'{self.path}': camera frame '{cam}' is the root of its transform tree, so it has no "
                             f"pose; tree: {tree.describe()}; pass --world-frame or --pose-topic")
        if tree.is_static_chain(world, cam):
            self.stats.notes.append(f"the chain {world} → {cam} is static: every frame has the same pose")
        return world

    # -- pass 2 -----------------------------------------------------------------------------

    def frames(self) -> Iterator[EncodedFrame]:
        # Reading and parsing (Python) run in a thread while the consumer compresses and
        # writes the previous row group (pyarrow, GIL released); reading a whole row group
        # ahead lets the two overlap fully.
        depth = max(PREFETCH_FRAMES, int(getattr(self.cfg, "row_group_frames", 0) or 0))
        return _prefetched(self._frames, depth)

    def _frames(self) -> Iterator[EncodedFrame]:
        cfg = self.cfg
        tol_pose = int(round(cfg.pose_tolerance_s * _NS))
        tol_sync = int(round(cfg.sync_tolerance_s * _NS))
        pairer = StreamPairer(tol_sync)
        self._instances = _NearestBuffer(tol_sync) if self.instance is not None else None
        self._first_size: tuple[int, int] | None = None
        self._unpaired_depth = 0
        self.stats = SourceStats(notes=list(self.stats.notes))
        role = {self.rgb.topic: "a", self.depth.topic: "b"}
        wanted = set(role) | {self.info_topic} | ({self.instance.topic} if self.instance is not None else set())
        bag, self._open_bag = (self._open_bag or _Bag(self.path).__enter__()), None
        with bag:
            conns = [c for c in bag.connections if c.topic in wanted]
            for conn, _, raw in bag.messages(conns):
                if conn.topic == self.info_topic:
                    self._infos.add_raw(raw, lambda r, c=conn: bag.deserialize(r, c))
                    continue
                msgtype = _norm_type(conn.msgtype)
                msg = parse_image_message(raw, msgtype, bag.is_ros1) or bag.deserialize(raw, conn)
                stamp = _stamp_ns(msg.header)
                if self._instances is not None and conn.topic not in role:
                    self._instances.add(stamp, self._decoder.instance(conn.topic, msgtype, msg))
                    continue
                if role[conn.topic] == "a":
                    item: Any = (stamp, self._decoder.colour(conn.topic, msgtype, msg))
                    self.stats.candidate_frames += 1
                else:
                    item = (stamp, self._decoder.depth(conn.topic, msgtype, msg))
                yield from self._emit(pairer.push(role[conn.topic], stamp, item), tol_pose)
            yield from self._emit(pairer.flush(), tol_pose)
        if self._infos.changes:
            self.stats.notes.append(f"camera info changes {self._infos.changes} times; each frame uses the latest")
        if self._unpaired_depth:
            self.stats.notes.append(f"{self._unpaired_depth} depth images had no colour image within "
                                    f"{cfg.sync_tolerance_s} s")

    def _emit(self, events: list[tuple[str, Any, Any, int]], tol_pose: int) -> Iterator[EncodedFrame]:
        for kind, a, b, _ in events:
            if kind == "drop_a":
                self.stats.dropped_no_pair += 1
                continue
            if kind == "drop_b":
                self._unpaired_depth += 1
                continue
            (rgb_stamp, (rgb_enc, rgb_bytes, rgb_size)), (depth_stamp, (d_enc, d_unit, d_bytes, d_size)) = a, b
            T = self.tree.lookup(self.world_frame, self.camera_frame, rgb_stamp, tol_pose)
            if T is None:
                self.stats.dropped_no_pose += 1
                continue
            if self._first_size is None:
                self._first_size = self._check_sizes(rgb_enc, rgb_bytes, rgb_size, d_enc, d_bytes, d_size)
            intr = self._infos.at(rgb_stamp)
            if intr.width == 0 or intr.height == 0:
                w, h = self._first_size
                intr = CameraIntrinsics(intr.fx, intr.fy, intr.cx, intr.cy, w, h, intr.distortion)
            elif (intr.width, intr.height) != self._first_size:
                w, h = self._first_size
                raise InputError(
                    f"'{self.path}': camera info '{self.info_topic}' is for {intr.width}×{intr.height} images but "
                    f"the colour images are {w}×{h}; pass --camera-info-topic with the matching one")
            inst_enc = inst_bytes = None
            if self._instances is not None:
                found = self._instances.take(rgb_stamp)
                if found is not None:
                    inst_enc, inst_bytes = found
            yield EncodedFrame(
                stamp_ns=rgb_stamp, T_world_cam=T, intrinsics=intr,
                rgb_encoding=rgb_enc, rgb_bytes=rgb_bytes,
                depth_encoding=d_enc, depth_unit_m=d_unit, depth_bytes=d_bytes,
                rgb_stamp_ns=rgb_stamp, depth_stamp_ns=depth_stamp,
                instance_encoding=inst_enc, instance_bytes=inst_bytes,
            )

    def _check_sizes(self, rgb_enc: str, rgb_bytes: bytes, rgb_size: tuple[int, int] | None,
                     d_enc: str, d_bytes: bytes, d_size: tuple[int, int] | None) -> tuple[int, int]:
        """First frame: colour and depth must have the same size; returns it (width, height)."""
        import cv2

        if rgb_size is None:
            img = cv2.imdecode(np.frombuffer(rgb_bytes, np.uint8), cv2.IMREAD_UNCHANGED)
            if img is None:
                raise InputError(f"'{self.path}': topic '{self.rgb.topic}': the first {rgb_enc} image does not decode")
            rgb_size = (img.shape[1], img.shape[0])
        if d_size is None:
            img = cv2.imdecode(np.frombuffer(d_bytes, np.uint8), cv2.IMREAD_UNCHANGED)
            if img is None or (d_enc == "png16" and img.dtype != np.uint16):
                raise InputError(f"'{self.path}': topic '{self.depth.topic}': the first depth image is not a "
                                 "16-bit PNG")
            d_size = (img.shape[1], img.shape[0])
        if rgb_size != d_size:
            raise InputError(
                f"'{self.path}': colour images on '{self.rgb.topic}' are {rgb_size[0]}×{rgb_size[1]} but depth "
                f"images on '{self.depth.topic}' are {d_size[0]}×{d_size[1]}; use a depth topic registered to "
                "the colour camera (e.g. aligned_depth_to_color) with --depth-topic")
        return rgb_size


class _Raised:
    def __init__(self, err: BaseException):
        self.err = err


_DONE = object()


def _prefetched(make: Callable[[], Iterator[Any]], depth: int) -> Iterator[Any]:
    """Run the generator ``make()`` in a thread, ``depth`` items ahead of the consumer.

    Exceptions are re-raised in the consumer; closing the consumer stops the thread.
    """
    q: queue.Queue[Any] = queue.Queue(maxsize=depth)
    stop = threading.Event()

    def put(item: Any) -> bool:
        while not stop.is_set():
            try:
                q.put(item, timeout=0.05)
                return True
            except queue.Full:
                continue
        return False

    def run() -> None:
        gen = make()
        try:
            for item in gen:
                if not put(item):
                    return
            put(_DONE)
        except BaseException as err:  # handed to the consumer, raised there
            put(_Raised(err))
        finally:
            gen.close()

    worker = threading.Thread(target=run, name="daaam-bag-reader", daemon=True)
    worker.start()
    try:
        while True:
            item = q.get()
            if item is _DONE:
                return
            if isinstance(item, _Raised):
                raise item.err
            yield item
    finally:
        stop.set()
        worker.join()


class _NearestBuffer:
    """Instance images by stamp; a frame takes the nearest one within tolerance."""

    def __init__(self, tolerance_ns: int):
        self.tol = tolerance_ns
        self.stamps: list[int] = []
        self.items: list[Any] = []

    def add(self, stamp_ns: int, item: Any) -> None:
        k = bisect.bisect_right(self.stamps, stamp_ns)
        self.stamps.insert(k, stamp_ns)
        self.items.insert(k, item)

    def take(self, stamp_ns: int) -> Any | None:
        k = bisect.bisect_left(self.stamps, stamp_ns)
        best = None
        for c in (k - 1, k):
            if 0 <= c < len(self.stamps) and abs(self.stamps[c] - stamp_ns) <= self.tol:
                if best is None or abs(self.stamps[c] - stamp_ns) < abs(self.stamps[best] - stamp_ns):
                    best = c
        # Older entries can no longer match a later frame: drop them to bound memory.
        cut = bisect.bisect_left(self.stamps, stamp_ns - REORDER_SLACK_NS)
        item = self.items[best] if best is not None else None
        if cut:
            del self.stamps[:cut]
            del self.items[:cut]
        return item


# -- transforms ------------------------------------------------------------------------------

class _EdgeSamples:
    """Transform samples collected per edge, converted to matrices in one batch.

    Edges are added to the tree in the order they were first seen, so the first source of
    a frame's parent keeps it (see :class:`TfTree`).
    """

    def __init__(self) -> None:
        # (parent, child, source, static) → rows of (stamp_ns, x, y, z, qw, qx, qy, qz)
        self.rows: dict[tuple[str, str, str, bool], list[tuple[float, ...]]] = {}

    def add(self, parent: str, child: str, source: str, static: bool, stamp_ns: int,
            translation: Any, rotation: Any) -> None:
        if not parent or not child:
            return
        self.rows.setdefault((parent, child, source, static), []).append(
            (stamp_ns, translation.x, translation.y, translation.z, rotation.w, rotation.x, rotation.y, rotation.z))

    def into(self, tree: TfTree) -> None:
        for (parent, child, source, static), rows in self.rows.items():
            stamps = np.array([r[0] for r in rows], dtype=np.int64)
            vals = np.array([r[1:] for r in rows], dtype=np.float64)
            q = vals[:, 3:]
            ok = np.all(np.isfinite(vals), axis=1) & (np.linalg.norm(q, axis=1) > 1e-9)
            if not ok.any():
                tree.notes.append(f"{source}: edge {parent} → {child} has no valid quaternion; ignored")
                continue
            T = np.zeros((int(ok.sum()), 4, 4))
            T[:, :3, :3] = quat_wxyz_to_matrix(q[ok])
            T[:, :3, 3] = vals[ok, :3]
            T[:, 3, 3] = 1.0
            if static:
                tree.add_static(parent, child, T[-1], source=source)  # the latest message wins, as in tf2
            else:
                tree.add_samples(parent, child, stamps[ok], T, source=source)
        self.rows.clear()


def read_transforms_from(bag: _Bag, topics: _Topics, pose_topic: str | None, camera_frame: str | None,
                         auto_pose: bool = True) -> TfTree:
    """Build the transform tree from tf topics and pose topics (pass 1).

    Priority when two sources give the same frame a parent: the explicit ``pose_topic``,
    then ``/tf_static``, then ``/tf``, then other Odometry / TransformStamped topics (added
    only when ``auto_pose``; an Odometry that repeats a /tf edge is ignored). A PoseStamped
    topic has no child frame: its child is ``camera_frame``; without ``pose_topic`` such a
    topic is used only when it is the only one and the camera frame has no pose otherwise.
    """
    tree = TfTree()
    samples = _EdgeSamples()
    if pose_topic:
        _read_pose_topic(bag, samples, topics.explicit(pose_topic, "--pose-topic", POSE_TYPES), camera_frame)
    tf_topics = sorted(topics.of_type(TF_MESSAGE), key=lambda t: ("static" not in t.topic, t.topic))
    for t in tf_topics:
        static = t.topic.rstrip("/").endswith("tf_static")
        for conn, _, raw in bag.messages(t.connections):
            for tfm in bag.deserialize(raw, conn).transforms:
                samples.add(str(tfm.header.frame_id), str(tfm.child_frame_id), t.topic, static,
                            _stamp_ns(tfm.header), tfm.transform.translation, tfm.transform.rotation)
    samples.into(tree)
    if auto_pose and not pose_topic:
        others = [t for t in topics.of_type(*POSE_TYPES) if t.count]
        for t in others:
            if t.msgtype in (ODOMETRY, TRANSFORM_STAMPED):
                _read_pose_topic(bag, samples, t, camera_frame)
        samples.into(tree)
        no_child = [t for t in others if t.msgtype not in (ODOMETRY, TRANSFORM_STAMPED)]
        if camera_frame and len(no_child) == 1 and not _connected(tree, camera_frame):
            _read_pose_topic(bag, samples, no_child[0], camera_frame)
            samples.into(tree)
            tree.notes.append(f"camera poses from '{no_child[0].topic}' ({no_child[0].msgtype}), the only pose topic")
    return tree


def _connected(tree: TfTree, frame: str) -> bool:
    return frame in tree and tree.root_of(frame) != normalize_frame(frame)


def _read_pose_topic(bag: _Bag, samples: _EdgeSamples, t: TopicInfo, camera_frame: str | None) -> None:
    for conn, _, raw in bag.messages(t.connections):
        msg = bag.deserialize(raw, conn)
        parent = str(msg.header.frame_id)
        if t.msgtype == TRANSFORM_STAMPED:
            child, translation, rotation = str(msg.child_frame_id), msg.transform.translation, msg.transform.rotation
        else:
            pose = msg.pose.pose if t.msgtype in (ODOMETRY, POSE_COV_STAMPED) else msg.pose
            child = str(getattr(msg, "child_frame_id", "") or "") or (camera_frame or "")
            translation, rotation = pose.position, pose.orientation
        samples.add(parent, child, t.topic, False, _stamp_ns(msg.header), translation, rotation)


def read_transforms(path: Path, pose_topic: str | None = None, camera_frame: str | None = None,
                    auto_pose: bool = True) -> TfTree:
    """The transform tree of a recording (tf, tf_static and pose topics), without images."""
    path = Path(path)
    if not path.exists():
        raise InputError(f"input '{path}' does not exist")
    with _Bag(path) as bag:
        topics = _Topics(path, bag)
        return read_transforms_from(bag, topics, pose_topic, camera_frame, auto_pose)


# -- factories (registered in sources/base.py) -----------------------------------------------

def open_rosbag(path: Path, cfg: Any) -> RosbagSource:
    """ROS 1 ``.bag``, or a ROS 2 bag (folder with ``metadata.yaml``, ``.db3`` or ``.mcap`` file)."""
    return RosbagSource(_check_path(Path(path)), cfg, "rosbag")


def open_mcap(path: Path, cfg: Any) -> RosbagSource:
    """A plain MCAP file with ROS 2 messages."""
    return RosbagSource(_check_path(Path(path)), cfg, "mcap")


def _check_path(path: Path) -> Path:
    if not path.exists():
        raise InputError(f"input '{path}' does not exist")
    if path.is_dir() and not (path / "metadata.yaml").is_file():
        raise InputError(f"'{path}' is a folder without metadata.yaml, so not a ROS 2 bag")
    if path.is_file() and path.suffix.lower() not in (".bag", ".db3", ".mcap"):
        raise InputError(f"'{path}': unknown bag file type '{path.suffix}'; expected .bag, .db3 or .mcap")
    return path
