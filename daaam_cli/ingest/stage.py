"""Wiring of the ingest stage: source → per-frame checks → ``frames.parquet`` + summary."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any

from daaam_cli.artifacts import frames as frames_artifact
from daaam_cli.artifacts import layout
from daaam_cli.artifacts.atomic import write_json_atomic
from daaam_cli.artifacts.run_dir import RunDir, StageOutcome, file_fingerprint, fingerprint_of
from daaam_cli.core.config_fields import config_hash, to_dict
from daaam_cli.errors import InputError
from daaam_cli.ingest.feed import IngestFeed


class StampChecker:
    """Per-frame step: refuse non-monotonic stamps (a sign of a broken recording)."""

    def __init__(self, source_path: Path):
        self.source_path = source_path
        self.last_ns: int | None = None

    def __call__(self, frame: frames_artifact.EncodedFrame) -> None:
        if self.last_ns is not None and frame.stamp_ns <= self.last_ns:
            raise InputError(
                f"'{self.source_path}': frame stamps are not increasing "
                f"({frame.stamp_ns} ns after {self.last_ns} ns); the recording's time stamps are broken"
            )
        self.last_ns = frame.stamp_ns


def _pose_mode(cfg: Any) -> str:
    from daaam_cli.errors import ConfigError
    from daaam_cli.ingest.config import POSE_MODES

    mode = str(cfg.ingest.poses)
    if mode not in POSE_MODES:
        raise ConfigError(f"ingest.poses is '{mode}'; choose from {', '.join(POSE_MODES)}")
    return mode


class _Estimation:
    """Per-frame step when poses are estimated: decodes each frame, tracks it, and stamps the
    causal pose on it (None when tracking failed) for a live consumer."""

    def __init__(self, cfg: Any, src: Path, realtime: bool):
        self.cfg = cfg
        self.src = src
        self.realtime = realtime
        self.estimator: Any = None

    def __call__(self, frame: frames_artifact.EncodedFrame) -> None:
        from daaam_cli.ingest.poses.estimator import PoseEstimator

        intr = frame.intrinsics
        if self.estimator is None:
            import numpy as np

            K = np.array([[intr.fx, 0.0, intr.cx], [0.0, intr.fy, intr.cy], [0.0, 0.0, 1.0]])
            cfg = self.cfg.ingest.estimate
            if self.realtime:
                # Live consumers map with the causal poses, so the written poses must be those too:
                # no loop closure, no levelling afterwards (the map stage finds "up" itself).
                cfg = dataclasses.replace(cfg, loop_closure=False, up_from_floor=False)
            self.estimator = PoseEstimator(cfg, K, intr.width, intr.height, source=str(self.src))
        rgb = frames_artifact.decode_rgb(frame.rgb_encoding, frame.rgb_bytes, intr.width, intr.height)
        depth = frames_artifact.decode_depth(frame.depth_encoding, frame.depth_bytes, frame.depth_unit_m,
                                             intr.width, intr.height)
        frame.T_world_cam = self.estimator.add(rgb, depth)
        frame.pose_ok = frame.T_world_cam is not None


def run_ingest(src: Path, out: Path, cfg: Any, force: bool = False,
               on_frame: Callable[[frames_artifact.EncodedFrame, int], None] | None = None,
               on_start: Callable[[], Any] | None = None, feed: IngestFeed | None = None) -> StageOutcome:
    """Ingest ``src`` into the run directory ``out``.

    ``on_frame(frame, index)`` is called for every kept frame as it is written (the realtime
    runner feeds the map stage from it); with it the stage always runs (no up-to-date skip).
    ``on_start()`` is called when the stage starts its work (not when it is skipped).
    With estimated poses a frame whose tracking failed is written (flagged) but not passed on.
    ``feed`` (:class:`~daaam_cli.ingest.feed.IngestFeed`) gets every written frame when the poses
    are given (a map stage runs alongside); unlike ``on_frame`` it leaves the stage's semantics
    alone (skipped when up to date, poses estimated with loop closure).
    """
    from daaam_cli.core.workers import set_workers
    from daaam_cli.sources.registry import open_source

    src = Path(src)
    if not src.exists():
        raise InputError(f"input '{src}' does not exist")
    set_workers(cfg.runtime.workers)
    _pose_mode(cfg)  # a bad ingest.poses fails before anything is read
    run = RunDir(out)
    section_hash = config_hash(cfg.ingest)
    source_fp = file_fingerprint(src)
    fingerprint = fingerprint_of("ingest", section_hash, source_fp)

    def body() -> dict[str, Any]:
        if on_start is not None:
            on_start()
        source = open_source(src, cfg.ingest)
        check = StampChecker(src)
        info = source.info
        estimate = _Estimation(cfg, src, realtime=on_frame is not None) if not info.has_poses else None
        extra = {
            "source": str(src.resolve()),
            "source_format": info.format,
            "streams": info.streams,
            "world_frame": info.world_frame,
            "camera_frame": info.camera_frame,
            "up_world": info.up_world,
            "platform": info.platform,
        }
        live = feed is not None and feed.open(extra, estimate is None, fingerprint)
        first_ns = last_ns = None
        kept = 0
        seen = 0
        size = None
        # Estimated poses are known only when all frames have been tracked (loop closure): the
        # frames go to a staging file first and are rewritten with their poses.
        target = run / (layout.FRAMES_UNPOSED if estimate is not None else layout.FRAMES)
        with frames_artifact.FramesWriter(target, section_hash, extra, cfg.ingest.row_group_frames,
                                          int(cfg.ingest.row_group_mb * 1e6)) as writer:
            for frame in source.frames():
                check(frame)
                seen += 1
                if (seen - 1) % max(1, cfg.ingest.stride):
                    continue
                if estimate is not None:
                    estimate(frame)
                writer.add(frame)
                if on_frame is not None and frame.T_world_cam is not None:
                    on_frame(frame, kept)
                if live:
                    feed.put(frame, kept)
                kept += 1
                size = (frame.intrinsics.width, frame.intrinsics.height)
                first_ns = frame.stamp_ns if first_ns is None else first_ns
                last_ns = frame.stamp_ns
                if cfg.ingest.max_frames is not None and kept >= cfg.ingest.max_frames:
                    break
            if kept == 0:
                st = source.stats
                raise InputError(
                    f"'{src}': no synchronised frames with poses "
                    f"({st.candidate_frames} candidates, {st.dropped_no_pair} without a colour/depth partner, "
                    f"{st.dropped_no_pose} without a pose within {cfg.ingest.pose_tolerance_s} s)"
                )
            if live:
                feed.close_frames()  # the map goes on while the file is finished
        st = source.stats
        poses: dict[str, Any] = {"source": "given"}
        if estimate is not None:
            poses = _finish_estimate(run, estimate, info, extra, section_hash, st.notes)
        duration_s = (last_ns - first_ns) / 1e9 if kept > 1 else 0.0
        summary = {
            "source": str(src),
            "format": info.format,
            "streams": info.streams,
            "world_frame": info.world_frame,
            "camera_frame": info.camera_frame,
            "up_world": extra["up_world"],
            "platform": info.platform,
            "frames": kept,
            "first_stamp_ns": first_ns,
            "duration_s": round(duration_s, 3),
            "rate_hz": round((kept - 1) / duration_s, 3) if duration_s > 0 else None,
            "image_size": size,
            "candidates": st.candidate_frames,
            "dropped_no_pair": st.dropped_no_pair,
            "dropped_no_pose": st.dropped_no_pose,
            "dropped_other": st.dropped_other,
            "poses": poses,
            "notes": st.notes,
        }
        write_json_atomic(run / layout.INGEST_SUMMARY, summary)
        return summary

    cfg_dict = to_dict(cfg)
    outcome = run.run_stage("ingest", fingerprint, [layout.FRAMES, layout.INGEST_SUMMARY], body,
                            force=force or on_frame is not None,
                            inputs={"source": source_fp})
    run.write_resolved_config(cfg_dict, config_hash(cfg))
    return outcome


def _finish_estimate(run: RunDir, estimate: _Estimation, info: Any, extra: dict[str, Any], section_hash: str,
                     notes: list[str]) -> dict[str, Any]:
    """Loop closure and levelling over all tracked frames, then ``frames.parquet`` with the poses."""
    import logging

    import numpy as np

    gravity = None if info.gravity_cam is None else np.asarray(info.gravity_cam, dtype=np.float64)
    result = estimate.estimator.finish(gravity)
    # The world is levelled (z up) unless told not to.
    extra["up_world"] = [0.0, 0.0, 1.0] if result.up_from != "not levelled" else None
    extra["world_frame"] = "estimated"
    extra["poses"] = "estimated"
    staging = run / layout.FRAMES_UNPOSED
    frames_artifact.rewrite_poses(staging, run / layout.FRAMES, section_hash, extra, result.T_world_cam,
                                  result.ok, result.confidence)
    staging.unlink(missing_ok=True)
    for a, b in result.lost_ranges:
        text = (f"tracking lost for frames {a}–{b} ({b - a + 1} frames): they are flagged (pose_ok false) and "
                "left out of the map")
        notes.append(text)
        logging.getLogger(__name__).warning(text)
    return result.summary()
