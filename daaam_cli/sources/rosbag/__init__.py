"""ROS 1 bags, ROS 2 bags (folder, ``.db3``, ``.mcap``) and plain MCAP files, read through rosbags.

Two passes keep memory bounded:

1. the small topics: ``/tf``, ``/tf_static`` and pose topics (``nav_msgs/Odometry``,
   ``geometry_msgs/PoseStamped`` / ``PoseWithCovarianceStamped`` / ``TransformStamped``) are
   read whole into a :class:`~daaam_cli.sources.tf_tree.TfTree`; the first message of each
   image topic (encoding, frame) and of the CameraInfo topic is peeked at;
2. :meth:`~daaam_cli.sources.rosbag.reader.RosbagSource.frames` streams the image and CameraInfo
   messages once, in a reader thread, pairs colour with depth by header stamp
   (:class:`~daaam_cli.sources.rosbag.pairing.StreamPairer`, the streaming form of
   :func:`~daaam_cli.sources.sync.pair_stamps`) and looks the camera pose up in the tree.
   Image messages are parsed without copying their pixels
   (:func:`~daaam_cli.sources.rosbag.messages.parse_image_message`, rosbags' deserialiser as the
   fallback).

Images stay encoded as they came: raw ``Image`` data as ``raw_rgb8`` / ``raw_u16`` /
``raw_f32`` (BGR and mono converted to RGB, row padding removed), ``CompressedImage`` bytes as
``jpeg`` / ``png`` / ``png16``.

Stamps: header stamps, never receive times. Messages arrive in receive order, so the pairer
holds a short window (:data:`~daaam_cli.sources.rosbag.pairing.REORDER_SLACK_NS`) and emits
frames sorted by stamp. A header stamp that jumps back by more than that window is a broken
clock: the pairer restarts and the frames come out in bag order, so the stage's stamp check
refuses the recording.

The modules: :mod:`~daaam_cli.sources.rosbag.bag` (opening a recording, one error boundary),
:mod:`~daaam_cli.sources.rosbag.messages` (message types and decoding),
:mod:`~daaam_cli.sources.rosbag.topics` (topic discovery and choice),
:mod:`~daaam_cli.sources.rosbag.pairing` (streaming pairing),
:mod:`~daaam_cli.sources.rosbag.transforms` (the transform tree, pass 1) and
:mod:`~daaam_cli.sources.rosbag.reader` (the source and its factories). This package re-exports
their public names.
"""

from daaam_cli.sources.rosbag.messages import (
    CAMERA_INFO,
    COLOUR_ENCODINGS,
    COMPRESSED,
    DEPTH_ENCODINGS,
    IMAGE,
    IMAGE_TYPES,
    INSTANCE_ENCODINGS,
    INSTANCE_WORDS,
    ODOMETRY,
    POSE_COV_STAMPED,
    POSE_STAMPED,
    POSE_TYPES,
    TF_MESSAGE,
    TRANSFORM_STAMPED,
    parse_image_message,
)
from daaam_cli.sources.rosbag.pairing import REORDER_SLACK_NS, StreamPairer
from daaam_cli.sources.rosbag.reader import PREFETCH_FRAMES, RosbagSource, open_mcap, open_rosbag
from daaam_cli.sources.rosbag.topics import TopicInfo
from daaam_cli.sources.rosbag.transforms import read_transforms, read_transforms_from

__all__ = [
    "CAMERA_INFO",
    "COLOUR_ENCODINGS",
    "COMPRESSED",
    "DEPTH_ENCODINGS",
    "IMAGE",
    "IMAGE_TYPES",
    "INSTANCE_ENCODINGS",
    "INSTANCE_WORDS",
    "ODOMETRY",
    "POSE_COV_STAMPED",
    "POSE_STAMPED",
    "POSE_TYPES",
    "PREFETCH_FRAMES",
    "REORDER_SLACK_NS",
    "RosbagSource",
    "StreamPairer",
    "TF_MESSAGE",
    "TRANSFORM_STAMPED",
    "TopicInfo",
    "open_mcap",
    "open_rosbag",
    "parse_image_message",
    "read_transforms",
    "read_transforms_from",
]
