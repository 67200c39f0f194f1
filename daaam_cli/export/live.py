"""A live view of the growing graph while the realtime mode runs: Foxglove WebSocket or Rerun viewer.

The mapper hands the view what it already has (the camera pose of every mapped frame, the live
tracks' boxes when a window closes, descriptions as they arrive) through :class:`ViewFeed`: a
mailbox that keeps only the latest camera pose and the latest state of each object, read by a
view thread. Posting never blocks and never waits for the viewer, so a slow viewer drops view
updates, never frames. When the run ends, the final scene graph replaces the live objects.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from daaam_cli.errors import ConfigError
from daaam_cli.export.scene import PALETTE, ObjectView, SceneView

VIEWS = ("foxglove", "rerun")


class LiveSink(Protocol):
    """Where view updates go: a Foxglove server, a Rerun viewer. Times are seconds from the
    recording's start, ``origin_ns`` on its clock."""

    origin_ns: int

    def camera(self, t_s: float, T_world_cam: np.ndarray) -> None: ...

    def objects(self, t_s: float, objects: list[ObjectView], removed: list[int]) -> None: ...

    def scene(self, view: SceneView) -> None: ...

    def close(self) -> None: ...


@dataclass
class ViewOptions:
    kind: str
    host: str = "127.0.0.1"
    port: int = 8765  # foxglove: the WebSocket port (0 = any free one)
    url: str | None = None  # rerun: a viewer's gRPC URL to connect to (default: spawn a viewer)


class FoxgloveSink:
    """The growing graph on a Foxglove WebSocket server (``ws://HOST:PORT``), in the export's topics."""

    def __init__(self, opts: ViewOptions):
        from daaam_cli.export import foxglove_mcap as fx

        fg = fx.import_foxglove()
        self.fx = fx
        self.context = fg.Context()
        try:
            self.server = fg.start_server(name="daaam", host=opts.host, port=opts.port, context=self.context)
        except Exception as exc:  # the SDK raises RuntimeError("FoxgloveError: Failed to bind port: …")
            raise ConfigError(f"cannot serve the Foxglove view on {opts.host}:{opts.port}: "
                              f"{str(exc).removeprefix('FoxgloveError: ')}") from None
        self.port = int(self.server.port)
        self.m = fg.messages
        self.channels = fx.Channels(self.context)
        self.origin_ns = 0  # the recording's first stamp, set by the runner at its first frame
        self.up = np.array([0.0, 0.0, 1.0])

    def _ns(self, t_s: float) -> int:
        return max(self.origin_ns + int(round(t_s * 1e9)), 0)

    def camera(self, t_s: float, T_world_cam: np.ndarray) -> None:
        self.channels.tf.log(self.fx.camera_transform(T_world_cam, self._ns(t_s)), log_time=self._ns(t_s))

    def objects(self, t_s: float, objects: list[ObjectView], removed: list[int]) -> None:
        ns = self._ns(t_s)
        update = self.m.SceneUpdate(deletions=[self.fx.delete_entity(f"object/{i}", ns) for i in removed],
                               entities=[self.fx.object_entity(o, o.center_xyz, ns, self.up) for o in objects])
        self.channels.scene["objects"].log(update, log_time=ns)

    def scene(self, view: SceneView) -> None:
        m = self.m
        self.up = view.up_world
        ns = self._ns(view.span_s[1])
        all_gone = m.SceneUpdate(deletions=[m.SceneEntityDeletion(timestamp=self.fx.stamp(ns),
                                                                  type=m.SceneEntityDeletionType.All)])
        self.channels.scene["objects"].log(all_gone, log_time=ns)
        self.channels.scene["objects"].log(m.SceneUpdate(entities=[
            self.fx.object_entity(o, o.center_xyz, ns, view.up_world) for o in view.objects]), log_time=ns)
        self.channels.scene["places"].log(self.fx.places_update(view, ns), log_time=ns)
        self.channels.scene["regions"].log(self.fx.regions_update(view, ns), log_time=ns)
        if len(view.T_world_cam) > 1:
            self.channels.scene["trajectory"].log(self.fx.trajectory_update(view.T_world_cam[:, :3, 3], ns),
                                                  log_time=ns)

    def close(self) -> None:
        self.server.stop()


class RerunSink:
    """The growing graph in a Rerun viewer: a spawned one, or one listening at ``url`` (gRPC)."""

    def __init__(self, opts: ViewOptions, name: str = "daaam-live"):
        from daaam_cli.export import rerun_rrd as rx

        rx.import_rerun()
        self.rx = rx
        self.rec = rx.new_recording(name)
        try:
            if opts.url:
                self.rec.connect_grpc(opts.url)
            else:
                self.rec.spawn(connect=True)
        except Exception as exc:
            where = opts.url or "a spawned viewer (is the `rerun` viewer installed, and is there a display?)"
            raise ConfigError(f"cannot reach the Rerun view at {where}: {exc}") from None
        self.origin_ns = 0

    def camera(self, t_s: float, T_world_cam: np.ndarray) -> None:
        self.rx.log_camera(self.rec, np.array([t_s]), T_world_cam[None])

    def objects(self, t_s: float, objects: list[ObjectView], removed: list[int]) -> None:
        import rerun as rr

        self.rec.set_time(self.rx.TIMELINE, duration=t_s)
        for o in objects:
            self.rec.log(f"world/objects/{o.id}", self.rx.box(rr, o, o.center_xyz))
        for i in removed:
            self.rec.log(f"world/objects/{i}", rr.Clear(recursive=True))

    def scene(self, view: SceneView) -> None:
        import rerun as rr

        self.rec.set_time(self.rx.TIMELINE, duration=view.span_s[1])
        self.rec.log("world/objects", rr.Clear(recursive=True))  # the live tracks make way for the graph
        self.rec.reset_time()
        self.rx.log_scene(self.rec, view)

    def close(self) -> None:
        self.rec.flush()
        self.rec.disconnect()


def check_view(kind: str | None) -> None:
    """Refuse an unknown view name at once (before a server or a run starts)."""
    if kind is not None and kind not in VIEWS:
        raise ConfigError(f"unknown view {kind!r}; choose from {', '.join(VIEWS)}")


def open_sink(opts: ViewOptions) -> LiveSink:
    """The sink of ``opts.kind``, started (a bad kind, a busy port or a missing extra: ConfigError)."""
    check_view(opts.kind)
    return FoxgloveSink(opts) if opts.kind == "foxglove" else RerunSink(opts)


class ViewFeed:
    """The mapper's side of the view: non-blocking posts, read by the view thread at ``max_rate_hz``.

    Only the latest camera pose and the latest state of each object are kept, so the view never
    holds the mapper back and never falls behind it: updates it cannot draw in time are dropped.
    """

    def __init__(self, sink: LiveSink, max_rate_hz: float = 30.0):
        self.sink = sink
        self.period_s = 1.0 / max(max_rate_hz, 1e-3)
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._camera: tuple[float, np.ndarray] | None = None
        self._known: dict[int, ObjectView] = {}  # every live object's latest state
        self._dirty: set[int] = set()  # changed since the view last drew them
        self._removed: set[int] = set()
        self._t_s = 0.0
        self._stop = False
        self.posted = 0
        self.published = 0
        self.errors: list[BaseException] = []
        self._thread = threading.Thread(target=self._loop, name="daaam-view", daemon=True)
        self._thread.start()

    # mapper / describer threads ---------------------------------------------------------------
    def post_camera(self, t_s: float, T_world_cam: np.ndarray) -> None:
        with self._lock:
            self._camera = (t_s, T_world_cam)
            self._t_s = max(self._t_s, t_s)
            self.posted += 1
        self._wake.set()

    def post_objects(self, t_s: float, objects: list[ObjectView], removed: tuple[int, ...] = ()) -> None:
        with self._lock:
            for o in objects:
                old = self._known.get(o.id)
                if old is not None and not o.description:  # a new box keeps the description it had
                    o.label, o.description = old.label, old.description
                self._known[o.id] = o
                self._dirty.add(o.id)
                self._removed.discard(o.id)
            for i in removed:
                if self._known.pop(i, None) is not None:
                    self._removed.add(i)
                self._dirty.discard(i)
            self._t_s = max(self._t_s, t_s)
            self.posted += 1
        self._wake.set()

    def relabel(self, labels: dict[int, tuple[str, str]]) -> None:
        """New descriptions for live objects: id → (label, description); the box stays where it is."""
        with self._lock:
            for i, (label, description) in labels.items():
                o = self._known.get(i)
                if o is not None:
                    o.label, o.description = label, description
                    self._dirty.add(i)
            self.posted += 1
        self._wake.set()

    # the view thread --------------------------------------------------------------------------
    def _take(self) -> tuple[Any, list[ObjectView], list[int], float]:
        with self._lock:
            camera, self._camera = self._camera, None
            objects = [self._known[i] for i in sorted(self._dirty)]
            removed = sorted(self._removed)
            self._dirty, self._removed = set(), set()
            return camera, objects, removed, self._t_s

    def _loop(self) -> None:
        while True:
            self._wake.wait()
            self._wake.clear()
            with self._lock:
                stopping = self._stop  # set by finish() before its last wake: this pass drains everything
            t = time.perf_counter()
            camera, objects, removed, t_s = self._take()
            try:
                if camera is not None:
                    self.sink.camera(*camera)
                if objects or removed:
                    self.sink.objects(t_s, objects, removed)
                self.published += int(camera is not None) + int(bool(objects or removed))
            except BaseException as exc:  # a viewer that went away must not stop the run
                self.errors.append(exc)
            if stopping:
                return
            time.sleep(max(0.0, self.period_s - (time.perf_counter() - t)))

    def finish(self, view: SceneView | None) -> None:
        """Drain, show the final graph, stop the thread and the sink (once; later calls do nothing)."""
        with self._lock:
            if self._stop:
                return
            self._stop = True
        self._wake.set()
        self._thread.join()
        try:
            if view is not None:
                self.sink.scene(view)
        finally:
            self.sink.close()


def live_object(track_id: int, lo_xyz: np.ndarray, hi_xyz: np.ndarray, t_s: float, label: str = "",
                description: str = "") -> ObjectView:
    """A live track drawn like an object (its box so far, its latest description if any)."""
    lo, hi = np.asarray(lo_xyz, np.float64), np.asarray(hi_xyz, np.float64)
    return ObjectView(int(track_id), label or f"track {track_id}", description, None, (lo + hi) / 2, (hi - lo) / 2,
                      [(t_s, t_s)], PALETTE[int(track_id) % len(PALETTE)])
