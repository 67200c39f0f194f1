"""Debug pictures: fragments and track ids drawn over the colour image."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from daaam_cli.artifacts.atomic import atomic_path


def _color(track_id: int) -> tuple[int, int, int]:
    rng = np.random.default_rng(track_id * 7919 + 17)
    return tuple(int(c) for c in rng.integers(60, 256, 3))  # type: ignore[return-value]


def write_overlay(path: Path, frame: Any, tracked: list[Any]) -> None:
    import cv2

    img = frame.rgb.copy()
    overlay = img.copy()
    for ts in tracked:
        overlay[ts.segment.mask] = _color(ts.track_id)
    img = cv2.addWeighted(overlay, 0.5, img, 0.5, 0)
    for ts in tracked:
        x0, y0, x1, y1 = (int(v) for v in ts.segment.box_xyxy)
        color = _color(ts.track_id)
        cv2.rectangle(img, (x0, y0), (x1 - 1, y1 - 1), color, 1)
        cv2.putText(img, f"#{ts.track_id}", (x0 + 2, max(y0 + 12, 12)), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                    (255, 255, 255), 2, cv2.LINE_AA)
        cv2.putText(img, f"#{ts.track_id}", (x0 + 2, max(y0 + 12, 12)), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                    color, 1, cv2.LINE_AA)
    cv2.putText(img, f"frame {frame.index}: {len(tracked)} tracked segments", (6, img.shape[0] - 8),
                cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        ok, buf = cv2.imencode(".png", cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
        tmp.write_bytes(buf.tobytes())
