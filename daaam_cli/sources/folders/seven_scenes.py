"""7-Scenes / 3DMatch folders (``7scenes``): ``frame-NNNNNN.color.{jpg,png}``,
``frame-NNNNNN.depth.png`` (mm), ``frame-NNNNNN.pose.txt`` (4x4 camera-to-world),
``camera-intrinsics.txt`` (3x3 K) and optionally ``gravity-direction.txt`` in the folder or its
parent. No stamps: frame number / ``folder_rate_hz``. Without any pose file (or with
``ingest.poses: estimate``) the frames come unposed and ingest estimates the poses.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from daaam_cli.errors import InputError
from daaam_cli.sources.base import SourceInfo, SourceStats
from daaam_cli.sources.folders.detection import _SEVEN_RE, _is_7scenes, _scandir, _single_subfolder
from daaam_cli.sources.folders.files import (
    MM_DEPTH_UNIT_M,
    _Calib,
    _find_near,
    _floats,
    _folder_unit,
    _read_text,
    _rel,
    read_K_file,
    read_matrix4_file,
)
from daaam_cli.sources.folders.source import FolderSource, _Entry, _intrinsics, _rate_ns, _synth_note

SEVEN_SCENES_INTRINSICS = "camera-intrinsics.txt"
SEVEN_SCENES_GRAVITY = "gravity-direction.txt"


# -- 7-Scenes / 3DMatch ---------------------------------------------------------------------

def read_gravity(path: Path) -> list[float]:
    """``up_world`` = −normalised gravity from a 3-vector file (7-Scenes ``gravity-direction.txt``)."""
    tokens = _read_text(path, "gravity file").split()
    g = np.array(_floats(tokens, path, 1))
    if g.shape != (3,) or not np.all(np.isfinite(g)) or np.linalg.norm(g) < 1e-9:
        raise InputError(f"gravity file '{path}': expected a non-zero 3-vector, found '{' '.join(tokens)}'")
    return (-g / np.linalg.norm(g)).tolist()


def open_7scenes(path: Path, cfg: Any) -> FolderSource:
    """7-Scenes / 3DMatch folder of ``frame-NNNNNN.{color.jpg|png, depth.png, pose.txt}``."""
    root = Path(path)
    folder = _single_subfolder(root, _is_7scenes, "7-Scenes/3DMatch")
    if folder is None:
        raise InputError(f"'{root}' is not a 7-Scenes/3DMatch folder: expected frame-NNNNNN.color.jpg|png, "
                         "frame-NNNNNN.depth.png and frame-NNNNNN.pose.txt files")
    files: dict[int, dict[str, str]] = {}
    for e in _scandir(folder):
        m = _SEVEN_RE.match(e.name)
        if m:
            files.setdefault(int(m.group(1)), {})[m.group(2).split(".")[0]] = e.name
    stats = SourceStats()
    stats.candidate_frames = len(files)
    K_path = _find_near(folder, (SEVEN_SCENES_INTRINSICS,))
    if K_path is None:
        raise InputError(
            f"7-Scenes/3DMatch folder '{folder}': intrinsics file '{SEVEN_SCENES_INTRINSICS}' (3x3 K) not found in "
            f"'{folder}' or '{folder.parent}'; for the original 7-Scenes Kinect write "
            "'585 0 320 / 0 585 240 / 0 0 1' (one row per line)"
        )
    calib = _Calib(*read_K_file(K_path))
    unit = _folder_unit(cfg, MM_DEPTH_UNIT_M)
    period_ns = _rate_ns(cfg)
    mode = getattr(cfg, "poses", "given")
    posed = mode == "given" or (mode == "auto" and any("pose" in have for have in files.values()))
    entries: list[_Entry] = []
    for number in sorted(files):
        have = files[number]
        if "color" not in have or "depth" not in have:
            stats.dropped_no_pair += 1
            continue
        if posed and "pose" not in have:
            raise InputError(f"pose file '{folder / f'frame-{number:06d}.pose.txt'}' is missing "
                             f"(colour image '{have['color']}' has no pose); pass --poses estimate to estimate "
                             "all poses instead")
        pose_path = folder / have["pose"] if posed else None
        entries.append(_Entry(int(round(number * period_ns)), folder / have["color"], folder / have["depth"],
                              (lambda p=pose_path: None if p is None else read_matrix4_file(p))))
    if not entries:
        raise InputError(f"7-Scenes/3DMatch folder '{folder}': no frame has both a colour and a depth image")
    stats.notes.append(_synth_note(1e9 / period_ns))
    g_path = _find_near(folder, (SEVEN_SCENES_GRAVITY,))
    up = read_gravity(g_path) if g_path is not None else None
    if up is None and posed:
        stats.notes.append(f"no {SEVEN_SCENES_GRAVITY}: the world's up direction is unknown")
    intr = _intrinsics(calib, entries[0].rgb, _rel(K_path, root))
    colour_ext = entries[0].rgb.name.split(".", 1)[1]
    streams = {
        "rgb": _rel(folder / f"frame-*.{colour_ext}", root), "depth": _rel(folder / "frame-*.depth.png", root),
        "intrinsics": _rel(K_path, root),
    }
    if posed:
        streams["poses"] = _rel(folder / "frame-*.pose.txt", root)
    if g_path is not None:
        streams["gravity"] = _rel(g_path, root)
    info = SourceInfo(path=root, format="7scenes", streams=streams, up_world=up if posed else None,
                      platform="handheld", has_poses=posed)
    return FolderSource(info, stats, entries, intr, unit)
