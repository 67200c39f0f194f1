"""The source protocol: anything that yields synchronised, posed, still-encoded RGB-D frames.

Backends (``rosbag``, ``mcap``, dataset folders) register under a name; :func:`open_source`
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


class Source(Protocol):
    info: SourceInfo
    stats: SourceStats

    def frames(self) -> Iterator[EncodedFrame]:
        """Frames in increasing ``stamp_ns`` order."""
        ...


SourceFactory = Callable[[Path, Any], Source]
_REGISTRY: dict[str, str] = {
    # name → "module:callable"; imported lazily
    "rosbag": "daaam_cli.sources.rosbag:open_rosbag",
    "mcap": "daaam_cli.sources.rosbag:open_mcap",
    "tum": "daaam_cli.sources.folders:open_tum",
    "7scenes": "daaam_cli.sources.folders:open_7scenes",
    "replica": "daaam_cli.sources.folders:open_replica",
    "icl": "daaam_cli.sources.folders:open_icl",
}


def known_formats() -> list[str]:
    return sorted(_REGISTRY)


def factory(name: str) -> SourceFactory:
    import importlib

    from daaam_cli.errors import ConfigError

    if name not in _REGISTRY:
        raise ConfigError(f"unknown source format '{name}'; known: {', '.join(known_formats())}")
    module, func = _REGISTRY[name].split(":")
    return getattr(importlib.import_module(module), func)  # type: ignore[no-any-return]


def detect_format(path: Path) -> str:
    """Guess the source format of ``path`` from its name and contents."""
    from daaam_cli.errors import InputError

    path = Path(path)
    if not path.exists():
        raise InputError(f"input '{path}' does not exist")
    if path.is_file():
        suffix = path.suffix.lower()
        if suffix == ".bag" or suffix == ".db3":
            return "rosbag"
        if suffix == ".mcap":
            return "mcap"
        raise InputError(f"input '{path}': unknown file type '{suffix}'; expected .bag, .db3, .mcap or a dataset folder")
    if (path / "metadata.yaml").is_file():
        return "rosbag"
    from daaam_cli.sources.folders import detect_folder_format

    found = detect_folder_format(path)
    if found is None:
        raise InputError(
            f"input folder '{path}' is not a known layout: expected a ROS 2 bag (metadata.yaml), TUM RGB-D "
            "(rgb.txt, depth.txt, groundtruth.txt), 7-Scenes/3DMatch (frame-NNNNNN.color.*/.depth.png/.pose.txt), "
            "Replica/NICE-SLAM (results/ + traj.txt) or ICL-NUIM/Open3D (rgb/ or image/, depth/, trajectory .log)"
        )
    return found


def open_source(path: Path, cfg: Any) -> Source:
    """Open ``path`` with the backend named by ``cfg.format`` (``auto``: detect)."""
    name = detect_format(path) if cfg.format == "auto" else cfg.format
    return factory(name)(Path(path), cfg)
