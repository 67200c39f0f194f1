"""File parsing for the dataset folders: image headers read without decoding (PNG IHDR, JPEG
start-of-frame), the checks that a colour file is JPEG/PNG and a depth file a 16-bit single-channel
PNG, and the small text readers (4x4 pose matrices, 3x3 K files, intrinsics JSON/YAML, decimal
stamps) with the path and depth-unit helpers the openers share.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from decimal import Decimal, InvalidOperation
from pathlib import Path
from typing import Any

import numpy as np

from daaam_cli.errors import InputError

MM_DEPTH_UNIT_M = 1e-3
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
