"""Gravity from an IMU topic (``sensor_msgs/Imu``): the mean linear acceleration over the first
second of the recording, while the camera is assumed still, rotated into the camera frame by the
tree's transform from the IMU's frame. Used to level estimated poses.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from daaam_cli.sources.rosbag.bag import _Bag
from daaam_cli.sources.rosbag.topics import _Topics
from daaam_cli.sources.tf_tree import TfTree, normalize_frame

IMU = "sensor_msgs/msg/Imu"
_WINDOW_NS = 1_000_000_000
_G = 9.80665


def imu_gravity(bag: _Bag, topics: _Topics, camera_frame: str, tree: TfTree,
                notes: list[str]) -> tuple[list[float], str] | None:
    """(gravity in the camera frame, m/s², the topic) or None when no usable IMU is found."""
    imus = topics.of_type(IMU)
    if not imus:
        return None
    topic = max(imus, key=lambda t: t.count)
    acc: list[tuple[float, float, float]] = []
    frame = ""
    first: int | None = None
    for conn, stamp_ns, raw in bag.messages(topic.connections):
        msg = bag.deserialize(raw, conn)
        first = stamp_ns if first is None else first
        if stamp_ns - first > _WINDOW_NS:
            break
        a = msg.linear_acceleration
        acc.append((a.x, a.y, a.z))
        frame = normalize_frame(str(msg.header.frame_id))
    if not acc:
        return None
    mean = np.mean(np.asarray(acc, dtype=np.float64), axis=0)
    if not np.all(np.isfinite(mean)) or not 0.5 * _G < np.linalg.norm(mean) < 1.5 * _G:
        notes.append(f"{topic.topic}: the mean acceleration over the first second ({np.linalg.norm(mean):.1f} m/s²) "
                     "is not gravity; not used")
        return None
    R = _rotation(tree, camera_frame, frame)
    if R is None:
        notes.append(f"{topic.topic}: no transform from its frame '{frame}' to the camera frame '{camera_frame}'; "
                     "gravity not used")
        return None
    # An accelerometer at rest reads the reaction to gravity (up); gravity points the other way.
    return (-(R @ mean)).tolist(), topic.topic


def _rotation(tree: TfTree, camera_frame: str, imu_frame: str) -> Any:
    if imu_frame == camera_frame:
        return np.eye(3)
    if imu_frame not in tree or camera_frame not in tree or not tree.can_transform(camera_frame, imu_frame):
        return None
    T = tree.lookup(camera_frame, imu_frame, 0, 1 << 62)
    return None if T is None else T[:3, :3]
