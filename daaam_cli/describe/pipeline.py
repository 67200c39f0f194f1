"""The describe stage as step functions: one call per window, one ``finish`` at the end.

Per window (paper §3B–C): visibility and quality matrices → frame selection (eq. 1, 2) →
each fragment's mask in its selected frame goes to the batching describer queue. Results
come back in submission order with their (window, fragment, frame) keys; descriptions are
embedded in batches. The realtime runner calls :meth:`DescribeStep.window` as windows close.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from daaam_cli.core.types import RGBDFrame
from daaam_cli.describe.config import DescribeConfig
from daaam_cli.describe.context import FragmentGeometry, support_of
from daaam_cli.describe.frame_selection import FrameSelection, select_frames
from daaam_cli.describe.windows import WindowProblem
from daaam_cli.models.describer import DescribeItem, DescribeQueue
from daaam_cli.models.registry import make_describer


@dataclass
class SelectionRow:
    window_index: int
    frame_index: int
    fragment_id: int
    quality: float


@dataclass
class DescriptionRow:
    fragment_id: int
    window_index: int
    window_start_ns: int
    window_end_ns: int
    frame_index: int
    quality: float
    text: str


@dataclass
class WindowStats:
    window_index: int
    frames: int
    fragments: int
    k_star: int
    selected: int
    status: str
    gap: float
    time_s: float
    method: str


@dataclass
class DescribeStep:
    cfg: DescribeConfig
    get_frame: Callable[[int], RGBDFrame]
    get_mask: Callable[[int], np.ndarray]  # observation row → (H, W) bool mask
    geometry: dict[int, FragmentGeometry]  # fragment id → gravity-aligned geometry
    selections: list[SelectionRow] = field(default_factory=list)
    descriptions: list[DescriptionRow] = field(default_factory=list)
    windows: list[WindowStats] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.describer = make_describer(self.cfg.describer)
        self.queue = DescribeQueue.from_config(self.describer, self.cfg.describer)
        self.set_geometry(self.geometry)
        # queue key → (fragment, window, window start ns, window end ns, frame, quality)
        self._meta: dict[int, tuple[int, int, int, int, int, float]] = {}

    def set_geometry(self, geometry: dict[int, FragmentGeometry]) -> None:
        """The fragments' 3D context (the realtime runner updates it before each window)."""
        self.geometry = geometry
        ids = sorted(geometry)
        geoms = [geometry[i] for i in ids]
        self._support = {fid: support_of(k, geoms) for k, fid in enumerate(ids)}

    def window(self, problem: WindowProblem, start_ns: int, end_ns: int) -> FrameSelection:
        """Select frames of one window and queue its fragments for description."""
        sel = select_frames(problem.visible, problem.quality, slack=self.cfg.slack,
                            time_limit_s=self.cfg.time_limit_s, solver=self.cfg.solver)  # type: ignore[arg-type]
        self.windows.append(WindowStats(problem.window_index, len(problem.frame_indices), len(problem.fragment_ids),
                                        sel.k_star, len(sel.frames), sel.status, sel.gap, sel.time_s, sel.method))
        by_frame: dict[int, list[int]] = {}
        for j, i in enumerate(sel.assignment):
            if i >= 0:
                by_frame.setdefault(int(i), []).append(j)
        for i, cols in sorted(by_frame.items()):
            frame = self.get_frame(int(problem.frame_indices[i]))
            for j in cols:
                fid = int(problem.fragment_ids[j])
                q = float(problem.quality[i, j])
                self.selections.append(SelectionRow(problem.window_index, frame.index, fid, q))
                geo = self.geometry.get(fid)
                item = DescribeItem(
                    image=frame.rgb, mask=self.get_mask(int(problem.obs_row[i, j])),
                    size_xyz_m=None if geo is None else geo.size_xyz_m,
                    height_above_floor_m=None if geo is None else max(geo.bottom_m, 0.0),
                    centroid_xyz=None if geo is None else geo.centroid_xyz,
                    support=self._support.get(fid))
                key = self.queue.submit(item)
                self._meta[key] = (fid, problem.window_index, start_ns, end_ns, frame.index, q)
        self._collect(self.queue.flush())
        return sel

    def _collect(self, results: list[Any]) -> None:
        for r in results:
            fid, w, s, e, frame_index, q = self._meta.pop(r.key)
            self.descriptions.append(DescriptionRow(fid, w, s, e, frame_index, q, r.text))

    def finish(self) -> list[DescriptionRow]:
        self._collect(self.queue.flush(force=True))
        return self.descriptions


def majority_vote(texts: list[str], weights: list[float] | None = None) -> str:
    """The most frequent text (ties: the larger summed weight, then the first)."""
    if not texts:
        return ""
    weights = weights or [1.0] * len(texts)
    score: dict[str, tuple[int, float, int]] = {}
    for k, (t, w) in enumerate(zip(texts, weights, strict=True)):
        c, s, first = score.get(t, (0, 0.0, k))
        score[t] = (c + 1, s + w, first)
    return max(score, key=lambda t: (score[t][0], score[t][1], -score[t][2]))
