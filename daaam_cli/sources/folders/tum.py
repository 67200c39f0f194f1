"""TUM RGB-D folders (``tum``): ``rgb.txt``, ``depth.txt`` (``stamp path`` lines), ``groundtruth.txt``
(``stamp tx ty tz qx qy qz qw``, camera-to-world). Colour and depth are paired within
``sync_tolerance_s``; poses are interpolated (slerp) to the colour stamp within
``pose_tolerance_s``. Depth PNG16 in 1/5000 m; intrinsics from a calibration file or the TUM
freiburg1/2/3 calibration named by the folder.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np

from daaam_cli.core.geometry import T_from_pose
from daaam_cli.errors import InputError
from daaam_cli.sources.base import SourceInfo, SourceStats
from daaam_cli.sources.folders.detection import _is_tum, _single_subfolder
from daaam_cli.sources.folders.files import (
    _RIGID_ATOL,
    _Calib,
    _find_near,
    _floats,
    _folder_unit,
    _read_text,
    _rel,
    read_intrinsics_file,
    seconds_to_ns,
)
from daaam_cli.sources.folders.source import FolderSource, _Entry, _intrinsics
from daaam_cli.sources.sync import PoseTrack, pair_stamps

# TUM RGB-D calibrations of the colour cameras (https://cvg.cit.tum.de/data/datasets/rgbd-dataset/
# file_formats#intrinsic_camera_calibration_of_the_kinect). Distortion in OpenCV order
# (k1, k2, p1, p2, k3); the fr1/fr2 images are distorted, fr3's were undistorted upstream.
TUM_INTRINSICS: dict[str, tuple[float, float, float, float, tuple[float, ...]]] = {
    "freiburg1": (517.3, 516.5, 318.6, 255.3, (0.2624, -0.9531, -0.0054, 0.0026, 1.1633)),
    "freiburg2": (520.9, 521.0, 325.1, 249.7, (0.2312, -0.7849, -0.0033, -0.0001, 0.9172)),
    "freiburg3": (535.4, 539.2, 320.1, 247.6, ()),
}
TUM_DEPTH_UNIT_M = 1.0 / 5000.0

TUM_INTRINSICS_FILES = ("camera.yaml", "camera.yml", "intrinsics.yaml", "intrinsics.txt", "camera-intrinsics.txt")


# -- TUM RGB-D ------------------------------------------------------------------------------

def _read_stamp_list(path: Path) -> tuple[np.ndarray, list[str]]:
    """``stamp path`` lines (comments '#') → (stamps_ns increasing, relative paths)."""
    stamps: list[int] = []
    names: list[str] = []
    for line_no, line in enumerate(_read_text(path, "TUM file list").splitlines(), 1):
        tokens = line.split()
        if not tokens or tokens[0].startswith("#"):
            continue
        if len(tokens) < 2:
            raise InputError(f"'{path}' line {line_no}: expected 'timestamp filename', found '{line.strip()}'")
        ns = seconds_to_ns(tokens[0], path, line_no)
        if stamps and ns <= stamps[-1]:
            raise InputError(f"'{path}' line {line_no}: stamp {tokens[0]} s is not after the previous one; "
                             "the list must be in increasing time order")
        stamps.append(ns)
        names.append(tokens[1])
    return np.asarray(stamps, dtype=np.int64), names


def read_tum_trajectory(path: Path) -> PoseTrack:
    """TUM ``stamp tx ty tz qx qy qz qw`` lines → a camera-to-world :class:`PoseTrack`."""
    stamps: list[int] = []
    Ts: list[np.ndarray] = []
    for line_no, line in enumerate(_read_text(path, "TUM ground-truth file").splitlines(), 1):
        tokens = line.split()
        if not tokens or tokens[0].startswith("#"):
            continue
        if len(tokens) != 8:
            raise InputError(f"'{path}' line {line_no}: expected 'timestamp tx ty tz qx qy qz qw' (8 values), "
                             f"found {len(tokens)}")
        ns = seconds_to_ns(tokens[0], path, line_no)
        v = np.array(_floats(tokens[1:], path, line_no))
        if not np.all(np.isfinite(v)):
            raise InputError(f"'{path}' line {line_no}: pose has non-finite values ('{line.strip()}')")
        norm = float(np.linalg.norm(v[3:]))
        if abs(norm - 1.0) > _RIGID_ATOL:
            raise InputError(f"'{path}' line {line_no}: quaternion (qx qy qz qw) has norm {norm:.4g}, "
                             "expected a unit quaternion")
        stamps.append(ns)
        Ts.append(T_from_pose(v[:3], np.array([v[6], v[3], v[4], v[5]])))
    if not stamps:
        raise InputError(f"TUM ground-truth file '{path}' has no poses")
    return PoseTrack.from_samples(stamps, Ts)


def _tum_calib(folder: Path, stats: SourceStats) -> tuple[_Calib, str]:
    found = _find_near(folder, TUM_INTRINSICS_FILES)
    if found is not None:
        return read_intrinsics_file(found), _rel(found, folder)
    for name in (folder.resolve().name, folder.resolve().parent.name):
        m = re.search(r"(?:freiburg|fr)([123])(?![0-9])", name.lower())
        if m:
            key = f"freiburg{m.group(1)}"
            fx, fy, cx, cy, dist = TUM_INTRINSICS[key]
            stats.notes.append(f"intrinsics: TUM {key} calibration (from the folder name '{name}'): "
                               f"fx={fx} fy={fy} cx={cx} cy={cy}")
            return _Calib(fx, fy, cx, cy, 640, 480, dist), f"TUM {key} default"
    raise InputError(
        f"TUM folder '{folder}': no intrinsics; expected one of {', '.join(TUM_INTRINSICS_FILES)} in the folder "
        "or its parent, or a folder name with freiburg1/2/3 (fr1/fr2/fr3) to use the TUM calibration"
    )


def tum_platform(folder: Path) -> str:
    """TUM RGB-D sequences are hand-held except the ``pioneer`` ones (camera on a Pioneer robot)."""
    return "robot" if "pioneer" in folder.name.lower() else "handheld"


def open_tum(path: Path, cfg: Any) -> FolderSource:
    """TUM RGB-D folder (``rgb.txt``, ``depth.txt``, ``groundtruth.txt``)."""
    root = Path(path)
    folder = _single_subfolder(root, _is_tum, "TUM RGB-D")
    if folder is None:
        raise InputError(f"'{root}' is not a TUM RGB-D folder: expected rgb.txt, depth.txt and groundtruth.txt")
    stats = SourceStats()
    rgb_ns, rgb_names = _read_stamp_list(folder / "rgb.txt")
    depth_ns, depth_names = _read_stamp_list(folder / "depth.txt")
    gt_path = folder / "groundtruth.txt"
    track = read_tum_trajectory(gt_path)
    calib, calib_src = _tum_calib(folder, stats)
    unit = _folder_unit(cfg, TUM_DEPTH_UNIT_M)
    tol_ns = int(round(float(cfg.sync_tolerance_s) * 1e9))
    pose_tol_ns = int(round(float(cfg.pose_tolerance_s) * 1e9))
    pairs = pair_stamps(rgb_ns, depth_ns, tol_ns)
    stats.candidate_frames = len(rgb_ns)
    stats.dropped_no_pair = len(rgb_ns) - len(pairs)
    entries: list[_Entry] = []
    for i, j in pairs:
        T = track.at(int(rgb_ns[i]), pose_tol_ns)
        if T is None:
            stats.dropped_no_pose += 1
            continue
        entries.append(_Entry(int(rgb_ns[i]), folder / rgb_names[i], folder / depth_names[j],
                              (lambda T=T: T), int(rgb_ns[i]), int(depth_ns[j])))
    if not entries:
        raise InputError(
            f"TUM folder '{folder}': no frames ({len(rgb_ns)} colour, {len(depth_ns)} depth images, "
            f"{len(pairs)} pairs within {cfg.sync_tolerance_s} s, none with a pose in '{gt_path.name}' within "
            f"{cfg.pose_tolerance_s} s)"
        )
    intr = _intrinsics(calib, entries[0].rgb, calib_src)
    info = SourceInfo(path=root, format="tum", streams={
        "rgb": _rel(folder / "rgb.txt", root), "depth": _rel(folder / "depth.txt", root),
        "poses": _rel(gt_path, root), "intrinsics": calib_src,
    }, platform=tum_platform(folder))
    return FolderSource(info, stats, entries, intr, unit)
