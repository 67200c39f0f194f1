"""ICL-NUIM / Open3D folders (``icl``): ``image/`` | ``rgb/`` | ``color/``, ``depth/`` (mm), a
Redwood/Open3D trajectory ``.log`` (blocks of ``"i j k"`` + 4x4 camera-to-world, block k = frame
k), optional ``rgbd.match`` pairing, an Open3D intrinsics JSON (folder or parent) or the
PrimeSense default fx = fy = 525, cx = 319.5, cy = 239.5 for 640x480. No stamps: frame number /
``folder_rate_hz``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from daaam_cli.errors import InputError
from daaam_cli.sources.base import SourceInfo, SourceStats
from daaam_cli.sources.folders.detection import ICL_COLOUR_DIRS, _is_icl, _single_subfolder
from daaam_cli.sources.folders.files import (
    MM_DEPTH_UNIT_M,
    _Calib,
    _check_rigid,
    _find_near,
    _floats,
    _folder_unit,
    _read_text,
    _rel,
    read_intrinsics_file,
)
from daaam_cli.sources.folders.source import FolderSource, _Entry, _intrinsics, _rate_ns, _synth_note

# Open3D's PrimeSense default, also used by the augmented ICL-NUIM renders (640x480).
ICL_DEFAULT_INTRINSICS = (525.0, 525.0, 319.5, 239.5, 640, 480)

ICL_INTRINSICS_FILES = ("camera_intrinsic.json", "intrinsic.json", "camera_primesense.json")

_IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png")


# -- ICL-NUIM / Open3D (Redwood) ------------------------------------------------------------

def read_redwood_log(path: Path) -> list[np.ndarray]:
    """Open3D / Redwood ``.log``: blocks of a ``"i j k"`` line and 4 matrix rows (camera-to-world)."""
    lines = [(n, ln.split()) for n, ln in enumerate(_read_text(path, "trajectory file").splitlines(), 1)]
    lines = [(n, tok) for n, tok in lines if tok]
    if len(lines) % 5:
        raise InputError(f"trajectory '{path}': {len(lines)} non-empty lines is not a multiple of 5 "
                         "(expected blocks of an 'i j k' line and a 4x4 matrix)")
    out: list[np.ndarray] = []
    for b in range(0, len(lines), 5):
        head_no, head = lines[b]
        if len(head) != 3:
            raise InputError(f"'{path}' line {head_no}: expected a block header 'i j k', found '{' '.join(head)}'")
        rows = []
        for n, tok in lines[b + 1:b + 5]:
            if len(tok) != 4:
                raise InputError(f"'{path}' line {n}: expected 4 numbers of a matrix row, found {len(tok)}")
            rows.append(_floats(tok, path, n))
        out.append(_check_rigid(np.array(rows), path, f"lines {lines[b + 1][0]}-{lines[b + 4][0]}"))
    return out


def _icl_log(folder: Path) -> Path:
    logs = sorted(folder.glob("*.log"))
    preferred = [p for p in logs if p.name.startswith("trajectory")]
    if preferred:
        return preferred[0]
    if len(logs) == 1:
        return logs[0]
    raise InputError(f"ICL/Open3D folder '{folder}': several trajectory logs ({', '.join(p.name for p in logs)}) "
                     "and none named trajectory*.log; rename the ground-truth one to trajectory.log")


def _stem_key(p: Path) -> tuple[int, str]:
    return (int(p.stem), "") if p.stem.isdigit() else (-1, p.stem)


def open_icl(path: Path, cfg: Any) -> FolderSource:
    """ICL-NUIM / Open3D folder (``image/``|``rgb/``|``color/``, ``depth/``, trajectory ``.log``)."""
    root = Path(path)
    folder = _single_subfolder(root, _is_icl, "ICL-NUIM/Open3D")
    if folder is None:
        raise InputError(f"'{root}' is not an ICL-NUIM/Open3D folder: expected image/ (or rgb/, color/), depth/ "
                         "and a trajectory .log")
    colour_dir = next(folder / d for d in ICL_COLOUR_DIRS if (folder / d).is_dir())
    depth_dir = folder / "depth"
    stats = SourceStats()
    match = folder / "rgbd.match"
    pairs: list[tuple[Path, Path]] = []
    if match.is_file():
        for line_no, line in enumerate(_read_text(match, "pairing file").splitlines(), 1):
            tokens = line.split()
            if not tokens:
                continue
            if len(tokens) != 2:
                raise InputError(f"'{match}' line {line_no}: expected 'depth/NAME colour/NAME', found '{line.strip()}'")
            a, b = (folder / t for t in tokens)
            pairs.append((b, a) if a.parent.name == "depth" else (a, b))
        stats.candidate_frames = len(pairs)
    else:
        colours = sorted((p for p in colour_dir.iterdir() if p.suffix.lower() in _IMAGE_SUFFIXES), key=_stem_key)
        depths = {p.stem: p for p in depth_dir.iterdir() if p.suffix.lower() == ".png"}
        stats.candidate_frames = len(colours)
        for c in colours:
            if c.stem in depths:
                pairs.append((c, depths[c.stem]))
            else:
                stats.dropped_no_pair += 1
    log_path = _icl_log(folder)
    poses = read_redwood_log(log_path)
    period_ns = _rate_ns(cfg)
    entries: list[_Entry] = []
    for k, (c, d) in enumerate(pairs):
        if k >= len(poses):
            stats.dropped_no_pose += 1
            continue
        T = poses[k]
        entries.append(_Entry(int(round(k * period_ns)), c, d, (lambda T=T: T)))
    if not entries:
        raise InputError(f"ICL/Open3D folder '{folder}': no colour/depth pair with a pose in '{log_path.name}' "
                         f"({len(pairs)} pairs, {len(poses)} poses)")
    stats.notes.append(_synth_note(1e9 / period_ns))
    if len(poses) != len(pairs):
        stats.notes.append(f"'{log_path.name}' has {len(poses)} poses for {len(pairs)} image pairs; "
                           "pair k uses block k")
    intr_path = _find_near(folder, ICL_INTRINSICS_FILES)
    if intr_path is not None:
        calib = read_intrinsics_file(intr_path)
        calib_src = _rel(intr_path, root)
    else:
        fx, fy, cx, cy, w, h = ICL_DEFAULT_INTRINSICS
        calib = _Calib(fx, fy, cx, cy, w, h)
        calib_src = "PrimeSense default (525, 525, 319.5, 239.5)"
        stats.notes.append(f"no {' / '.join(ICL_INTRINSICS_FILES)}: using the PrimeSense default intrinsics "
                           f"fx=fy={fx}, cx={cx}, cy={cy} (640x480)")
    intr = _intrinsics(calib, entries[0].rgb, calib_src)
    info = SourceInfo(path=root, format="icl", streams={
        "rgb": _rel(colour_dir, root) + "/*" + entries[0].rgb.suffix, "depth": _rel(depth_dir, root) + "/*.png",
        "poses": _rel(log_path, root), "intrinsics": calib_src,
    }, platform="handheld")
    unit = _folder_unit(cfg, MM_DEPTH_UNIT_M)
    return FolderSource(info, stats, entries, intr, unit)
