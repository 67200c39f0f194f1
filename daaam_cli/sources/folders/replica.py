"""Replica / NICE-SLAM folders (``replica``): ``results/frameNNNNNN.jpg``, ``results/depthNNNNNN.png``,
``traj.txt`` (line i: row-major 4x4 camera-to-world of frame i), ``cam_params.json`` (folder or
parent) with the depth ``scale`` (default 6553.5 units per metre). No stamps: frame number /
``folder_rate_hz``.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np

from daaam_cli.errors import InputError
from daaam_cli.sources.base import SourceInfo, SourceStats
from daaam_cli.sources.folders.detection import _is_replica, _scandir, _single_subfolder
from daaam_cli.sources.folders.files import (
    _check_rigid,
    _find_near,
    _floats,
    _folder_unit,
    _read_text,
    _rel,
    read_intrinsics_file,
)
from daaam_cli.sources.folders.source import FolderSource, _Entry, _intrinsics, _rate_ns, _synth_note

REPLICA_DEPTH_SCALE = 6553.5  # depth units per metre (NICE-SLAM cam_params.json "scale")
REPLICA_INTRINSICS = "cam_params.json"

_REPLICA_RGB_RE = re.compile(r"^frame(\d+)\.(?:jpg|png)$")
_REPLICA_DEPTH_RE = re.compile(r"^depth(\d+)\.png$")


# -- Replica / NICE-SLAM --------------------------------------------------------------------

def read_matrix_lines(path: Path) -> list[np.ndarray | None]:
    """One row-major 4x4 per non-empty line (NICE-SLAM ``traj.txt``); each checked to be rigid.

    Returns a list indexed by pose line (blank lines skipped).
    """
    out: list[np.ndarray | None] = []
    text = _read_text(path, "trajectory file")
    for line_no, line in enumerate(text.splitlines(), 1):
        tokens = line.split()
        if not tokens:
            continue
        if len(tokens) != 16:
            raise InputError(f"'{path}' line {line_no}: expected 16 numbers (a row-major 4x4 camera-to-world), "
                             f"found {len(tokens)}")
        T = np.array(_floats(tokens, path, line_no)).reshape(4, 4)
        out.append(_check_rigid(T, path, f"line {line_no}"))
    return out


def open_replica(path: Path, cfg: Any) -> FolderSource:
    """Replica / NICE-SLAM scene folder (``results/``, ``traj.txt``, ``cam_params.json``)."""
    root = Path(path)
    folder = _single_subfolder(root, _is_replica, "Replica")
    if folder is None:
        raise InputError(f"'{root}' is not a Replica/NICE-SLAM folder: expected results/ and traj.txt")
    results = folder / "results"
    rgb: dict[int, Path] = {}
    depth: dict[int, Path] = {}
    for e in _scandir(results):
        if m := _REPLICA_RGB_RE.match(e.name):
            rgb[int(m.group(1))] = results / e.name
        elif m := _REPLICA_DEPTH_RE.match(e.name):
            depth[int(m.group(1))] = results / e.name
    stats = SourceStats()
    numbers = sorted(set(rgb) | set(depth))
    stats.candidate_frames = len(numbers)
    cam_path = _find_near(folder, (REPLICA_INTRINSICS,))
    if cam_path is None:
        raise InputError(f"Replica folder '{folder}': intrinsics file '{REPLICA_INTRINSICS}' not found in "
                         f"'{folder}' or '{folder.parent}'")
    calib = read_intrinsics_file(cam_path)
    if calib.depth_units_per_m is None:
        stats.notes.append(f"'{cam_path.name}' has no depth 'scale': using {REPLICA_DEPTH_SCALE} units per metre")
    scale = calib.depth_units_per_m or REPLICA_DEPTH_SCALE
    unit = _folder_unit(cfg, 1.0 / scale)
    traj_path = folder / "traj.txt"
    poses = read_matrix_lines(traj_path)
    period_ns = _rate_ns(cfg)
    entries: list[_Entry] = []
    for n in numbers:
        if n not in rgb or n not in depth:
            stats.dropped_no_pair += 1
            continue
        if n >= len(poses):
            stats.dropped_no_pose += 1
            continue
        T = poses[n]
        entries.append(_Entry(int(round(n * period_ns)), rgb[n], depth[n], (lambda T=T: T)))
    if not entries:
        raise InputError(f"Replica folder '{folder}': no frame with a colour image, a depth image and a line in "
                         f"'{traj_path.name}' ({len(rgb)} colour, {len(depth)} depth, {len(poses)} poses)")
    stats.notes.append(_synth_note(1e9 / period_ns))
    if len(poses) > len(numbers):
        stats.notes.append(f"'{traj_path.name}' has {len(poses)} poses for {len(numbers)} frames; "
                           "frame N uses line N")
    intr = _intrinsics(calib, entries[0].rgb, _rel(cam_path, root))
    info = SourceInfo(path=root, format="replica", streams={
        "rgb": _rel(results / "frame*.jpg", root), "depth": _rel(results / "depth*.png", root),
        "poses": _rel(traj_path, root), "intrinsics": _rel(cam_path, root),
    }, platform="handheld")
    return FolderSource(info, stats, entries, intr, unit)
