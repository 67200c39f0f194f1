"""The source protocol: anything that yields synchronised, posed, still-encoded RGB-D frames.

Backends (``rosbag``, ``mcap``, dataset folders) register under a name in
:mod:`daaam_cli.sources.registry`, whose :func:`~daaam_cli.sources.registry.open_source`
auto-detects the format from the path unless ``IngestConfig.format`` names one.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from daaam_cli.artifacts.frames import EncodedFrame


@dataclass
class SourceStats:
    """Counts reported in the ingest summary."""

    candidate_frames: int = 0  # image pairs (or dataset entries) seen
    dropped_no_pair: int = 0  # colour without depth within tolerance (or the reverse)
    dropped_no_pose: int = 0  # no pose within tolerance of the image stamp
    dropped_other: int = 0
    notes: list[str] = field(default_factory=list)


@dataclass
class SourceInfo:
    """What was read: shown in the summary and stored in the frames header."""

    path: Path
    format: str
    streams: dict[str, str]  # role → topic/file pattern, e.g. {"rgb": "/camera/color/image_raw"}
    world_frame: str | None = None
    camera_frame: str | None = None
    up_world: list[float] | None = None  # unit vector of "up" in the world frame, when known
    platform: str = "unknown"  # what carried the camera: "handheld" | "robot" | "unknown"
    has_poses: bool = True  # False: frames come with T_world_cam None (ingest estimates them)
    gravity_cam: list[float] | None = None  # gravity in the camera frame (an IMU's, when known), m/s²


class Source(Protocol):
    info: SourceInfo
    stats: SourceStats

    def frames(self) -> Iterator[EncodedFrame]:
        """Frames in increasing ``stamp_ns`` order (posed unless ``info.has_poses`` is False)."""
        ...


SourceFactory = Callable[[Path, Any], Source]
