"""ROS message types and decoding: message type names, the supported image encodings, header
stamps, zero-copy parsing of ``Image`` / ``CompressedImage`` messages (:func:`parse_image_message`),
the conversion of colour, depth and instance images into the stored encodings (:class:`_Decoder`)
and the camera intrinsics read from ``CameraInfo`` messages over time (:class:`_CameraInfos`).
"""

from __future__ import annotations

import bisect
import struct
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from daaam_cli.core.types import CameraIntrinsics
from daaam_cli.errors import InputError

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

_NS = 1_000_000_000


def _norm_type(msgtype: str) -> str:
    """``sensor_msgs/Image`` → ``sensor_msgs/msg/Image``."""
    parts = msgtype.split("/")
    return f"{parts[0]}/msg/{parts[-1]}" if len(parts) == 2 else msgtype


def _stamp_ns(header: Any) -> int:
    return int(header.stamp.sec) * _NS + int(header.stamp.nanosec)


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


# -- camera info -----------------------------------------------------------------------------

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
