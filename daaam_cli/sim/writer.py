"""The simulator's ROS 2 recording: one MCAP file (``ros2`` profile, CDR, ``ros2msg`` schemas).

Written with the ``mcap`` library; messages are rosbags' ROS 2 Humble types, serialised to CDR
by rosbags, and each schema is the full ``.msg`` text with its dependencies (as
``ros2 bag record`` stores it). Channels carry ``offered_qos_profiles`` like rosbag2 writes
them, with ``/tf_static`` transient-local, so a replay latches the static transforms.

Nothing here reads the clock: log and publish times are the message stamps, so the same
inputs give the same bytes.
"""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Any

import numpy as np

from daaam_cli.core.geometry import matrix_to_quat_wxyz
from daaam_cli.core.types import CameraIntrinsics
from daaam_cli.sim.names import (
    BASE_FRAME,
    OPTICAL_FRAME,
    TOPIC_COLOR,
    TOPIC_DEPTH,
    TOPIC_INFO,
    TOPIC_INSTANCE,
    TOPIC_TF,
    TOPIC_TF_STATIC,
    WORLD_FRAME,
)

_QOS = """- history: 3
  depth: {depth}
  reliability: 1
  durability: {durability}
  deadline:
    sec: 9223372036
    nsec: 854775807
  lifespan:
    sec: 9223372036
    nsec: 854775807
  liveliness: 1
  liveliness_lease_duration:
    sec: 9223372036
    nsec: 854775807
  avoid_ros_namespace_conventions: false
"""
QOS_VOLATILE = _QOS.format(depth=0, durability=2)
QOS_TRANSIENT_LOCAL = _QOS.format(depth=1, durability=1)


def _typestore() -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


class RecordingWriter:
    """Write frames to ``path`` atomically (a temporary sibling renamed on :meth:`close`).

    Use as a context manager; on an exception the partial file is removed.
    """

    def __init__(self, path: Path, intrinsics: CameraIntrinsics, compression: str = "zstd",
                 with_instance: bool = True, metadata: dict[str, str] | None = None, library: str = "daaam-sim"):
        from mcap.writer import CompressionType, Writer

        self.path = Path(path)
        self.intr = intrinsics
        self.with_instance = with_instance
        self._stack = contextlib.ExitStack()
        from daaam_cli.artifacts.atomic import atomic_path

        self._tmp = self._stack.enter_context(atomic_path(self.path))
        self._fh = self._stack.enter_context(open(self._tmp, "wb"))
        comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}[compression]
        self._mcap = Writer(self._fh, chunk_size=4 * 1024 * 1024, compression=comp)
        self._mcap.start(profile="ros2", library=library)
        self._ts = _typestore()
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._seq: dict[str, int] = {}
        self._add_channel(TOPIC_TF_STATIC, "tf2_msgs/msg/TFMessage", QOS_TRANSIENT_LOCAL)
        self._add_channel(TOPIC_TF, "tf2_msgs/msg/TFMessage", QOS_VOLATILE)
        self._add_channel(TOPIC_INFO, "sensor_msgs/msg/CameraInfo", QOS_VOLATILE)
        self._add_channel(TOPIC_COLOR, "sensor_msgs/msg/Image", QOS_VOLATILE)
        self._add_channel(TOPIC_DEPTH, "sensor_msgs/msg/Image", QOS_VOLATILE)
        if with_instance:
            self._add_channel(TOPIC_INSTANCE, "sensor_msgs/msg/Image", QOS_VOLATILE)
        if metadata:
            self._mcap.add_metadata("daaam.sim", {str(k): str(v) for k, v in metadata.items()})
        t = self._ts.types
        self._Image, self._Header, self._Time = t["sensor_msgs/msg/Image"], t["std_msgs/msg/Header"], t["builtin_interfaces/msg/Time"]
        self._CameraInfo, self._ROI = t["sensor_msgs/msg/CameraInfo"], t["sensor_msgs/msg/RegionOfInterest"]
        self._TFMessage, self._TransformStamped = t["tf2_msgs/msg/TFMessage"], t["geometry_msgs/msg/TransformStamped"]
        self._Transform, self._Vector3, self._Quaternion = (t["geometry_msgs/msg/Transform"], t["geometry_msgs/msg/Vector3"],
                                                            t["geometry_msgs/msg/Quaternion"])

    # -- records ---------------------------------------------------------------------------

    def _add_channel(self, topic: str, msgtype: str, qos: str) -> None:
        if msgtype not in self._schemas:
            text, _ = self._ts.generate_msgdef(msgtype, ros_version=2)
            self._schemas[msgtype] = self._mcap.register_schema(msgtype, "ros2msg", text.encode())
        self._channels[topic] = self._mcap.register_channel(
            topic=topic, message_encoding="cdr", schema_id=self._schemas[msgtype],
            metadata={"offered_qos_profiles": qos})
        self._seq[topic] = 0

    def _write(self, topic: str, msg: Any, msgtype: str, stamp_ns: int) -> None:
        data = self._ts.serialize_cdr(msg, msgtype)
        self._mcap.add_message(channel_id=self._channels[topic], log_time=stamp_ns, publish_time=stamp_ns,
                               sequence=self._seq[topic], data=bytes(data))
        self._seq[topic] += 1

    def _header(self, stamp_ns: int, frame_id: str) -> Any:
        return self._Header(stamp=self._Time(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000),
                            frame_id=frame_id)

    def _transform(self, stamp_ns: int, parent: str, child: str, T_parent_child: np.ndarray) -> Any:
        q = matrix_to_quat_wxyz(np.asarray(T_parent_child)[:3, :3])
        p = np.asarray(T_parent_child)[:3, 3]
        return self._TransformStamped(
            header=self._header(stamp_ns, parent), child_frame_id=child,
            transform=self._Transform(translation=self._Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                                      rotation=self._Quaternion(x=float(q[1]), y=float(q[2]), z=float(q[3]),
                                                                w=float(q[0]))))

    def _image(self, stamp_ns: int, array: np.ndarray, encoding: str) -> Any:
        a = np.ascontiguousarray(array)
        h, w = a.shape[:2]
        data = a.view(np.uint8).reshape(-1)
        return self._Image(header=self._header(stamp_ns, OPTICAL_FRAME), height=h, width=w, encoding=encoding,
                           is_bigendian=0, step=int(a.strides[0]), data=data)

    def camera_info(self, stamp_ns: int) -> Any:
        i = self.intr
        k = np.array([i.fx, 0.0, i.cx, 0.0, i.fy, i.cy, 0.0, 0.0, 1.0])
        p = np.array([i.fx, 0.0, i.cx, 0.0, 0.0, i.fy, i.cy, 0.0, 0.0, 0.0, 1.0, 0.0])
        return self._CameraInfo(header=self._header(stamp_ns, OPTICAL_FRAME), height=i.height, width=i.width,
                                distortion_model="plumb_bob", d=np.zeros(5), k=k, r=np.eye(3).reshape(-1), p=p,
                                binning_x=0, binning_y=0,
                                roi=self._ROI(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False))

    # -- public ----------------------------------------------------------------------------

    def write_static_transforms(self, stamp_ns: int, transforms: list[tuple[str, str, np.ndarray]]) -> None:
        """One ``/tf_static`` message with (parent, child, T_parent_child) transforms."""
        msg = self._TFMessage(transforms=[self._transform(stamp_ns, p, c, T) for p, c, T in transforms])
        self._write(TOPIC_TF_STATIC, msg, "tf2_msgs/msg/TFMessage", stamp_ns)

    def write_frame(self, stamp_ns: int, T_world_base: np.ndarray, rgb8: np.ndarray, depth_mm: np.ndarray,
                    instance: np.ndarray | None = None) -> None:
        """``/tf`` world→base_link, camera info, colour (rgb8), depth (16UC1 mm), instance ids (16UC1)."""
        tf = self._TFMessage(transforms=[self._transform(stamp_ns, WORLD_FRAME, BASE_FRAME, T_world_base)])
        self._write(TOPIC_TF, tf, "tf2_msgs/msg/TFMessage", stamp_ns)
        self._write(TOPIC_INFO, self.camera_info(stamp_ns), "sensor_msgs/msg/CameraInfo", stamp_ns)
        self._write(TOPIC_COLOR, self._image(stamp_ns, rgb8.astype(np.uint8), "rgb8"), "sensor_msgs/msg/Image", stamp_ns)
        self._write(TOPIC_DEPTH, self._image(stamp_ns, depth_mm.astype("<u2"), "16UC1"), "sensor_msgs/msg/Image",
                    stamp_ns)
        if self.with_instance:
            ids = instance if instance is not None else np.zeros(depth_mm.shape, np.uint16)
            self._write(TOPIC_INSTANCE, self._image(stamp_ns, ids.astype("<u2"), "16UC1"), "sensor_msgs/msg/Image",
                        stamp_ns)

    def close(self) -> None:
        self._mcap.finish()
        self._stack.close()

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is None:
            self.close()
        else:
            self._stack.__exit__(exc_type, exc, tb)
