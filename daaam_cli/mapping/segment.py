"""Per-frame segmentation of RGB-D frames into object segments (paper §3A).

A :class:`Segmenter` turns one :class:`~daaam_cli.core.types.RGBDFrame` into a list of
:class:`Segment` s. Backends are chosen by name (:data:`SEGMENTERS`) and imported lazily, so
choosing ``geometric`` never imports torch or ultralytics.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from daaam_cli.core.types import RGBDFrame
from daaam_cli.errors import ConfigError
from daaam_cli.mapping.config import SegmenterConfig

REFERENCE_AREA_PX = 640 * 480


@dataclass
class Segment:
    """One object segment in one frame.

    ``mask``: (H, W) bool; ``box_xyxy``: (4,) float pixels (x0, y0, x1, y1), x1/y1 exclusive;
    ``score``: confidence in [0, 1]; ``area_px``: mask pixel count; ``class_hint``: a class
    name when the backend knows one; ``gt_id``: the ground-truth instance id (oracle only).
    """

    mask: np.ndarray
    box_xyxy: np.ndarray
    score: float
    area_px: int
    class_hint: str | None = None
    gt_id: int | None = None
    lifted: Any = None  # the mask lifted to world voxels (mapping.lift_mask.LiftedMask), once prepared
    sighting: bool = False  # too small to track: only a sighting (see SegmenterConfig.sighting_min_area_px)

    @classmethod
    def from_mask(cls, mask: np.ndarray, score: float, class_hint: str | None = None,
                  gt_id: int | None = None) -> Segment:
        """Build a segment from a (H, W) bool mask; the box is the mask's tight bounding box."""
        return cls(mask=mask, box_xyxy=mask_box_xyxy(mask), score=float(np.clip(score, 0.0, 1.0)),
                   area_px=int(np.count_nonzero(mask)), class_hint=class_hint, gt_id=gt_id)


@runtime_checkable
class Segmenter(Protocol):
    """Splits one frame into segments. May keep state across frames (call in frame order)."""

    def segment(self, frame: RGBDFrame) -> list[Segment]: ...


def mask_box_xyxy(mask: np.ndarray) -> np.ndarray:
    """Tight (x0, y0, x1, y1) box of a bool mask, x1/y1 exclusive; zeros for an empty mask."""
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return np.zeros(4)
    cols = np.flatnonzero(mask.any(axis=0))
    return np.array([cols[0], rows[0], cols[-1] + 1, rows[-1] + 1], dtype=np.float64)


def scaled_min_area(config: SegmenterConfig, height: int, width: int, area_px: float | None = None) -> int:
    """``config.min_area_px`` (or ``area_px``; given for 640×480) scaled to an image of (height, width)."""
    area = config.min_area_px if area_px is None else area_px
    return max(1, int(round(area * (height * width) / REFERENCE_AREA_PX)))


# name → "module:factory"; each factory is called as factory(config, **context)
SEGMENTERS: dict[str, str] = {
    "geometric": "daaam_cli.mapping.segmenters.geometric:GeometricSegmenter",
    "oracle": "daaam_cli.mapping.segmenters.oracle:OracleSegmenter",
    "fastsam": "daaam_cli.mapping.segmenters.fastsam:FastSAMSegmenter",
}


def segmenter_factory(name: str) -> Callable[..., Segmenter]:
    """The factory registered under ``name`` (imported on demand)."""
    if name not in SEGMENTERS:
        raise ConfigError(f"unknown segmenter '{name}'; choose one of: {', '.join(SEGMENTERS)}")
    module_name, attr = SEGMENTERS[name].split(":")
    return getattr(importlib.import_module(module_name), attr)  # type: ignore[no-any-return]


def make_segmenter(config: SegmenterConfig | None = None, **context: Any) -> Segmenter:
    """Build the segmenter named by ``config.name``.

    ``context`` is passed to the factory, e.g. ``up_world=(0, 0, 1)`` from ingest's gravity.
    """
    config = config or SegmenterConfig()
    return segmenter_factory(config.name)(config, **context)
