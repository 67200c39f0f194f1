"""COLMAP folders (``colmap``): ``images/`` (colour), ``depth/`` (16-bit PNG, mm by default,
``ingest.depth_scale`` otherwise; one per image, same stem) and a sparse model, text or binary
(``sparse/0/``, ``sparse/`` or the folder itself: ``cameras`` + ``images``), read by pycolmap.
Poses are the model's (``cam_from_world`` inverted); COLMAP puts the top-left pixel's centre at
(0.5, 0.5), so principal points move by half a pixel. No stamps: image-name order /
``folder_rate_hz``. ``daaam export --format colmap`` writes this layout.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from daaam_cli.core.types import CameraIntrinsics
from daaam_cli.errors import InputError
from daaam_cli.sources.base import SourceInfo, SourceStats
from daaam_cli.sources.folders.files import MM_DEPTH_UNIT_M, _folder_unit, _rel
from daaam_cli.sources.folders.source import FolderSource, _Entry, _rate_ns, _synth_note

MODEL_DIRS = ("sparse/0", "sparse", ".")
DEPTH_DIRS = ("depth", "depths", "depth_maps")
_MODEL_FILES = ("cameras.bin", "cameras.txt")


def model_dir(folder: Path) -> Path | None:
    """Where the sparse model of a COLMAP folder is, or None."""
    for sub in MODEL_DIRS:
        d = folder / sub
        if any((d / f).is_file() for f in _MODEL_FILES) and any(
                (d / f).is_file() for f in ("images.bin", "images.txt")):
            return d
    return None


def is_colmap(folder: Path) -> bool:
    return (folder / "images").is_dir() and model_dir(folder) is not None


def _intrinsics(camera: Any, path: Path) -> CameraIntrinsics:
    model = str(camera.model.name if hasattr(camera.model, "name") else camera.model)
    p = [float(x) for x in camera.params]
    w, h = int(camera.width), int(camera.height)
    if model == "SIMPLE_PINHOLE":
        fx = fy = p[0]
        cx, cy, dist = p[1], p[2], ()
    elif model == "PINHOLE":
        fx, fy, cx, cy, dist = p[0], p[1], p[2], p[3], ()
    elif model == "SIMPLE_RADIAL":
        fx = fy = p[0]
        cx, cy, dist = p[1], p[2], (p[3], 0.0, 0.0, 0.0)
    elif model == "RADIAL":
        fx = fy = p[0]
        cx, cy, dist = p[1], p[2], (p[3], p[4], 0.0, 0.0)
    elif model in ("OPENCV", "FULL_OPENCV"):
        fx, fy, cx, cy, dist = p[0], p[1], p[2], p[3], tuple(p[4:])
    else:
        raise InputError(f"COLMAP model '{path}': camera model {model} is not supported; use PINHOLE, "
                         "SIMPLE_PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV or FULL_OPENCV")
    return CameraIntrinsics(fx, fy, cx - 0.5, cy - 0.5, w, h, tuple(dist))


def _cam_from_world(image: Any) -> np.ndarray:
    pose = image.cam_from_world() if callable(image.cam_from_world) else image.cam_from_world
    T = np.eye(4)
    T[:3, :] = np.asarray(pose.matrix(), dtype=np.float64)
    return T


def open_colmap(path: Path, cfg: Any) -> FolderSource:
    """A COLMAP folder: images/, depth/ and a sparse model (see the module docstring)."""
    import pycolmap

    root = Path(path)
    mdir = model_dir(root)
    if mdir is None or not (root / "images").is_dir():
        raise InputError(f"'{root}' is not a COLMAP folder: expected images/ and a sparse model "
                         "(sparse/0/cameras.bin|txt and images.bin|txt)")
    try:
        rec = pycolmap.Reconstruction(str(mdir))
    except Exception as err:  # pycolmap raises bare RuntimeErrors for unreadable models
        raise InputError(f"COLMAP model '{mdir}' cannot be read ({err}); the files may be truncated or corrupt") \
            from None
    depth_dir = next((root / d for d in DEPTH_DIRS if (root / d).is_dir()), None)
    if depth_dir is None:
        raise InputError(f"COLMAP folder '{root}': no depth folder ({', '.join(DEPTH_DIRS)}); daaam needs a "
                         "16-bit depth PNG per image, named like the image")
    images = sorted(rec.images.values(), key=lambda im: im.name)
    if not images:
        raise InputError(f"COLMAP model '{mdir}' has no images")
    missing = [im.name for im in images if not (root / "images" / im.name).is_file()]
    if missing:
        raise InputError(f"COLMAP model '{mdir}': {len(missing)} of its {len(images)} images are not in "
                         f"'{root / 'images'}'; the first is '{missing[0]}'")
    camera_ids = {im.camera_id for im in images}
    if len(camera_ids) > 1:
        raise InputError(f"COLMAP model '{mdir}' has {len(camera_ids)} cameras; daaam reads one camera's images")
    intr = _intrinsics(rec.cameras[next(iter(camera_ids))], mdir)
    posed = getattr(cfg, "poses", "given") != "estimate"
    stats = SourceStats(candidate_frames=len(images))
    period_ns = _rate_ns(cfg)
    entries: list[_Entry] = []
    for k, im in enumerate(images):
        depth = depth_dir / (Path(im.name).with_suffix(".png"))
        if not depth.is_file():
            stats.dropped_no_pair += 1
            continue
        T = np.linalg.inv(_cam_from_world(im)) if posed and im.has_pose else None
        if posed and T is None:
            stats.dropped_no_pose += 1
            continue
        entries.append(_Entry(int(round(k * period_ns)), root / "images" / im.name, depth, (lambda T=T: T)))
    if not entries:
        raise InputError(f"COLMAP folder '{root}': no image has a depth image in '{depth_dir}' "
                         f"(expected e.g. '{depth_dir / Path(images[0].name).with_suffix('.png')}')")
    if stats.dropped_no_pair:
        stats.notes.append(f"{stats.dropped_no_pair} images have no depth image in '{_rel(depth_dir, root)}'")
    stats.notes.append(_synth_note(1e9 / period_ns))
    streams = {"rgb": "images/*", "depth": f"{_rel(depth_dir, root)}/*.png", "model": _rel(mdir, root) or "."}
    if posed:
        streams["poses"] = streams["model"]
    info = SourceInfo(path=root, format="colmap", streams=streams, platform="unknown", has_poses=posed)
    return FolderSource(info, stats, entries, intr, _folder_unit(cfg, MM_DEPTH_UNIT_M))
