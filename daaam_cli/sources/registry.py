"""The source registry: backend names mapped to "module:callable" factories imported on demand,
:func:`detect_format` (the format of a path from its name and contents) and :func:`open_source`,
which opens a path with the backend that ``IngestConfig.format`` names or that was detected.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from daaam_cli.sources.base import Source, SourceFactory

_REGISTRY: dict[str, str] = {
    # name → "module:callable"; imported lazily
    "rosbag": "daaam_cli.sources.rosbag.reader:open_rosbag",
    "mcap": "daaam_cli.sources.rosbag.reader:open_mcap",
    "tum": "daaam_cli.sources.folders.tum:open_tum",
    "7scenes": "daaam_cli.sources.folders.seven_scenes:open_7scenes",
    "replica": "daaam_cli.sources.folders.replica:open_replica",
    "icl": "daaam_cli.sources.folders.icl:open_icl",
    "colmap": "daaam_cli.sources.folders.colmap:open_colmap",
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
    from daaam_cli.sources.folders.detection import detect_folder_format

    found = detect_folder_format(path)
    if found is None:
        raise InputError(
            f"input folder '{path}' is not a known layout: expected a ROS 2 bag (metadata.yaml), TUM RGB-D "
            "(rgb.txt, depth.txt, groundtruth.txt), 7-Scenes/3DMatch (frame-NNNNNN.color.*/.depth.png/.pose.txt), "
            "Replica/NICE-SLAM (results/ + traj.txt), ICL-NUIM/Open3D (rgb/ or image/, depth/, trajectory .log) "
            "or COLMAP (images/, depth/, sparse/0/)"
        )
    return found


def open_source(path: Path, cfg: Any) -> Source:
    """Open ``path`` with the backend named by ``cfg.format`` (``auto``: detect)."""
    name = detect_format(path) if cfg.format == "auto" else cfg.format
    return factory(name)(Path(path), cfg)
