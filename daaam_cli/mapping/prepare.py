"""The map step's per-frame work that needs nothing of the tracks, and where it runs.

:class:`FramePreparer` segments a frame (in frame order: a segmenter may keep a floor
estimate), runs the detector on every n-th frame, lets the boxes guide the segments, lifts each
segment's mask to world voxels and makes the depth view kept for visibility;
:class:`~daaam_cli.mapping.pipeline.MapStep` does the rest (tracking, adding the voxels to the
tracks, integration). :func:`prepared_frames` runs the preparer in the calling thread or, with
two workers, in a child process that works ahead of the caller: the geometric segmenter is
mostly Python, so a thread would only contend for the GIL, while a process gives it a core of
its own. Frames go to the child and segments come back in the same order, so every result is
the one-worker result, byte for byte.
"""

from __future__ import annotations

import multiprocessing as mp
import queue
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from daaam_cli.core.types import RGBDFrame
from daaam_cli.mapping.detections import guide_segments, sure_detections
from daaam_cli.mapping.frame_ring import FrameReader, FrameRing
from daaam_cli.mapping.lift_mask import lift_mask
from daaam_cli.mapping.segment import Segment, make_segmenter
from daaam_cli.mapping.sightings import Sighting, sightings_of
from daaam_cli.mapping.stage_config import MapConfig
from daaam_cli.mapping.views import DepthView, make_view


@dataclass
class PreparedFrame:
    """What the preparer hands to :meth:`MapStep.consume` for one frame."""

    frame: RGBDFrame
    valid_px: int  # pixels with depth
    segments: list[Segment]
    guided: bool  # the detector was loaded when the frame was prepared
    dets: Any  # this frame's detections when the detector ran on it, else None
    view: DepthView
    ticks_s: dict[str, float]  # substage → seconds spent preparing
    detector_status: dict[str, Any]  # the preparer's detector status after this frame
    detector_classes: tuple[str, ...]
    floor_height_m: float | None  # the segmenter's running floor estimate, when it keeps one
    segmenter_up: tuple[float, ...] | None  # the segmenter's up direction, when it knows one
    sure: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))  # which of the latest boxes guided
    guide_counts: dict[str, int] = field(default_factory=dict)  # this frame's "frames", "split", "carved", "seeded"
    sightings: list[Sighting] = field(default_factory=list)  # its segments too small to track


def tracker_association(cfg: MapConfig) -> str:
    """``map.tracker.association`` with ``auto`` resolved (ground truth for the oracle segmenter)."""
    association = cfg.tracker.association
    if association == "auto":
        association = "ground_truth" if cfg.segmenter.name == "oracle" else "botsort"
    return association


class FramePreparer:
    """Segmenter and detector of a map step, with the frame counter the detector's rhythm uses.

    It also does the rest of a frame's work that needs nothing of the tracks: the detection boxes
    guide the segments (split, carve, seed; the latest boxes between detector frames), and every
    segment's mask is lifted to world voxels (:func:`~daaam_cli.mapping.lift_mask.lift_mask`, kept
    in ``Segment.lifted``), so with two workers the map's main process only tracks and integrates.
    """

    def __init__(self, cfg: MapConfig, up_world: tuple[float, ...] | None = None) -> None:
        import cv2

        cv2.setNumThreads(1)
        self.cfg = cfg
        self.up_world = None if up_world is None else tuple(float(v) for v in up_world)
        context: dict[str, Any] = {} if self.up_world is None else {"up_world": self.up_world}
        self.segmenter = make_segmenter(cfg.segmenter, **context)
        self.detector: Any = None
        self.detector_status: dict[str, Any] = {"ran": False, "reason": "map.detector.every_n_frames is 0"}
        if cfg.detector.every_n_frames > 0:  # loaded with the first frame that has segments (nothing to guide before)
            self.detector_status = {"ran": False, "reason": "no frame had segments"}
        self._count = 0
        # ground-truth segments are the whole truth: a seeded segment would have no ground-truth id
        self._seed_segments = tracker_association(cfg) != "ground_truth"
        self._last_dets: Any = None
        self._last_sure = np.zeros(0, bool)  # which of _last_dets guide the segments
        self._sure_boxes = (np.zeros((0, 4), np.float32), np.zeros(0, np.int64))  # ... as (boxes, class ids)
        self._colour_tick = -1  # the absence test's last period whose frame kept its colour

    def prepare(self, frame: RGBDFrame, detect: Callable[[np.ndarray], Any] | None = None) -> PreparedFrame:
        """``frame`` prepared. ``detect`` (rgb → (detections, seconds)), when given, runs this
        frame's detection instead of the detector in this thread (see :meth:`stream`)."""
        t = time.perf_counter()
        ticks: dict[str, float] = {}
        valid = int(np.count_nonzero(frame.depth_m > 0))
        segments = self.segmenter.segment(frame) if valid else []
        small = getattr(self.segmenter, "last_sightings", None) if valid and self.cfg.sightings.enabled else None
        sightings = sightings_of(frame, [s.mask for s in small]) if small else []
        ticks["segment"] = time.perf_counter() - t
        t = time.perf_counter()
        dets = None
        if segments and self.detector is None and self.detector_status.get("reason") == "no frame had segments":
            from daaam_cli.models.registry import load_detector

            self.detector, self.detector_status = load_detector(self.cfg.detector)
        guided = self.detector is not None
        if guided:
            ticks["detect"] = time.perf_counter() - t  # loading the detector, when it loaded now
            if self._detects(self._count):
                dets, detect_s = (detect or self._timed_detect)(frame.rgb)
                ticks["detect"] += detect_s  # the detection's own time, not a wait for it
            t = time.perf_counter()
            segments, counts = self._guide(frame, segments, dets)
            ticks["detect"] += time.perf_counter() - t
        else:
            counts = {}
        self._count += 1
        t = time.perf_counter()
        for seg in segments:
            x0, y0, x1, y1 = (int(v) for v in seg.box_xyxy)  # x1, y1 exclusive: as inclusive, one spare pixel
            seg.lifted = lift_mask(self.cfg.lift, seg.mask, frame, (x0, y0, x1, y1))
        ticks["lift"] = time.perf_counter() - t
        up = getattr(self.segmenter, "up_world", None)
        lc = self.cfg.lift
        colour_px = 0  # the first frame of each absence period keeps its colour (mapping.views)
        if lc.absence_colour_change > 0 and lc.absence_min_share > 0 and frame.rgb.ndim == 3:
            tick = int(frame.stamp_ns // max(1, int(lc.absence_every_s * 1e9)))
            if tick != self._colour_tick:
                self._colour_tick = tick
                colour_px = max(1, int(round(lc.absence_colour_block_px * frame.rgb.shape[1] / 640)))
        view = make_view(frame, colour_block_px=colour_px)
        return PreparedFrame(frame, valid, segments, guided, dets, view, ticks, dict(self.detector_status),
                             tuple(self.detector.classes) if self.detector is not None else (),
                             getattr(self.segmenter, "floor_height_m", None),
                             None if up is None else tuple(float(v) for v in up), self._last_sure.copy(), counts,
                             sightings)

    def _guide(self, frame: RGBDFrame, segments: list[Segment], dets: Any) -> tuple[list[Segment], dict[str, int]]:
        """The segments guided by the sure detection boxes: this frame's when the detector ran on
        it, else the latest (a few pixels off at most), so a carved or split object is segmented
        alike in every frame and tracked as one."""
        counts = {"frames": 0}
        if dets is not None:
            self._last_dets = dets
            self._last_sure = sure_detections(dets.boxes_xyxy, dets.class_ids, dets.scores, self._sure_boxes,
                                              self.cfg.detector)
            self._sure_boxes = (dets.boxes_xyxy[self._last_sure], dets.class_ids[self._last_sure])
            counts["frames"] = 1
        guide, sure = self._last_dets, self._last_sure
        if guide is not None and sure.any():
            segments, more = guide_segments(segments, frame.rgb, guide.boxes_xyxy[sure], guide.class_ids[sure],
                                            self.cfg.detector, frame.depth_m if self._seed_segments else None)
            counts.update(more)
        return segments, counts

    def _detects(self, count: int) -> bool:
        return count % self.cfg.detector.every_n_frames == 0

    def _timed_detect(self, rgb: np.ndarray) -> tuple[Any, float]:
        t = time.perf_counter()
        return self.detector.detect(rgb), time.perf_counter() - t

    def stream(self, frames: Iterable[RGBDFrame], ahead: int = 2) -> Iterator[PreparedFrame]:
        """:meth:`prepare` of every frame, in order, with each detection run in a thread of its
        own up to ``ahead`` frames before its frame is segmented: cv2's forward pass releases
        the GIL, so in the map's prepare process it overlaps the (mostly Python) segmenter and
        the process gets what the other one leaves of the second core. The results are
        :meth:`prepare`'s (one detector, used by that thread alone, in frame order)."""
        from concurrent.futures import ThreadPoolExecutor

        pool = ThreadPoolExecutor(1, thread_name_prefix="daaam-map-detect")
        pending: deque[list[Any]] = deque()  # [frame, its detection's future or None]
        source = iter(frames)
        try:
            while True:
                while len(pending) <= ahead and (frame := next(source, None)) is not None:
                    pending.append([frame, None])
                if not pending:
                    return
                if self.detector is not None:  # submitted in frame order, frames queued before it loaded too
                    for k, item in enumerate(pending):
                        if item[1] is None and self._detects(self._count + k):
                            item[1] = pool.submit(self._timed_detect, item[0].rgb)
                frame, future = pending.popleft()
                yield self.prepare(frame, (lambda _rgb, f=future: f.result()) if future is not None
                                   else (lambda rgb: pool.submit(self._timed_detect, rgb).result()))
        finally:
            pool.shutdown(wait=True, cancel_futures=True)


def map_workers(requested: int) -> int:
    """Workers for the map step: ``requested`` (``map.workers``), or for 0 the run's
    (``runtime.workers``, :func:`daaam_cli.core.workers.run_workers`)."""
    from daaam_cli.core.workers import run_workers

    return requested if requested > 0 else run_workers()


def prepared_frames(preparer: FramePreparer, frames: Iterable[RGBDFrame] | FrameFile, workers: int,
                    ahead: int = 4, on_started: Callable[[], Any] | None = None) -> Iterator[PreparedFrame]:
    """Every frame of ``frames`` prepared, in order. One worker: ``preparer`` in this thread.
    Two or more: a child process with a preparer of the same config (``preparer`` itself stays
    untouched) prepares up to ``ahead`` frames before the caller takes them; given a
    :class:`FrameFile` both processes decode it (1.3 ms a frame on the demo, where sending a
    640×480 frame back through the pipe cost the caller 4 ms), otherwise the frames are handed
    to it through shared memory (:mod:`daaam_cli.mapping.frame_ring`). An error in the child is
    raised here; leaving the loop early stops it. ``on_started()`` is called once the child has
    been started (one worker: at once), before the first frame is taken from ``frames``."""
    if workers <= 1:
        if on_started is not None:
            on_started()
        for frame in (frames.frames() if isinstance(frames, FrameFile) else frames):
            yield preparer.prepare(frame)
        return
    yield from _ChildPreparer(preparer.cfg, preparer.up_world, ahead).run(frames, on_started)


@dataclass(frozen=True)
class FrameFile:
    """Every ``stride``-th frame of an ingest ``frames.parquet``, decoded where it is read."""

    path: str
    stride: int = 1

    def frames(self) -> Iterator[RGBDFrame]:
        from pathlib import Path

        from daaam_cli.artifacts.frames import iter_frames

        return (f for f in iter_frames(Path(self.path)) if f.index % max(1, self.stride) == 0)


# -- the child process ----------------------------------------------------------------------------

_END = "end"


def _for_transfer(frame: RGBDFrame, cfg: MapConfig) -> RGBDFrame:
    """The frame without its ground-truth extras unless the oracle segmenter reads them."""
    return frame if cfg.segmenter.name == "oracle" or not frame.extras else replace(frame, extras={})


def _pack(prepared: PreparedFrame) -> tuple[Any, ...]:
    """A prepared frame without its frame, each mask cropped to its box (small to send)."""
    segments = []
    for s in prepared.segments:
        x0, y0, x1, y1 = (int(v) for v in s.box_xyxy)
        x0, y0 = max(x0, 0), max(y0, 0)
        crop = s.mask[y0:y1 + 1, x0:x1 + 1]
        if np.count_nonzero(crop) != s.area_px:  # a box that is not the mask's own: send all of it
            crop, x0, y0 = s.mask, 0, 0
        segments.append((np.ascontiguousarray(crop), s.mask.shape, (x0, y0), replace(s, mask=None)))
    return (prepared.frame.index, prepared.valid_px, segments, prepared.guided, prepared.dets, prepared.view,
            prepared.ticks_s, prepared.detector_status, prepared.detector_classes, prepared.floor_height_m,
            prepared.segmenter_up, prepared.sure, prepared.guide_counts, prepared.sightings)


def _unpack(packed: tuple[Any, ...], frame: RGBDFrame) -> PreparedFrame:
    index, valid, segments, guided, dets, view, ticks, status, classes, floor_h, up, sure, counts, seen = packed
    if index != frame.index:
        raise AssertionError(f"prepared frame {index} arrived for frame {frame.index}")  # a bug, never input
    full = []
    for crop, shape, (x0, y0), seg in segments:
        mask = np.zeros(shape, bool)
        mask[y0:y0 + crop.shape[0], x0:x0 + crop.shape[1]] = crop
        full.append(replace(seg, mask=mask))
    return PreparedFrame(frame, valid, full, guided, dets, view, ticks, status, classes, floor_h, up, sure, counts,
                         seen)


def _child_main(cfg: MapConfig, up_world: tuple[float, ...] | None, inbox: Any, outbox: Any,
                source: FrameFile | None) -> None:
    try:
        preparer = FramePreparer(cfg, up_world)
        if source is not None:  # decode here too: the caller reads its own copy (cheaper than sending it)
            for prepared in preparer.stream(source.frames()):
                outbox.put(_pack(prepared))
        else:
            # frames fed live (the realtime runner, `daaam run` mapping while it ingests) are not
            # waited for: each frame's detection overlaps its own segmentation only
            reader = FrameReader()
            try:
                for prepared in preparer.stream(map(reader.unpack, iter(inbox.get, None)), ahead=0):
                    outbox.put(_pack(prepared))
            finally:
                reader.close()
        outbox.put(_END)
    except BaseException as exc:  # noqa: BLE001 - everything goes back to the parent, which raises it
        outbox.put(("error", f"{type(exc).__name__}: {exc}", traceback.format_exc(), _picklable(exc)))


def _picklable(exc: BaseException) -> BaseException | None:
    import pickle

    try:
        pickle.loads(pickle.dumps(exc))
        return exc
    except Exception:  # noqa: BLE001
        return None


class _ChildPreparer:
    def __init__(self, cfg: MapConfig, up_world: tuple[float, ...] | None, ahead: int) -> None:
        self.cfg = cfg
        ctx = mp.get_context("spawn")  # fork would copy open3d's and torch's threads in whatever state
        self.inbox: Any = ctx.Queue(maxsize=max(1, ahead))
        self.outbox: Any = ctx.Queue(maxsize=max(1, ahead))  # bounded: the child never runs far ahead
        self.ctx, self.up_world = ctx, up_world
        self.sent: deque[RGBDFrame] = deque()
        self.lock = threading.Lock()
        self.stop = threading.Event()
        self.feed_error: list[BaseException] = []
        self.ring = FrameRing(slots=2 * max(1, ahead) + 4)  # frames sent to the child, through shared memory

    def _feed(self, frames: Iterable[RGBDFrame]) -> None:
        try:
            for frame in frames:  # decoding happens here, off the consuming thread
                with self.lock:
                    self.sent.append(frame)
                item = self.ring.pack(_for_transfer(frame, self.cfg), self.stop)
                while item is not None and not self.stop.is_set():
                    try:
                        self.inbox.put(item, timeout=0.1)
                        break
                    except queue.Full:
                        continue
                if self.stop.is_set():
                    return
        except BaseException as exc:  # noqa: BLE001 - raised in the consuming thread
            self.feed_error.append(exc)
        finally:
            if not self.stop.is_set():
                self.inbox.put(None)  # (read only when the child is fed frames)

    def _get(self) -> Any:
        while True:
            try:
                return self.outbox.get(timeout=0.5)
            except queue.Empty:
                if not self.proc.is_alive():
                    raise RuntimeError(f"the map's prepare process died (exit code {self.proc.exitcode})") from None

    def run(self, frames: Iterable[RGBDFrame] | FrameFile,
            on_started: Callable[[], Any] | None = None) -> Iterator[PreparedFrame]:
        source = frames if isinstance(frames, FrameFile) else None
        self.proc = self.ctx.Process(target=_child_main, args=(self.cfg, self.up_world, self.inbox, self.outbox, source),
                                     name="daaam-map-prepare", daemon=True)
        self.proc.start()
        if on_started is not None:
            on_started()
        feeder = threading.Thread(target=self._feed, args=(() if source else frames,), name="daaam-map-feed",
                                  daemon=True)
        feeder.start()
        local = source.frames() if source is not None else iter(())
        try:
            while True:
                item = self._get()
                if isinstance(item, str) and item == _END:
                    break
                if isinstance(item, tuple) and item and item[0] == "error":
                    _, message, trace, exc = item
                    if exc is not None:
                        raise exc
                    raise RuntimeError(f"in the map's prepare process: {message}\n{trace}")
                if source is not None:
                    frame = next(local)
                else:
                    with self.lock:
                        frame = self.sent.popleft()
                    self.ring.release()  # the child has read it: its slot may take a later frame
                yield _unpack(item, frame)
            if self.feed_error:
                raise self.feed_error[0]
        finally:
            self.stop.set()
            feeder.join()
            self.proc.join(timeout=5.0)  # it has sent its end, or the caller stopped early
            if self.proc.is_alive():
                self.proc.terminate()
                self.proc.join()
            for q in (self.inbox, self.outbox):
                q.cancel_join_thread()
                q.close()
            self.ring.close()
