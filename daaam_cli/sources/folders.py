"""Dataset-folder sources: TUM RGB-D, 7-Scenes / 3DMatch, Replica / NICE-SLAM, ICL-NUIM / Open3D.

Every opener lists the folder, reads intrinsics and poses, and returns a source whose
:meth:`frames` reads one colour and one depth file per frame and yields their bytes as they
are (JPEG/PNG are never re-encoded). Each file's header is checked without decoding it: a
depth image must be a 16-bit single-channel PNG, and colour and depth must have the size the
intrinsics give.

Layouts (``path`` may be the folder named, or its parent when it holds exactly one such folder):

- ``tum``: ``rgb.txt``, ``depth.txt`` (``stamp path`` lines), ``groundtruth.txt``
  (``stamp tx ty tz qx qy qz qw``, camera-to-world). Colour and depth are paired within
  ``sync_tolerance_s``; poses are interpolated (slerp) to the colour stamp within
  ``pose_tolerance_s``. Depth PNG16 in 1/5000 m.
- ``7scenes``: ``frame-NNNNNN.color.{jpg,png}``, ``frame-NNNNNN.depth.png`` (mm),
  ``frame-NNNNNN.pose.txt`` (4x4 camera-to-world), ``camera-intrinsics.txt`` (3x3 K) and
  optionally ``gravity-direction.txt`` in the folder or its parent. No stamps: frame number /
  ``folder_rate_hz``.
- ``replica``: ``results/frameNNNNNN.jpg``, ``results/depthNNNNNN.png``, ``traj.txt`` (line i:
  row-major 4x4 camera-to-world of frame i), ``cam_params.json`` (folder or parent) with the
  depth ``scale`` (default 6553.5 units per metre).
- ``icl``: ``image/`` | ``rgb/`` | ``color/``, ``depth/`` (mm), a Redwood/Open3D trajectory
  ``.log`` (blocks of ``"i j k"`` + 4x4 camera-to-world, block k = frame k), optional
  ``rgbd.match`` pairing, an Open3D intrinsics JSON (folder or parent) or the PrimeSense
  default fx = fy = 525, cx = 319.5, cy = 239.5 for 640x480.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from decimal import Decimal, InvalidOperation
from pathlib import Path
from typing import Any

import numpy as np

from daaam_cli.artifacts.frames import EncodedFrame
from daaam_cli.core.geometry import T_from_pose
from daaam_cli.core.types import CameraIntrinsics
from daaam_cli.errors import InputError
from daaam_cli.sources.base import SourceInfo, SourceStats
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
MM_DEPTH_UNIT_M = 1e-3
REPLICA_DEPTH_SCALE = 6553.5  # depth units per metre (NICE-SLAM cam_params.json "scale")
# Open3D's PrimeSense default, also used by the augmented ICL-NUIM renders (640x480).
ICL_DEFAULT_INTRINSICS = (525.0, 525.0, 319.5, 239.5, 640, 480)

TUM_INTRINSICS_FILES = ("camera.yaml", "camera.yml", "intrinsics.yaml", "intrinsics.txt", "camera-intrinsics.txt")
SEVEN_SCENES_INTRINSICS = "camera-intrinsics.txt"
SEVEN_SCENES_GRAVITY = "gravity-direction.txt"
REPLICA_INTRINSICS = "cam_params.json"
ICL_INTRINSICS_FILES = ("camera_intrinsic.json", "intrinsic.json", "camera_primesense.json")
ICL_COLOUR_DIRS = ("image", "rgb", "color")

_SEVEN_RE = re.compile(r"^frame-(\d+)\.(color\.jpg|color\.png|depth\.png|pose\.txt)$")
_REPLICA_RGB_RE = re.compile(r"^frame(\d+)\.(?:jpg|png)$")
_REPLICA_DEPTH_RE = re.compile(r"^depth(\d+)\.png$")
_IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png")
_RIGID_ATOL = 1e-2  # real ground truth is orthonormal to ~5e-4 (7-Scenes); garbage is far off


# -- cheap image headers --------------------------------------------------------------------

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_PNG_COLOUR_TYPES = {0: "grayscale", 2: "RGB", 3: "palette", 4: "grayscale+alpha", 6: "RGBA"}


def png_header(data: bytes) -> tuple[int, int, int, int] | None:
    """(width, height, bit depth, colour type) from a PNG's IHDR chunk, or None if not a PNG."""
    if len(data) < 26 or data[:8] != _PNG_SIGNATURE or data[12:16] != b"IHDR":
        return None
    return (int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big"), data[24], data[25])


def jpeg_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) from a JPEG's start-of-frame marker, or None if not a readable JPEG."""
    if data[:2] != b"\xff\xd8":
        return None
    i, n = 2, len(data)
    while i + 4 <= n:
        if data[i] != 0xFF:
            return None
        marker = data[i + 1]
        if marker == 0xFF:  # fill byte
            i += 1
            continue
        if marker == 0x01 or 0xD0 <= marker <= 0xD7:  # markers without a length
            i += 2
            continue
        length = int.from_bytes(data[i + 2:i + 4], "big")
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
            if i + 9 > n:
                return None
            return int.from_bytes(data[i + 7:i + 9], "big"), int.from_bytes(data[i + 5:i + 7], "big")
        i += 2 + length
    return None


def colour_encoding_and_size(data: bytes, path: Path) -> tuple[str, int, int]:
    """("jpeg" | "png", width, height) of a colour image file's bytes; InputError otherwise."""
    png = png_header(data)
    if png is not None:
        return "png", png[0], png[1]
    size = jpeg_size(data)
    if size is not None:
        return "jpeg", size[0], size[1]
    kind = "empty" if not data else f"starts with {data[:8]!r}"
    raise InputError(f"colour image '{path}' is not a readable JPEG or PNG file ({kind})")


def depth_png_size(data: bytes, path: Path, unit_text: str) -> tuple[int, int]:
    """(width, height) of a 16-bit single-channel PNG; InputError naming what was found otherwise."""
    png = png_header(data)
    if png is None:
        what = "not a PNG file" if data else "an empty file"
        raise InputError(f"depth image '{path}' is {what}; expected a 16-bit single-channel PNG ({unit_text})")
    w, h, bits, ctype = png
    if bits != 16 or ctype != 0:
        article = "an" if bits in (8, 11, 18) else "a"
        raise InputError(
            f"depth image '{path}' is {article} {bits}-bit {_PNG_COLOUR_TYPES.get(ctype, f'type-{ctype}')} PNG; "
            f"expected a 16-bit single-channel (grayscale) PNG ({unit_text})"
        )
    return w, h


# -- small text readers ---------------------------------------------------------------------

def _read_text(path: Path, what: str) -> str:
    if not path.is_file():
        raise InputError(f"{what} '{path}' is missing")
    try:
        return path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{what} '{path}' could not be read: {exc}") from None


def _floats(tokens: list[str], path: Path, line_no: int) -> list[float]:
    try:
        return [float(tok) for tok in tokens]
    except ValueError:
        raise InputError(f"'{path}' line {line_no}: expected numbers, found '{' '.join(tokens)}'") from None


def _check_rigid(T: np.ndarray, path: Path, where: str) -> np.ndarray:
    if not np.all(np.isfinite(T)):
        raise InputError(f"'{path}' {where}: pose has non-finite values (NaN or inf)")
    R = T[:3, :3]
    err = float(np.abs(R @ R.T - np.eye(3)).max())
    if err > _RIGID_ATOL or np.linalg.det(R) <= 0 or not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], atol=1e-6):
        raise InputError(
            f"'{path}' {where}: not a rigid camera-to-world transform (max |R·Rᵀ − I| = {err:.3g}, "
            f"det R = {np.linalg.det(R):.3g}, last row {T[3].tolist()})"
        )
    return T


def read_matrix4_file(path: Path) -> np.ndarray:
    """A whitespace-separated 4x4 matrix (one row per line), checked to be rigid."""
    rows: list[list[float]] = []
    for line_no, line in enumerate(_read_text(path, "pose file").splitlines(), 1):
        tokens = line.split()
        if not tokens:
            continue
        if len(tokens) != 4 or len(rows) == 4:
            raise InputError(f"'{path}' line {line_no}: expected a 4x4 matrix (4 rows of 4 numbers), "
                             f"found '{line.strip()}'")
        values = _floats(tokens, path, line_no)
        if not all(np.isfinite(values)):
            raise InputError(f"'{path}' line {line_no}: pose has non-finite values ('{line.strip()}')")
        rows.append(values)
    if len(rows) != 4:
        raise InputError(f"'{path}': expected a 4x4 matrix, found {len(rows)} rows")
    return _check_rigid(np.array(rows), path, "lines 1-4")


def read_K_file(path: Path) -> tuple[float, float, float, float]:
    """(fx, fy, cx, cy) from a 3x3 camera matrix in a text file (3DMatch ``camera-intrinsics.txt``)."""
    values: list[float] = []
    for line_no, line in enumerate(_read_text(path, "intrinsics file").splitlines(), 1):
        values += _floats(line.replace(",", " ").split(), path, line_no)
    if len(values) != 9:
        raise InputError(f"intrinsics file '{path}': expected a 3x3 camera matrix (9 numbers), found {len(values)}")
    K = np.array(values).reshape(3, 3)
    if not (np.all(np.isfinite(K)) and K[0, 0] > 0 and K[1, 1] > 0 and np.allclose(K[2], [0, 0, 1])):
        raise InputError(f"intrinsics file '{path}': not a pinhole camera matrix [fx 0 cx; 0 fy cy; 0 0 1]: "
                         f"{K.tolist()}")
    return float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2])


@dataclass
class _Calib:
    fx: float
    fy: float
    cx: float
    cy: float
    width: int | None = None
    height: int | None = None
    distortion: tuple[float, ...] = ()
    depth_units_per_m: float | None = None  # e.g. Replica "scale" 6553.5


def read_intrinsics_file(path: Path) -> _Calib:
    """Intrinsics from a 3x3 K text file, an Open3D / NICE-SLAM JSON, or a YAML with fx, fy, cx, cy."""
    suffix = path.suffix.lower()
    if suffix == ".txt":
        return _Calib(*read_K_file(path))
    text = _read_text(path, "intrinsics file")
    try:
        if suffix == ".json":
            data = json.loads(text)
        else:
            import yaml

            # OpenCV / ORB-SLAM files start with a "%YAML:1.0" line that PyYAML refuses.
            data = yaml.safe_load("\n".join(ln for ln in text.splitlines() if not ln.startswith("%")))
    except Exception as exc:  # json / yaml raise several types
        raise InputError(f"intrinsics file '{path}' could not be parsed: {exc}") from None
    if not isinstance(data, dict):
        raise InputError(f"intrinsics file '{path}': expected a mapping, found {type(data).__name__}")
    try:
        if "intrinsic_matrix" in data:  # Open3D PinholeCameraIntrinsic: column-major K
            m = [float(v) for v in data["intrinsic_matrix"]]
            return _Calib(m[0], m[4], m[6], m[7], int(data["width"]), int(data["height"]))
        cam = data.get("camera", data)
        flat = {str(k).split(".")[-1].lower(): v for k, v in cam.items()}  # "Camera.fx" → "fx"
        dist = flat.get("distortion") or [flat[k] for k in ("k1", "k2", "p1", "p2", "k3") if k in flat]
        w = flat.get("width", flat.get("w"))
        h = flat.get("height", flat.get("h"))
        scale = flat.get("scale", flat.get("png_depth_scale"))
        return _Calib(float(flat["fx"]), float(flat["fy"]), float(flat["cx"]), float(flat["cy"]),
                      None if w is None else int(w), None if h is None else int(h),
                      tuple(float(v) for v in dist), None if scale is None else float(scale))
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise InputError(f"intrinsics file '{path}': expected fx, fy, cx, cy (and width, height); "
                         f"missing or bad value {exc}") from None


def _find_near(folder: Path, names: tuple[str, ...]) -> Path | None:
    """The first of ``names`` in ``folder``, then in its parent."""
    for where in (folder, folder.parent):
        for name in names:
            if (where / name).is_file():
                return where / name
    return None


def seconds_to_ns(text: str, path: Path, line_no: int) -> int:
    """A decimal seconds stamp (``1305031102.175304``) to integer ns without float rounding."""
    try:
        return int((Decimal(text) * 1_000_000_000).to_integral_value())
    except InvalidOperation:
        raise InputError(f"'{path}' line {line_no}: '{text}' is not a time stamp in seconds") from None


def _rel(path: Path, root: Path) -> str:
    try:
        return str(path.relative_to(root))
    except ValueError:
        return str(path)


def _folder_unit(cfg: Any, default: float) -> float:
    scale = getattr(cfg, "depth_scale", None)
    return float(scale) if scale is not None else default


def _unit_text(unit_m: float) -> str:
    return "depth in mm" if abs(unit_m - 1e-3) < 1e-12 else f"depth unit {unit_m:.6g} m"


# -- the source object ----------------------------------------------------------------------

@dataclass
class _Entry:
    stamp_ns: int
    rgb: Path
    depth: Path
    pose: Callable[[], np.ndarray]
    rgb_stamp_ns: int | None = None
    depth_stamp_ns: int | None = None


@dataclass
class FolderSource:
    """A dataset folder: entries (already paired and posed) read lazily in stamp order."""

    info: SourceInfo
    stats: SourceStats
    entries: list[_Entry]
    intrinsics: CameraIntrinsics
    depth_unit_m: float

    def frames(self) -> Iterator[EncodedFrame]:
        want = (self.intrinsics.width, self.intrinsics.height)
        unit_text = _unit_text(self.depth_unit_m)
        for e in self.entries:
            rgb = _read_bytes(e.rgb, "colour image")
            depth = _read_bytes(e.depth, "depth image")
            enc, w, h = colour_encoding_and_size(rgb, e.rgb)
            if (w, h) != want:
                raise InputError(f"colour image '{e.rgb}' is {w}x{h}; the intrinsics are for {want[0]}x{want[1]}")
            dw, dh = depth_png_size(depth, e.depth, unit_text)
            if (dw, dh) != want:
                raise InputError(f"depth image '{e.depth}' is {dw}x{dh}; the colour images and intrinsics are "
                                 f"{want[0]}x{want[1]} (depth must be registered to colour)")
            yield EncodedFrame(
                stamp_ns=e.stamp_ns, T_world_cam=e.pose(), intrinsics=self.intrinsics,
                rgb_encoding=enc, rgb_bytes=rgb, depth_encoding="png16", depth_unit_m=self.depth_unit_m,
                depth_bytes=depth, rgb_stamp_ns=e.rgb_stamp_ns, depth_stamp_ns=e.depth_stamp_ns,
            )


def _read_bytes(path: Path, what: str) -> bytes:
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise InputError(f"{what} '{path}' is missing") from None
    except OSError as exc:
        raise InputError(f"{what} '{path}' could not be read: {exc}") from None


def _intrinsics(calib: _Calib, first_rgb: Path, source: str) -> CameraIntrinsics:
    """Complete ``calib`` with the image size read from the first colour image's header."""
    enc, w, h = colour_encoding_and_size(_read_bytes(first_rgb, "colour image"), first_rgb)
    if calib.width is not None and calib.height is not None and (calib.width, calib.height) != (w, h):
        raise InputError(f"intrinsics in {source} are for {calib.width}x{calib.height} images, but colour image "
                         f"'{first_rgb}' is {w}x{h}")
    return CameraIntrinsics(calib.fx, calib.fy, calib.cx, calib.cy, w, h, calib.distortion)


def _synth_note(rate_hz: float) -> str:
    return (f"the folder has no time stamps: stamp = frame number / {rate_hz:g} Hz "
            "(ingest.folder_rate_hz)")


def _rate_ns(cfg: Any) -> float:
    rate = float(getattr(cfg, "folder_rate_hz", 30.0))
    if not rate > 0:
        raise InputError(f"ingest.folder_rate_hz must be positive, got {rate}")
    return 1e9 / rate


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
    """The dataset layout of folder ``path`` ('tum', '7scenes', 'replica', 'icl'), or None.

    A folder that holds exactly one sequence of a layout (7-Scenes ``frames/``, 3DMatch
    ``seq-01/``, Replica ``office0/``) is detected as that layout too.
    """
    path = Path(path)
    for name, test in (("tum", _is_tum), ("7scenes", _is_7scenes), ("replica", _is_replica), ("icl", _is_icl)):
        if test(path):
            return name
    subs = [p for p in sorted(path.iterdir()) if p.is_dir()] if path.is_dir() else []
    for name, test in (("tum", _is_tum), ("7scenes", _is_7scenes), ("replica", _is_replica), ("icl", _is_icl)):
        if any(test(p) for p in subs):
            return name
    return None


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
    entries: list[_Entry] = []
    for number in sorted(files):
        have = files[number]
        if "color" not in have or "depth" not in have:
            stats.dropped_no_pair += 1
            continue
        if "pose" not in have:
            raise InputError(f"pose file '{folder / f'frame-{number:06d}.pose.txt'}' is missing "
                             f"(colour image '{have['color']}' has no pose)")
        pose_path = folder / have["pose"]
        entries.append(_Entry(int(round(number * period_ns)), folder / have["color"], folder / have["depth"],
                              (lambda p=pose_path: read_matrix4_file(p))))
    if not entries:
        raise InputError(f"7-Scenes/3DMatch folder '{folder}': no frame has both a colour and a depth image")
    stats.notes.append(_synth_note(1e9 / period_ns))
    g_path = _find_near(folder, (SEVEN_SCENES_GRAVITY,))
    up = read_gravity(g_path) if g_path is not None else None
    if up is None:
        stats.notes.append(f"no {SEVEN_SCENES_GRAVITY}: the world's up direction is unknown")
    intr = _intrinsics(calib, entries[0].rgb, _rel(K_path, root))
    colour_ext = entries[0].rgb.name.split(".", 1)[1]
    streams = {
        "rgb": _rel(folder / f"frame-*.{colour_ext}", root), "depth": _rel(folder / "frame-*.depth.png", root),
        "poses": _rel(folder / "frame-*.pose.txt", root), "intrinsics": _rel(K_path, root),
    }
    if g_path is not None:
        streams["gravity"] = _rel(g_path, root)
    info = SourceInfo(path=root, format="7scenes", streams=streams, up_world=up, platform="handheld")
    return FolderSource(info, stats, entries, intr, unit)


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
