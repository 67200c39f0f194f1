"""Folder layout detection: the ``_is_*`` test of each dataset layout, :func:`detect_folder_format`
(the layout of a folder, or of its only sequence) and :func:`_single_subfolder`, with which the
openers find the sequence folder of their layout.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

from daaam_cli.errors import InputError

ICL_COLOUR_DIRS = ("image", "rgb", "color")

_SEVEN_RE = re.compile(r"^frame-(\d+)\.(color\.jpg|color\.png|depth\.png|pose\.txt)$")


def _single_subfolder(path: Path, test: Callable[[Path], bool], layout: str) -> Path | None:
    """``path`` when it is the layout, else its only sub-folder that is; None when none is."""
    if test(path):
        return path
    subs = sorted(p for p in path.iterdir() if p.is_dir() and test(p)) if path.is_dir() else []
    if len(subs) > 1:
        names = ", ".join(p.name for p in subs)
        raise InputError(f"'{path}' holds several {layout} sequences ({names}); pass one of them")
    return subs[0] if subs else None


# -- format detection -----------------------------------------------------------------------

def _is_tum(p: Path) -> bool:
    return (p / "rgb.txt").is_file() and (p / "depth.txt").is_file()


def _is_7scenes(p: Path) -> bool:
    try:
        return any(_SEVEN_RE.match(e.name) for e in _scandir(p))
    except OSError:
        return False


def _scandir(p: Path) -> list[Any]:
    import os

    with os.scandir(p) as it:
        return [e for e in it if e.is_file()]


def _is_replica(p: Path) -> bool:
    return (p / "traj.txt").is_file() and (p / "results").is_dir()


def _is_icl(p: Path) -> bool:
    return ((p / "depth").is_dir() and any((p / d).is_dir() for d in ICL_COLOUR_DIRS)
            and any(p.glob("*.log")))


def detect_folder_format(path: Path) -> str | None:
    """The dataset layout of folder ``path`` ('colmap', 'tum', '7scenes', 'replica', 'icl'), or None.

    A folder that holds exactly one sequence of a layout (7-Scenes ``frames/``, 3DMatch
    ``seq-01/``, Replica ``office0/``) is detected as that layout too.
    """
    path = Path(path)
    from daaam_cli.sources.folders.colmap import is_colmap

    if is_colmap(path):
        return "colmap"
    for name, test in (("tum", _is_tum), ("7scenes", _is_7scenes), ("replica", _is_replica), ("icl", _is_icl)):
        if test(path):
            return name
    subs = [p for p in sorted(path.iterdir()) if p.is_dir()] if path.is_dir() else []
    for name, test in (("tum", _is_tum), ("7scenes", _is_7scenes), ("replica", _is_replica), ("icl", _is_icl)):
        if any(test(p) for p in subs):
            return name
    return None

