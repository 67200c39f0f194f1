"""The describe stage as step functions: one call per window, one ``finish`` at the end.

Per window (paper §3B–C): visibility and quality matrices → frame selection (eq. 1, 2) →
the detector on every selected frame, each fragment visible there voting for the classes of
the boxes its mask overlaps (:mod:`daaam_cli.core.classes`) → each fragment's mask in its
selected frame goes to the batching describer queue, with the class its votes name so far. Results
come back in submission order with their (window, fragment, frame) keys; descriptions are
embedded in batches. The realtime runner calls :meth:`DescribeStep.window` as windows close; the
batch stage calls :meth:`DescribeStep.windows_overlapped`, the same steps with the next windows'
frames read and detected in two more threads (:meth:`~DescribeStep.select` →
:meth:`~DescribeStep.read` → :meth:`~DescribeStep.detect` → :meth:`~DescribeStep.describe_window`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from daaam_cli.core.classes import (
    ClassTally,
    embedding_text,
    mask_votes,
    name_the_class,
    plausible_classes,
    resolve_class,
)
from daaam_cli.core.types import RGBDFrame
from daaam_cli.describe.config import DescribeConfig
from daaam_cli.describe.context import FLOOR, FragmentGeometry, supporter_of
from daaam_cli.describe.frame_selection import FrameSelection, select_frames
from daaam_cli.describe.windows import WindowProblem
from daaam_cli.models.describer import DescribeItem, DescribeQueue, names_classes
from daaam_cli.models.detector import COCO_CLASSES
from daaam_cli.models.registry import load_detector, make_describer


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
    class_name: str | None = None  # the class the fragment's votes named when it was described
    match_text: str | None = None  # the text without the class (reconciliation's feature), set by finish


@dataclass
class ClassVoteRow:
    fragment_id: int
    frame_index: int
    class_id: int
    class_name: str
    weight: float
    score: float
    overlap: float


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
class LoadedFrame:
    """A selected frame, decoded, with the detector's boxes there (None: no detector)."""

    frame: RGBDFrame
    dets: Any = None


@dataclass
class DescribeStep:
    cfg: DescribeConfig
    get_frame: Callable[[int], RGBDFrame]
    get_mask: Callable[[int], np.ndarray]  # observation row → (H, W) bool mask
    geometry: dict[int, FragmentGeometry]  # fragment id → gravity-aligned geometry
    selections: list[SelectionRow] = field(default_factory=list)
    descriptions: list[DescriptionRow] = field(default_factory=list)
    windows: list[WindowStats] = field(default_factory=list)
    class_votes: list[ClassVoteRow] = field(default_factory=list)
    detector: Any = None  # a Detector, or None (no detector: no classes)
    detector_status: dict[str, Any] = field(default_factory=dict)
    prior_votes: list[tuple[int, int, float, int]] = field(default_factory=list)  # the map's (fid, cid, w, frame)
    # given the texts of descriptions as they come back (to embed them ahead, describe/text_batches.py)
    on_texts: Callable[[list[str]], None] | None = None

    def __post_init__(self) -> None:
        self.describer = make_describer(self.cfg.describer)
        self.queue = DescribeQueue.from_config(self.describer, self.cfg.describer)
        if self.detector is None and not self.detector_status:
            self.detector, self.detector_status = load_detector(self.cfg.detector)
        self.detect_s = 0.0
        self.detected_frames = 0
        self._tally = ClassTally()  # the map's detector's votes, then this step's
        for fid, cid, weight, frame in self.prior_votes:
            self._tally.add(fid, cid, weight, frame)
        self.set_geometry(self.geometry)
        # queue key → (fragment, window, window start ns, window end ns, frame, quality, class)
        self._meta: dict[int, tuple[int, int, int, int, int, float, str | None]] = {}
        self._names_classes = names_classes(self.describer)
        self._twin_of: dict[int, int] = {}  # queue key of a class-free twin → its classed item's key
        self._rows: dict[int, DescriptionRow] = {}  # classed item's key → its row, until its twin is back
        self._class_free: dict[int, str] = {}  # classed item's key → the twin's text, until the row is back

    def set_geometry(self, geometry: dict[int, FragmentGeometry]) -> None:
        """The fragments' 3D context (the realtime runner updates it before each window)."""
        self.geometry = geometry
        ids = sorted(geometry)
        geoms = [geometry[i] for i in ids]
        self._supporter: dict[int, int | None] = {}
        for k, fid in enumerate(ids):
            j = supporter_of(k, geoms)
            self._supporter[fid] = j if j is None or j == FLOOR else ids[j]

    def class_of(self, fragment_id: int) -> str | None:
        """The class the fragment's votes name so far, or None."""
        geo = self.geometry.get(fragment_id)
        largest = None if geo is None else float(np.max(geo.size_xyz_m))
        weights = plausible_classes(self._tally.weights(fragment_id, self.cfg.classes.min_frames), largest,
                                    COCO_CLASSES)
        found = resolve_class(weights, self.cfg.classes)
        return None if found is None else COCO_CLASSES[found[0]]

    def _support(self, fragment_id: int) -> str | None:
        j = self._supporter.get(fragment_id)
        if j is None:
            return None
        if j == FLOOR:
            return "the floor"
        name = self.class_of(j)
        if name is not None and name == self.class_of(fragment_id):  # a piece of the same thing
            return None
        return f"the {name}" if name else "another object"

    def _vote(self, problem: WindowProblem, i: int, loaded: LoadedFrame,
              masks: dict[tuple[int, int], np.ndarray]) -> None:
        """Let every fragment visible in selected frame row ``i`` vote for the boxes the detector
        found there; the decoded masks are kept in ``masks`` under (row, column) for the describer."""
        frame, dets = loaded.frame, loaded.dets
        if dets is None or not len(dets):
            return
        valid = np.isfinite(frame.depth_m) & (frame.depth_m > 0)
        for j in np.flatnonzero(problem.visible[i]):
            fid = int(problem.fragment_ids[j])
            mask = masks[(i, int(j))] = self.get_mask(int(problem.obs_row[i, j]))
            for v in mask_votes(mask, dets.boxes_xyxy, dets.class_ids, dets.scores,
                                self.cfg.classes.min_overlap, valid=valid):
                self.class_votes.append(ClassVoteRow(fid, frame.index, v.class_id, dets.classes[v.class_id],
                                                     v.weight, v.score, v.overlap))
                self._tally.add(fid, v.class_id, v.weight, frame.index)

    def window(self, problem: WindowProblem, start_ns: int, end_ns: int) -> FrameSelection:
        """Select frames of one window and queue its fragments for description."""
        sel = self.select(problem)
        self.describe_window(problem, sel, start_ns, end_ns, self.load(problem, sel))
        return sel

    def windows_overlapped(self, windows: Iterable[tuple[WindowProblem, int, int]], lookahead: int = 3,
                           geometry: Callable[[], dict[int, FragmentGeometry]] | None = None) -> None:
        """:meth:`window` for each (problem, start ns, end ns), pipelined: the frames of the next
        ``lookahead`` windows are read in a second thread and the detector runs on them in a third
        (frame decoding and the forward pass release the GIL) while this thread describes. Votes
        and descriptions are made in window order, in this thread, so the result is
        :meth:`window`'s. ``get_frame`` and the detector are each used from one thread, one call at
        a time. ``geometry``, when given, makes the fragments' 3D context (:meth:`set_geometry`)
        just before the first window is described, while the first frames load."""
        from collections import deque
        from concurrent.futures import Future

        from daaam_cli.core.workers import background_executor

        pending: deque[tuple[WindowProblem, FrameSelection, int, int, Future]] = deque()

        def describe_next() -> None:
            nonlocal geometry
            if geometry is not None:
                self.set_geometry(geometry())
                geometry = None
            problem, sel, start_ns, end_ns, loaded = pending.popleft()
            self.describe_window(problem, sel, start_ns, end_ns, loaded.result())

        with background_executor("daaam-describe-read") as reading, \
                background_executor("daaam-describe-detect") as detecting:
            for problem, start_ns, end_ns in windows:
                sel = self.select(problem)
                frames = reading.submit(self.read, problem, sel)
                pending.append((problem, sel, start_ns, end_ns,
                                detecting.submit(lambda frames=frames: self.detect(frames.result()))))
                if len(pending) > max(lookahead, 0):
                    describe_next()
            while pending:
                describe_next()
        if geometry is not None:  # no window at all
            self.set_geometry(geometry())

    def select(self, problem: WindowProblem) -> FrameSelection:
        """The window's frame selection (eq. 1, 2), recorded in :attr:`windows`."""
        how = self.cfg.selection
        sel = select_frames(problem.visible, problem.quality, slack=self.cfg.slack, mode=how.mode,
                            time_limit_s=how.limit_s, solver=how.solver)
        self.windows.append(WindowStats(problem.window_index, len(problem.frame_indices), len(problem.fragment_ids),
                                        sel.k_star, len(sel.frames), sel.status, sel.gap, sel.time_s, sel.method))
        return sel

    def load(self, problem: WindowProblem, sel: FrameSelection) -> dict[int, LoadedFrame]:
        """The frames a window's description needs, with the detector's boxes there (see :meth:`read`)."""
        return self.detect(self.read(problem, sel))

    def read(self, problem: WindowProblem, sel: FrameSelection) -> dict[int, RGBDFrame]:
        """The frames a window's description needs (row → frame): with a detector every selected
        frame, without one the frames some fragment is described in. Each is decoded once for the
        detector and the describer."""
        rows = {int(i) for i in sel.assignment if i >= 0}
        if self.detector is not None:
            rows |= {int(i) for i in sel.frames}
        return {i: self.get_frame(int(problem.frame_indices[i])) for i in sorted(rows)}

    def detect(self, frames: dict[int, RGBDFrame]) -> dict[int, LoadedFrame]:
        """The detector's boxes in each frame (none without a detector)."""
        loaded = {}
        for i, frame in frames.items():
            dets = None
            if self.detector is not None:
                t0 = time.perf_counter()
                dets = self.detector.detect(frame.rgb)
                self.detect_s += time.perf_counter() - t0
                self.detected_frames += 1
            loaded[i] = LoadedFrame(frame, dets)
        return loaded

    def describe_window(self, problem: WindowProblem, sel: FrameSelection, start_ns: int, end_ns: int,
                        loaded: dict[int, LoadedFrame]) -> None:
        """Votes of the window's detections, then its fragments queued for description (the class
        each one's votes name so far goes with it)."""
        by_frame: dict[int, list[int]] = {}
        for j, i in enumerate(sel.assignment):
            if i >= 0:
                by_frame.setdefault(int(i), []).append(j)
        masks: dict[tuple[int, int], np.ndarray] = {}
        for i in sorted(loaded):
            self._vote(problem, i, loaded[i], masks)
        for i, cols in sorted(by_frame.items()):
            frame = loaded[i].frame
            for j in cols:
                fid = int(problem.fragment_ids[j])
                q = float(problem.quality[i, j])
                self.selections.append(SelectionRow(problem.window_index, frame.index, fid, q))
                geo = self.geometry.get(fid)
                mask = masks.get((i, j))
                item = DescribeItem(
                    image=frame.rgb, mask=self.get_mask(int(problem.obs_row[i, j])) if mask is None else mask,
                    size_xyz_m=None if geo is None else geo.size_xyz_m,
                    height_above_floor_m=None if geo is None else max(geo.bottom_m, 0.0),
                    centroid_xyz=None if geo is None else geo.centroid_xyz,
                    support=self._support(fid), class_name=self.class_of(fid))
                key = self.queue.submit(item)
                self._meta[key] = (fid, problem.window_index, start_ns, end_ns, frame.index, q, item.class_name)
                if item.class_name is not None and self._names_classes:
                    self._twin_of[self.queue.submit(replace(item, class_name=None))] = key
        self._collect(self.queue.flush())

    def _collect(self, results: list[Any]) -> None:
        if self.on_texts is not None and results:
            self.on_texts([t for r in results for t in self._texts_of(r)])
        for r in results:
            if r.key in self._twin_of:  # the class-free text of a classed item
                main = self._twin_of.pop(r.key)
                if main in self._rows:
                    self._rows.pop(main).match_text = r.text
                else:
                    self._class_free[main] = r.text
                continue
            fid, w, s, e, frame_index, q, cls = self._meta.pop(r.key)
            row = DescriptionRow(fid, w, s, e, frame_index, q, r.text, cls, self._class_free.pop(r.key, None))
            if cls is not None and self._names_classes and row.match_text is None:
                self._rows[r.key] = row
            self.descriptions.append(row)

    def _texts_of(self, result: Any) -> tuple[str, ...]:
        """The texts a description's result will most likely be embedded as: the text itself and,
        for a classed item, the text search compares (its class's other names appended)."""
        if result.key in self._twin_of:
            return (result.text,)
        cls = self._meta[result.key][6]
        return (embedding_text(result.text, cls), result.text) if cls else (result.text,)

    def finish(self) -> list[DescriptionRow]:
        """Describe what is pending; descriptions made before a fragment's class was known get it
        now (attribute descriptions name it as their noun), so their embeddings see it. Every
        row's ``match_text`` is its text without the class: reconciliation compares those, since
        the class already enters it through the votes, and two looks of one object, one named
        and one not, must not read as two things."""
        self._collect(self.queue.flush(force=True))
        for d in self.descriptions:
            if d.match_text is None:
                d.match_text = d.text
            if d.class_name is None:
                d.class_name = self.class_of(d.fragment_id)
                if d.class_name is not None:
                    d.text = name_the_class(d.text, d.class_name)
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
