"""Ground-truth oracle segmenter: segments from the simulator's per-pixel instance ids.

For ablations and upper bounds. Instance id 0 is background (floor, walls, unlabelled).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from daaam_cli.core.types import RGBDFrame
from daaam_cli.errors import InputError
from daaam_cli.mapping.config import SegmenterConfig
from daaam_cli.mapping.segment import Segment, scaled_min_area


class OracleSegmenter:
    """One segment per non-zero instance id with at least the (scaled) minimum area; score 1."""

    def __init__(self, config: SegmenterConfig | None = None, **_context: Any) -> None:
        self.config = config or SegmenterConfig(name="oracle")

    def segment(self, frame: RGBDFrame) -> list[Segment]:
        ids = frame.extras.get("instance_ids")
        if ids is None:
            raise InputError(
                f"frame {frame.index} has no ground-truth instance ids (extras['instance_ids']); "
                "the oracle segmenter needs a `daaam sim` recording: ingest one, or choose "
                "segmenter geometric")
        ids = np.asarray(ids)
        if ids.shape != frame.depth_m.shape:
            raise InputError(f"frame {frame.index}: instance ids of shape {ids.shape} do not match "
                             f"the depth image {frame.depth_m.shape}")
        min_area = scaled_min_area(self.config, *ids.shape)
        values, counts = np.unique(ids, return_counts=True)
        out = []
        for value, count in zip(values.tolist(), counts.tolist(), strict=True):
            if value == 0 or count < min_area:
                continue
            out.append(Segment.from_mask(ids == value, score=1.0, gt_id=int(value)))
        return out
