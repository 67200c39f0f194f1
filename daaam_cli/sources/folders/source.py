"""The folder source object: :class:`FolderSource` holds the entries an opener has paired and posed
and reads one colour and one depth file per frame, checking their headers against the
intrinsics; with it the helpers the openers use to build one (intrinsics completed from the first
colour image, synthetic stamps from ``ingest.folder_rate_hz``).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from daaam_cli.artifacts.frames import EncodedFrame
from daaam_cli.core.types import CameraIntrinsics
from daaam_cli.errors import InputError
from daaam_cli.sources.base import SourceInfo, SourceStats
from daaam_cli.sources.folders.files import _Calib, _unit_text, colour_encoding_and_size, depth_png_size

# -- the source object ----------------------------------------------------------------------

@dataclass
class _Entry:
    stamp_ns: int
    rgb: Path
    depth: Path
    pose: Callable[[], np.ndarray | None]  # None: unposed (ingest estimates poses)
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
