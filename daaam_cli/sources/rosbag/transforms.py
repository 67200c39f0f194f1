"""Pass 1 of a recording: the transform tree built from ``/tf``, ``/tf_static`` and pose topics
(``Odometry``, ``PoseStamped``, ``PoseWithCovarianceStamped``, ``TransformStamped``) into a
:class:`~daaam_cli.sources.tf_tree.TfTree` (:func:`read_transforms_from`, :func:`read_transforms`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from daaam_cli.core.geometry import quat_wxyz_to_matrix
from daaam_cli.errors import InputError
from daaam_cli.sources.rosbag.bag import _Bag
from daaam_cli.sources.rosbag.messages import (
    ODOMETRY,
    POSE_COV_STAMPED,
    POSE_TYPES,
    TF_MESSAGE,
    TRANSFORM_STAMPED,
    _stamp_ns,
)
from daaam_cli.sources.rosbag.topics import TopicInfo, _Topics
from daaam_cli.sources.tf_tree import TfTree, normalize_frame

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
