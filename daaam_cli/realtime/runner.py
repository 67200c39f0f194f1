"""The realtime runner: the batch stages' step functions chained through bounded queues.

Three threads (and a process with two map workers), as in the paper's system (§3A–C, §4.4):

* **sensor** — the ingest stage itself (``run_ingest`` with a per-frame hook): every frame
  is written to ``frames.parquet`` as in batch, decoded, and released at its recording time
  (``speed`` × real time) into a bounded queue. When the mapper falls behind and the queue
  is full the frame is dropped (``on_overrun="drop"``, what a live sensor does) or the
  sensor waits (``"wait"``).
* **map** — :class:`~daaam_cli.mapping.pipeline.MapStep` per frame (with ``map.workers``
  2, a child process segments the next frames while this thread tracks and integrates); when a window of
  ``describe.window_frames`` frames closes, its observations, frames and the current 3D
  context of its tracks go to the describe queue.
* **describe** — :class:`~daaam_cli.describe.pipeline.DescribeStep` per window (frame
  selection + batched captioning), concurrently with mapping.

At the end the same artifact writers as the batch stages write ``map/`` and ``describe/``
(track ids of the live windows mapped to the final fragment ids), and the optimize,
cluster and export stages run as in batch. The ledger records every stage, so any stage can
be rerun in batch afterwards.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

_DONE = object()


@dataclass
class RealtimeReport:
    frames_in: int = 0
    frames_mapped: int = 0
    frames_dropped: int = 0
    sensor_rate_hz: float = 0.0  # the recording's own frame rate
    replay_rate_hz: float = 0.0  # frames per second of wall time actually delivered (≈ sensor rate × speed)
    map_rate_hz: float = 0.0
    wall_s: float = 0.0
    recording_s: float = 0.0
    windows: int = 0
    window_latency_s: list[float] = field(default_factory=list)  # window closed → its fragments queued/described
    map_ms: list[float] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        lat = np.asarray(self.window_latency_s) if self.window_latency_s else np.zeros(1)
        mp = np.asarray(self.map_ms) if self.map_ms else np.zeros(1)
        return {
            "frames_in": self.frames_in, "frames_mapped": self.frames_mapped, "frames_dropped": self.frames_dropped,
            "sensor_rate_hz": round(self.sensor_rate_hz, 2), "replay_rate_hz": round(self.replay_rate_hz, 2),
            "map_rate_hz": round(self.map_rate_hz, 2),
            "recording_s": round(self.recording_s, 2), "wall_s": round(self.wall_s, 2),
            "realtime_factor": round(self.recording_s / self.wall_s, 3) if self.wall_s else None,
            "windows": self.windows,
            "window_latency_s_median": round(float(np.median(lat)), 3),
            "window_latency_s_max": round(float(lat.max()), 3),
            "map_ms_per_frame_median": round(float(np.median(mp)), 2),
            "map_ms_per_frame_p95": round(float(np.percentile(mp, 95)), 2),
        }


@dataclass
class _Window:
    index: int
    problem: Any
    frames: dict[int, Any]
    rows: list[Any]
    geometry: dict[int, Any]
    start_ns: int
    end_ns: int
    closed_at: float


def _window_problem(step: Any, w: int, start: int, stop: int, cfg: Any, size_wh: tuple[int, int]) -> tuple[Any, list]:
    """The window's frame-selection problem over live tracks (track id stands in for the fragment id)."""
    from daaam_cli.describe.windows import build_window

    rows = [r for r in step.rows if start <= r.frame_index < stop]
    counts: dict[int, int] = {}
    for r in step.rows:
        counts[r.track_id] = counts.get(r.track_id, 0) + 1
    min_obs = cfg.map.tracker.min_obs_per_track
    frame_index = np.asarray([r.frame_index for r in rows], dtype=np.int64)
    track = np.asarray([r.track_id if counts[r.track_id] >= min_obs else -1 for r in rows], dtype=np.int64)
    boxes = np.asarray([r.box_xyxy for r in rows], dtype=np.float64).reshape(-1, 4)
    area = np.asarray([r.area_px for r in rows], dtype=np.float64)
    problem = build_window(w, start, stop, frame_index, track, boxes, area, size_wh, cfg.describe.alpha,
                           cfg.describe.min_area_px, cfg.describe.min_obs_in_window)
    return problem, rows


def _live_geometry(step: Any, track_ids: np.ndarray, up: np.ndarray,
                   boxes: dict[int, tuple[np.ndarray, np.ndarray]] | None = None) -> dict[int, Any]:
    """Each live track's geometry for the describer; with ``boxes``, also its world box (the
    geometry's gravity-aligned box turned back into the world: no second pass over the points)."""
    from daaam_cli.core.geometry import box_corners
    from daaam_cli.describe.context import align_to_up, fragment_geometry

    R = align_to_up(up)
    pts = {int(t): step.lifter.current_points(step.resolve_track(int(t))) for t in track_ids}  # joined: its object's
    floor_h = step.floor_height_m
    if floor_h is None:
        lows = [float((p @ up).min()) for p in pts.values() if len(p)]
        floor_h = min(lows) if lows else 0.0
    geometry = {t: fragment_geometry(p, p.mean(axis=0) if len(p) else np.zeros(3), R, float(floor_h))
                for t, p in pts.items()}
    if boxes is not None:
        for t, g in geometry.items():
            if not len(pts[t]):
                continue
            corners = box_corners([*g.footprint_min, g.bottom_m + floor_h],
                                  [*g.footprint_max, g.top_m + floor_h]) @ R  # aligned → world (R: a rotation)
            boxes[t] = (corners.min(axis=0), corners.max(axis=0))
    return geometry


def run_realtime(src: Path, out: Path, cfg: Any, speed: float = 1.0, on_overrun: str = "drop",
                 queue_frames: int = 8, force: bool = False, view: Any = None) -> dict[str, Any]:
    """Run everything with mapping and description concurrent with a sensor-rate replay.

    ``view``: a started :class:`~daaam_cli.export.live.ViewFeed` that shows the growing graph
    (camera per frame, tracks per window, descriptions as they come, the final graph at the end);
    it is stopped however the run ends.
    """
    try:
        return _run_realtime(src, out, cfg, speed, on_overrun, queue_frames, view)
    finally:
        if view is not None:
            view.finish(None)  # a no-op once the final graph was shown


def _run_realtime(src: Path, out: Path, cfg: Any, speed: float, on_overrun: str, queue_frames: int,
                  view: Any) -> dict[str, Any]:
    from daaam_cli.artifacts import frames as frames_artifact
    from daaam_cli.artifacts import layout
    from daaam_cli.artifacts import map_tables as mt
    from daaam_cli.artifacts.run_dir import RunDir
    from daaam_cli.core.config_fields import config_hash
    from daaam_cli.core.workers import set_workers
    from daaam_cli.describe import stage as ds
    from daaam_cli.describe.pipeline import DescribeStep
    from daaam_cli.errors import ConfigError, InputError
    from daaam_cli.ingest.stage import run_ingest
    from daaam_cli.mapping import stage as ms
    from daaam_cli.mapping.pipeline import MapStep
    from daaam_cli.mapping.prepare import map_workers, prepared_frames

    set_workers(cfg.runtime.workers)
    if speed <= 0:
        raise ConfigError(f"--speed must be > 0, found {speed}")
    if on_overrun not in ("drop", "wait"):
        raise ConfigError(f"--on-overrun must be 'drop' or 'wait', found {on_overrun!r}")
    report = RealtimeReport()
    frames_q: queue.Queue[Any] = queue.Queue(maxsize=max(1, queue_frames))
    windows_q: queue.Queue[Any] = queue.Queue(maxsize=2)
    errors: list[BaseException] = []
    state: dict[str, Any] = {}
    W = max(1, cfg.describe.window_frames)
    t_start = time.perf_counter()
    clock: dict[str, float] = {}

    def on_frame(encoded: Any, index: int) -> None:  # sensor thread (inside the ingest stage)
        if errors:
            raise InputError("realtime run stopped: a worker failed")
        if "t0" not in clock:
            clock["t0"], clock["stamp0"] = time.perf_counter(), encoded.stamp_ns
        due = clock["t0"] + (encoded.stamp_ns - clock["stamp0"]) / 1e9 / speed
        delay = due - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        report.frames_in += 1
        report.recording_s = (encoded.stamp_ns - clock["stamp0"]) / 1e9
        clock["last"] = time.perf_counter()
        frame = frames_artifact.decode_encoded(encoded, index)
        if on_overrun == "wait":
            frames_q.put(frame)
        else:
            try:
                frames_q.put_nowait(frame)
            except queue.Full:
                report.frames_dropped += 1

    def incoming() -> Iterator[Any]:
        while (frame := frames_q.get()) is not _DONE:
            yield frame

    def mapper() -> None:
        try:
            held: dict[int, Any] = {}
            current = 0
            # made (and with two workers the prepare process started) before the sensor's first
            # frame: a map that starts up while the frames come in drops the first second of them
            up = state.get("up_world")
            step = MapStep(cfg.map, None if up is None else np.asarray(up, dtype=np.float64),
                           state.get("platform"), spill_dir=Path(out) / layout.MAP_SPILL_DIR)
            size_wh: tuple[int, int] | None = None
            # with two workers the next frames are segmented while this one is tracked and integrated
            for prepared in prepared_frames(step.preparer, incoming(), map_workers(cfg.map.workers),
                                            on_started=mapper_ready.set):
                frame = prepared.frame
                if size_wh is None:
                    state["step"] = step
                    size_wh = (frame.intrinsics.width, frame.intrinsics.height)
                w = frame.index // W
                if w != current:
                    emit(step, current, held, size_wh)
                    held, current = {}, w
                t = time.perf_counter()
                step.consume(prepared)
                report.map_ms.append((time.perf_counter() - t + sum(prepared.ticks_s.values())) * 1e3)
                report.frames_mapped += 1
                held[frame.index] = frame
                if view is not None:
                    if "origin_ns" not in state:
                        state["origin_ns"] = view.sink.origin_ns = frame.stamp_ns
                    view.post_camera((frame.stamp_ns - state["origin_ns"]) / 1e9, frame.T_world_cam)
            if held:
                emit(step, current, held, size_wh)
        except BaseException as exc:  # surfaced by the main thread
            errors.append(exc)
        finally:
            mapper_ready.set()
            windows_q.put(_DONE)

    def emit(step: Any, w: int, held: dict[int, Any], size_wh: tuple[int, int]) -> None:
        problem, rows = _window_problem(step, w, w * W, (w + 1) * W, cfg, size_wh)
        if problem.visible.size == 0:
            return
        up = state.get("up_world")
        if up is None:
            up = step.segmenter_up
        up = np.asarray([0.0, 0.0, 1.0] if up is None else up, dtype=np.float64)
        boxes: dict[int, tuple[np.ndarray, np.ndarray]] | None = {} if view is not None else None
        geometry = _live_geometry(step, problem.fragment_ids, up, boxes)
        stamps = [f.stamp_ns for f in held.values()]
        if view is not None and boxes:
            from daaam_cli.export.live import live_object

            t_s = (max(stamps) - state.get("origin_ns", min(stamps))) / 1e9
            view.post_objects(t_s, [live_object(t, lo, hi, t_s) for t, (lo, hi) in boxes.items()])
        frames = {i: held[i] for i in problem.frame_indices.tolist() if i in held}
        windows_q.put(_Window(w, problem, frames, rows, geometry, min(stamps), max(stamps), time.perf_counter()))

    def describer() -> None:
        try:
            dstep: DescribeStep | None = None
            while True:
                item = windows_q.get()
                if item is _DONE:
                    break
                rows = item.rows
                size = next(iter(item.frames.values())).depth_m.shape if item.frames else (0, 0)

                def get_mask(row: int, rows: list = rows, size: tuple = size) -> np.ndarray:
                    r = rows[row]
                    return mt.decode_mask(r.mask_box, r.mask_png, size[0], size[1])

                if dstep is None:
                    dstep = DescribeStep(cfg.describe, item.frames.__getitem__, get_mask, item.geometry)
                    state["dstep"] = dstep
                else:
                    dstep.get_frame, dstep.get_mask = item.frames.__getitem__, get_mask
                    dstep.set_geometry(item.geometry)
                described = len(dstep.descriptions)
                dstep.window(item.problem, item.start_ns, item.end_ns)
                if view is not None:
                    from daaam_cli.export.labels import noun_phrase

                    view.relabel({d.fragment_id: (d.class_name or noun_phrase(d.text), d.text)
                                  for d in dstep.descriptions[described:]})
                report.windows += 1
                report.window_latency_s.append(time.perf_counter() - item.closed_at)
            if dstep is not None:
                dstep.finish()
        except BaseException as exc:
            errors.append(exc)

    threads = [threading.Thread(target=mapper, name="daaam-map", daemon=True),
               threading.Thread(target=describer, name="daaam-describe", daemon=True)]
    run = RunDir(out)
    # up_world is known from the source only once ingest opened it; take it from the first frame's source info
    from daaam_cli.sources.registry import open_source

    source_info = open_source(Path(src), cfg.ingest).info
    state["up_world"] = source_info.up_world
    state["platform"] = source_info.platform
    from daaam_cli.models.embedder_process import text_embedder_ahead

    text_embedder, _ = text_embedder_ahead(cfg.describe.embedder)  # ready when the last window is described
    mapper_ready = threading.Event()
    for t in threads:
        t.start()
    while not mapper_ready.wait(0.1):  # the sensor starts once the map takes frames
        pass
    try:
        ingest = run_ingest(Path(src), Path(out), cfg, force=True, on_frame=on_frame)
    finally:
        frames_q.put(_DONE)
        for t in threads:
            t.join()
    if errors:
        raise errors[0]
    step = state.get("step")
    if step is None:
        raise InputError(f"'{src}': no frame reached the mapper")
    report.wall_s = time.perf_counter() - t_start
    report.sensor_rate_hz = (report.frames_in - 1) / report.recording_s if report.recording_s else 0.0
    replay_s = clock.get("last", 0.0) - clock.get("t0", 0.0)
    report.replay_rate_hz = (report.frames_in - 1) / replay_s if replay_s > 0 else 0.0
    report.map_rate_hz = report.frames_mapped / report.wall_s if report.wall_s else 0.0

    # -- end of the stream: the batch stages' writers and the end-of-run stages ------------------
    ingest_fp = run.stage_record("ingest")["fingerprint"]
    map_fp = ms.map_fingerprint(cfg, ingest_fp, 0)
    result = step.finish()
    frames_info = frames_artifact.frames_info(run / layout.FRAMES)
    map_summary = run.run_stage("map", map_fp, ms.OUTPUTS, lambda: {
        **ms.write_map_artifacts(run, result, config_hash(cfg.map), frames_info.up_world,
                                 run_facts={"workers": map_workers(cfg.map.workers)}),
        "realtime": True}, force=True)
    dstep = state.get("dstep")
    descriptions = []
    if dstep is not None:
        for d in dstep.descriptions:
            fid = result.track_to_fragment.get(step.resolve_track(d.fragment_id))
            if fid is not None:
                d.fragment_id = fid
                descriptions.append(d)
        for s in dstep.selections:
            s.fragment_id = result.track_to_fragment.get(step.resolve_track(s.fragment_id), -1)
        dstep.selections = [s for s in dstep.selections if s.fragment_id >= 0]
        for v in dstep.class_votes:
            v.fragment_id = result.track_to_fragment.get(step.resolve_track(v.fragment_id), -1)
        dstep.class_votes = [v for v in dstep.class_votes if v.fragment_id >= 0]
    else:
        dstep = DescribeStep(cfg.describe, lambda i: None, lambda r: None, {},  # type: ignore[arg-type,return-value]
                             detector_status={"ran": False, "reason": "no window reached the describer"})

    def describe_body() -> dict[str, Any]:
        m = ds.load_map(run)
        obs = m["obs"]
        obs_frame = np.asarray(obs.column("frame_index").to_pylist())
        obs_frag = np.asarray(obs.column("fragment_id").to_pylist())
        intrinsics = frames_artifact.FrameReader(run / layout.FRAMES).intrinsics()

        def mask_of(d: Any) -> np.ndarray:
            row = int(np.flatnonzero((obs_frame == d.frame_index) & (obs_frag == d.fragment_id))[0])
            return mt.decode_mask(obs.column("mask_box")[row].as_py(), obs.column("mask_png")[row].as_py(),
                                  intrinsics.height, intrinsics.width)

        return {**ds.describe_and_write(run, cfg, config_hash(cfg.describe), dstep, descriptions, mask_of,
                                        t_start, m, text_embedder), "realtime": True}

    run.run_stage("describe", ds.describe_fingerprint(cfg, map_fp), ds.OUTPUTS, describe_body, force=True)
    from daaam_cli.batch import stage_runner

    outcomes = {"ingest": ingest, "map": map_summary}
    for name in ("optimize", "cluster", "export"):
        outcomes[name] = stage_runner(name)(Path(out), cfg, force=True)
    if view is not None:
        from daaam_cli.artifacts.scene_graph_io import load_scene_graph
        from daaam_cli.export.scene import build_scene

        view.finish(build_scene(run.path, load_scene_graph(run.path), 0, cfg.export.viewer_max_triangles))
    summary = {"realtime": report.to_dict(), "stages": {k: v.result for k, v in outcomes.items()}}
    if view is not None:
        summary["view"] = {"updates_posted": view.posted, "updates_published": view.published,
                           "errors": [str(e) for e in view.errors[:5]]}
    from daaam_cli.artifacts.atomic import write_json_atomic

    write_json_atomic(run / "realtime.json", summary)
    return summary
