"""Frames handed from ingest, as it writes them, to a map stage that runs alongside it.

``daaam run`` with two map workers maps while it ingests (:func:`daaam_cli.batch.run_pipeline`):
ingest runs in a thread and puts every frame it writes to ``frames.parquet`` here, decoded;
the map stage takes them in order from :meth:`IngestFeed.frames`. They are the frames the map
would read back from the file, so the artifacts are those of the two stages run one after the
other. Poses estimated by ingest are final only once every frame is tracked (loop closure),
so then the feed declines (:meth:`open` returns False) and the map waits for the file.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Iterator
from typing import Any

from daaam_cli.core.types import RGBDFrame

_END = object()


class IngestStopped(Exception):
    """Raised inside ingest when its consumer stopped (the run was interrupted)."""


class IngestFeed:
    """One ingest thread puts (:meth:`open`, :meth:`put`, :meth:`close_frames`, :meth:`end`),
    one map thread takes (:meth:`wait_open`, :meth:`frames`, :meth:`wait_done`)."""

    def __init__(self, max_frames: int = 8) -> None:
        self._queue: queue.Queue[Any] = queue.Queue(maxsize=max(1, max_frames))
        self._opened = threading.Event()
        self._ended = threading.Event()
        self._stop = threading.Event()
        self._detached = threading.Event()
        self.streaming = False
        self.extra: dict[str, Any] = {}  # what frames.parquet's header will hold (up_world, platform, …)
        self.fingerprint: str | None = None  # the ingest stage's
        self.outcome: Any = None
        self.error: BaseException | None = None
        self._end_put = False

    # -- the ingest side ------------------------------------------------------------------------
    def open(self, extra: dict[str, Any], has_poses: bool, fingerprint: str) -> bool:
        """Ingest has opened its source: whether the frames come here (only with given poses)."""
        self.extra, self.fingerprint = dict(extra), fingerprint
        self.streaming = bool(has_poses)
        self._opened.set()
        return self.streaming

    def put(self, frame: Any, index: int) -> None:
        """A frame ingest wrote (an :class:`~daaam_cli.artifacts.frames.EncodedFrame`), decoded here,
        in ingest's thread (image decoding releases the GIL)."""
        from daaam_cli.artifacts.frames import decode_encoded

        if self._detached.is_set():
            return
        item = decode_encoded(frame, index)
        while True:
            if self._stop.is_set():
                raise IngestStopped("the run was stopped")
            if self._detached.is_set():
                return
            try:
                self._queue.put(item, timeout=0.1)
                return
            except queue.Full:
                continue

    def close_frames(self) -> None:
        """Every frame is in (ingest still finishes its file)."""
        self._put_end()

    def end(self, outcome: Any = None, error: BaseException | None = None) -> None:
        """Ingest has returned (``outcome``) or failed (``error``)."""
        self.outcome, self.error = outcome, error
        self._opened.set()
        self._ended.set()
        self._put_end()

    def _put_end(self) -> None:
        while not (self._end_put or self._stop.is_set() or self._detached.is_set()):
            try:
                self._queue.put(_END, timeout=0.1)
                self._end_put = True
            except queue.Full:
                continue

    # -- the map side ---------------------------------------------------------------------------
    def wait_open(self) -> bool:
        """Wait until ingest has opened its source or ended: whether frames will stream."""
        while not self._opened.wait(0.2):
            pass
        return self.streaming and self.error is None

    def frames(self, stride: int = 1) -> Iterator[RGBDFrame]:
        """Every ``stride``-th frame, in order, until ingest has put its last one (its error, if it
        failed, is raised here)."""
        while True:
            try:
                item = self._queue.get(timeout=0.2)
            except queue.Empty:
                if self._ended.is_set() and self._queue.empty():
                    item = _END
                else:
                    continue
            if item is _END:
                if self.error is not None:
                    raise self.error
                return
            if item.index % max(1, stride) == 0:
                yield item

    def wait_done(self) -> Any:
        """Wait for ingest to end: its outcome, or its error raised."""
        while not self._ended.wait(0.2):
            pass
        if self.error is not None:
            raise self.error
        return self.outcome

    def stop(self) -> None:
        """Stop ingest at its next frame (it fails with :class:`IngestStopped`)."""
        self._stop.set()

    def detach(self) -> None:
        """Let ingest run to its end without handing frames over (the map no longer takes them)."""
        self._detached.set()
        while True:
            try:
                self._queue.get_nowait()
            except queue.Empty:
                return
