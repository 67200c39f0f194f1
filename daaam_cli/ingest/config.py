"""Configuration of the ingest stage."""

from __future__ import annotations

from dataclasses import dataclass, field

from daaam_cli.core.config_fields import doc
from daaam_cli.ingest.poses.config import PoseEstimateConfig

POSE_MODES = ("auto", "given", "estimate")


@dataclass
class IngestConfig:
    """How a recording is read into synchronised RGB-D frames."""

    format: str = field(default="auto", metadata=doc(
        "Source format: auto, rosbag (ROS 1 .bag / ROS 2 bag folder or .db3/.mcap), mcap, "
        "tum, 7scenes, replica, icl, colmap."))
    rgb_topic: str | None = field(default=None, metadata=doc("Colour image topic (auto-detected when unambiguous)."))
    depth_topic: str | None = field(default=None, metadata=doc("Depth image topic (auto-detected when unambiguous)."))
    camera_info_topic: str | None = field(default=None, metadata=doc("sensor_msgs/CameraInfo topic."))
    instance_topic: str | None = field(default=None, metadata=doc(
        "Ground-truth instance-id image topic (16UC1/32SC1), e.g. from `daaam sim`; auto-detected by name."))
    pose_topic: str | None = field(default=None, metadata=doc(
        "nav_msgs/Odometry or geometry_msgs/PoseStamped topic added to the transform tree."))
    world_frame: str | None = field(default=None, metadata=doc("World frame id; default: the root of the tf tree."))
    camera_frame: str | None = field(default=None, metadata=doc(
        "Camera (optical) frame id; default: the image header's frame_id."))
    sync_tolerance_s: float = field(default=0.02, metadata=doc("Max |t_rgb - t_depth| for an RGB-D pair, seconds."))
    pose_tolerance_s: float = field(default=0.05, metadata=doc(
        "Max distance from an image stamp to the nearest pose sample for interpolation, seconds."))
    depth_scale: float | None = field(default=None, metadata=doc(
        "Metres per depth unit for integer depth; default per format (1e-3 for mm, Replica 1/6553.5)."))
    folder_rate_hz: float = field(default=30.0, metadata=doc(
        "Frame rate assumed for dataset folders that carry no time stamps (7-Scenes, Replica, ICL)."))
    max_frames: int | None = field(default=None, metadata=doc("Stop after this many frames (None: all)."))
    stride: int = field(default=1, metadata=doc("Keep every n-th synchronised frame."))
    row_group_frames: int = field(default=64, metadata=doc(
        "Most frames per Parquet row group of frames.parquet (streaming granularity)."))
    row_group_mb: float = field(default=6.0, metadata=doc(
        "A row group of frames.parquet also closes once its frames' encoded images reach this many MB: "
        "reading one frame (describe's selected frames and place views, exports) decodes its whole group, "
        "so at 640x480 with raw images a group holds 4 frames, with JPEG/PNG many more."))
    poses: str = field(default="auto", metadata=doc(
        "Camera poses: given (from the recording: tf, pose topic, pose files), estimate (RGB-D odometry with "
        "loop closure, ignoring any given), auto (given when the recording has them, else estimated)."))
    estimate: PoseEstimateConfig = field(default_factory=PoseEstimateConfig, metadata=doc(
        "Pose estimation (`ingest.poses: estimate`, or `auto` on a recording without poses)."))
