"""FastSAM segmenter through ultralytics (optional extra ``daaam[fastsam]``).

ultralytics is AGPL-3.0 licensed and needs torchvision; it is never imported unless this
backend is chosen. Weights are read from a local file (``segmenter.weights_path``); nothing
is downloaded.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from daaam_cli.core.types import RGBDFrame
from daaam_cli.errors import ConfigError, MissingExtraError
from daaam_cli.mapping.config import SegmenterConfig
from daaam_cli.mapping.segment import Segment, scaled_min_area

EXTRA_HINT = "pip install 'daaam[fastsam]'  (ultralytics, AGPL-3.0)"


def _import_fastsam() -> Any:
    try:
        from ultralytics import FastSAM
    except ImportError as exc:
        raise MissingExtraError(
            f"segmenter 'fastsam' needs ultralytics, which is not importable ({exc}); "
            f"install the extra: {EXTRA_HINT}, or choose segmenter geometric") from None
    return FastSAM


class FastSAMSegmenter:
    """Class-agnostic FastSAM masks; the score is the model's box confidence."""

    def __init__(self, config: SegmenterConfig | None = None, **_context: Any) -> None:
        self.config = config or SegmenterConfig(name="fastsam")
        FastSAM = _import_fastsam()
        weights = self.config.weights_path
        if not weights:
            raise ConfigError("segmenter 'fastsam' needs segmenter.weights_path, a local FastSAM "
                              "weights file (e.g. FastSAM-s.pt)")
        if not Path(weights).is_file():
            raise ConfigError(f"segmenter.weights_path '{weights}' is not a file; give the local "
                              "path of the FastSAM weights (nothing is downloaded)")
        self.model = FastSAM(str(weights))

    def segment(self, frame: RGBDFrame) -> list[Segment]:
        c = self.config
        h, w = frame.depth_m.shape
        bgr = np.ascontiguousarray(frame.rgb[:, :, ::-1])  # ultralytics takes numpy images as BGR
        results = self.model(bgr, device=c.device, retina_masks=True, imgsz=c.imgsz, conf=c.conf,
                             iou=c.iou, verbose=False)
        if not results or results[0].masks is None:
            return []
        masks = results[0].masks.data.cpu().numpy() > 0.5
        scores = results[0].boxes.conf.cpu().numpy()
        min_area = scaled_min_area(c, h, w)
        out = []
        for mask, score in zip(masks, scores, strict=True):
            if mask.shape != (h, w):
                import cv2

                mask = cv2.resize(mask.astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST) > 0
            area = int(mask.sum())
            if area < min_area or area > c.max_area_fraction * h * w:
                continue
            out.append(Segment.from_mask(mask, score=float(score)))
        return out
