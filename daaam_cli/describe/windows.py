"""Per-window visibility and quality matrices (pure): the inputs of frame selection."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from daaam_cli.describe.quality import view_quality


@dataclass
class WindowProblem:
    """One window: rows = frames, columns = fragments.

    ``frame_indices`` (n,) and ``fragment_ids`` (m,) label the rows and columns;
    ``visible`` (n, m) bool and ``quality`` (n, m) float; ``obs_row`` (n, m) int is the
    observation-table row of each visible pair (−1 elsewhere).
    """

    window_index: int
    frame_indices: np.ndarray
    fragment_ids: np.ndarray
    visible: np.ndarray
    quality: np.ndarray
    obs_row: np.ndarray


def window_bounds(num_frames: int, window_frames: int) -> list[tuple[int, int]]:
    """[start, stop) frame-index ranges of consecutive windows covering ``num_frames``."""
    w = max(1, int(window_frames))
    return [(s, min(s + w, num_frames)) for s in range(0, num_frames, w)]


def build_window(window_index: int, start: int, stop: int, frame_index: np.ndarray, fragment_id: np.ndarray,
                 box_xyxy: np.ndarray, area_px: np.ndarray, image_size: tuple[int, int], alpha: float = 0.5,
                 min_area_px: float = 300.0, min_obs: int = 1) -> WindowProblem:
    """The window's problem from observation columns (all rows of the run; filtered here).

    ``box_xyxy`` (N, 4) pixel boxes give the mask centres; ``image_size`` = (width, height).
    Observations of non-fragments (``fragment_id < 0``) are ignored.
    """
    sel = np.flatnonzero((frame_index >= start) & (frame_index < stop) & (fragment_id >= 0))
    frags, counts = np.unique(fragment_id[sel], return_counts=True)
    frags = frags[counts >= min_obs]
    sel = sel[np.isin(fragment_id[sel], frags)]
    frames = np.unique(frame_index[sel])
    n, m = len(frames), len(frags)
    visible = np.zeros((n, m), bool)
    quality = np.zeros((n, m))
    obs_row = np.full((n, m), -1, np.int64)
    if n and m:
        ri = np.searchsorted(frames, frame_index[sel])
        ci = np.searchsorted(frags, fragment_id[sel])
        boxes = box_xyxy[sel]
        q = view_quality((boxes[:, 0] + boxes[:, 2]) / 2, (boxes[:, 1] + boxes[:, 3]) / 2, area_px[sel],
                         image_size[0], image_size[1], alpha=alpha, min_area_px=min_area_px)
        # A track seen twice in one frame cannot happen; keep the better view if it does.
        order = np.argsort(q, kind="stable")
        visible[ri[order], ci[order]] = True
        quality[ri[order], ci[order]] = q[order]
        obs_row[ri[order], ci[order]] = sel[order]
    return WindowProblem(window_index, frames, frags, visible, quality, obs_row)
