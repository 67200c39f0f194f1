"""Camera poses for a recording that has none: frame-to-model RGB-D tracking, keyframes, loop
closures checked by ICP, a gtsam pose graph, and a levelled world frame (z up).

:class:`PoseEstimator` is fed frames in order (``add``); causal poses are known at once (the
realtime mode uses them), the loop-closed and levelled trajectory at ``finish``. Frames where
tracking failed get no pose: they are flagged, never given their neighbour's.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from daaam_cli.errors import InputError
from daaam_cli.ingest.poses import graph, level, loops
from daaam_cli.ingest.poses.config import PoseEstimateConfig
from daaam_cli.ingest.poses.tracking import FrameToModelTracker, resize_rgbd

_DEPTH_CHECK_FRAMES = 30  # frames looked at before deciding that a recording has no usable depth


@dataclass
class EstimatedPoses:
    """The result: one entry per frame added."""

    T_world_cam: np.ndarray  # (N, 4, 4); NaN where tracking failed
    ok: np.ndarray  # (N,) bool
    confidence: np.ndarray  # (N,) float32: the tracker's fitness (0 where it failed)
    keyframes: int
    loop_closures: int
    up_from: str
    ms_per_frame: float
    lost_ranges: list[tuple[int, int]] = field(default_factory=list)  # inclusive frame ranges
    restarts: int = 0

    def summary(self) -> dict[str, object]:
        return {
            "source": "estimated", "method": "RGB-D odometry (frame-to-model)",
            "frames_tracked": int(self.ok.sum()), "frames_flagged": int((~self.ok).sum()),
            "flagged_ranges": [list(r) for r in self.lost_ranges],
            "keyframes": self.keyframes, "loop_closures": self.loop_closures,
            "model_restarts": self.restarts, "up_from": self.up_from,
            "mean_confidence": round(float(self.confidence[self.ok].mean()), 4) if self.ok.any() else 0.0,
            "ms_per_frame": round(self.ms_per_frame, 2),
        }


def threads_for(requested: int) -> Any:
    """A context factory that lets OpenMP (open3d's kernels) use ``requested`` threads (0: the
    machine's cores, at most 4, or one when ``runtime.workers`` is 1) inside it; the CLI runs
    everything else with one."""
    from threadpoolctl import ThreadpoolController

    from daaam_cli.core.workers import run_workers, usable_cores

    n = requested if requested > 0 else (1 if run_workers() < 2 else min(4, usable_cores()))
    controller = ThreadpoolController()
    return lambda: controller.limit(limits=n, user_api="openmp")


def _ranges(bad: np.ndarray) -> list[tuple[int, int]]:
    out: list[tuple[int, int]] = []
    for i in np.flatnonzero(bad):
        if out and out[-1][1] == i - 1:
            out[-1] = (out[-1][0], int(i))
        else:
            out.append((int(i), int(i)))
    return out


class PoseEstimator:
    """Feed frames with :meth:`add` (colour, depth in metres), then :meth:`finish` once.

    ``loop_closure`` overrides the config's; without it the trajectory is the tracker's own.
    ``source`` names the recording in errors.
    """

    def __init__(self, cfg: PoseEstimateConfig, K: np.ndarray, width: int, height: int,
                 loop_closure: bool | None = None, source: str = "the recording"):
        self.cfg = cfg
        self.source = source
        self.loop_closure = cfg.loop_closure if loop_closure is None else loop_closure
        self.tracker = FrameToModelTracker(cfg, K, width, height)
        self._frame_T: dict[int, np.ndarray] = {}
        self._frame_segment: dict[int, int] = {}
        self._fitness: list[float] = []
        self._keyframes: list[loops.Keyframe] = []
        self._kf_lost_before: list[bool] = []
        self._loops: list[loops.LoopClosure] = []
        self._segment = 0
        self._lost_since_kf = False
        self._since_kf = 0
        self._no_depth = 0
        self._seconds = 0.0
        self._threads = threads_for(cfg.threads)

    def add(self, rgb: np.ndarray, depth_m: np.ndarray) -> np.ndarray | None:
        """Track one frame; its causal pose (before loop closure), or None when tracking failed."""
        with self._threads():
            return self._add(rgb, depth_m)

    @property
    def count(self) -> int:
        return len(self._fitness)

    def _add(self, rgb: np.ndarray, depth_m: np.ndarray) -> np.ndarray | None:
        t0 = time.perf_counter()
        i = self.count
        valid = float(np.count_nonzero(depth_m > 0)) / max(depth_m.size, 1)
        if valid < self.cfg.min_valid_depth:
            self._no_depth += 1
            if i + 1 == _DEPTH_CHECK_FRAMES and self._no_depth > 0.8 * _DEPTH_CHECK_FRAMES:
                raise InputError(f"'{self.source}': poses cannot be estimated without depth: {self._no_depth} of "
                                 f"the first {i + 1} frames have less than {self.cfg.min_valid_depth:.0%} valid "
                                 "depth pixels")
            self._fitness.append(0.0)
            self._lost_since_kf = True
            self._seconds += time.perf_counter() - t0
            return None
        result = self.tracker.track(rgb, depth_m)
        self._fitness.append(result.fitness if result.T_world_cam is not None else 0.0)
        if result.T_world_cam is None:
            self._lost_since_kf = True
            self._seconds += time.perf_counter() - t0
            return None
        T = result.T_world_cam
        self._frame_T[i] = T
        self._since_kf += 1
        if result.new_segment:
            self._segment += 1
        self._frame_segment[i] = self._segment
        if (not self._keyframes or self._lost_since_kf or result.restarted
                or loops.is_new_keyframe(self.cfg, self._keyframes[-1].T_odom, T, self._since_kf)):
            self._add_keyframe(i, T, rgb, depth_m, result.new_segment)
        self._seconds += time.perf_counter() - t0
        return T

    def _add_keyframe(self, i: int, T: np.ndarray, rgb: np.ndarray, depth_m: np.ndarray, new_segment: bool) -> None:
        import cv2

        cfg = self.cfg
        rgb_s, depth_s = resize_rgbd(rgb, depth_m, cfg.resolution_scale)
        kf = loops.Keyframe(i, T, loops.keyframe_cloud(depth_s, self.tracker.K, cfg.depth_max_m),
                            loops.descriptor(rgb_s), self._segment, cv2.cvtColor(rgb_s, cv2.COLOR_RGB2GRAY),
                            np.clip(np.rint(depth_s * 1000.0), 0, 65534).astype(np.uint16))
        if self.loop_closure:
            T_of = [k.T_odom for k in self._keyframes]
            for j in loops.candidates(cfg, self._keyframes, kf, T, T_of):
                old = self._keyframes[j]
                guess = np.linalg.inv(old.T_odom) @ T
                lc = loops.verify(cfg, old, kf, guess, self.tracker.K)
                if lc is None:
                    continue
                if old.segment == kf.segment and np.linalg.norm(lc.T_a_b[:3, 3] - guess[:3, 3]) > cfg.loop_max_correction_m:
                    continue
                lc.a, lc.b = j, len(self._keyframes)
                self._loops.append(lc)
                break
        self._keyframes.append(kf)
        self._kf_lost_before.append(new_segment)
        self._lost_since_kf = False
        self._since_kf = 0

    def _detached_segments(self) -> set[int]:
        """Tracking segments (split where tracking was lost long enough for the model to restart)
        that no loop closure joins to the one with the most frames: their poses are in a frame of
        their own, so they are flagged rather than mapped into the wrong place."""
        parent = list(range(self._segment + 1))

        def root(a: int) -> int:
            while parent[a] != a:
                parent[a] = parent[parent[a]]
                a = parent[a]
            return a

        for lc in self._loops:
            a, b = root(self._keyframes[lc.a].segment), root(self._keyframes[lc.b].segment)
            parent[max(a, b)] = min(a, b)
        size: dict[int, int] = {}
        for seg in self._frame_segment.values():
            size[root(seg)] = size.get(root(seg), 0) + 1
        main = max(size, key=lambda r: (size[r], -r))
        return {s for s in range(self._segment + 1) if root(s) != main}

    def finish(self, gravity_cam: np.ndarray | None = None) -> EstimatedPoses:
        """The loop-closed, levelled trajectory of all frames added."""
        with self._threads():
            return self._finish(gravity_cam)

    def _finish(self, gravity_cam: np.ndarray | None) -> EstimatedPoses:
        t0 = time.perf_counter()
        n = self.count
        if not self._frame_T:
            raise InputError(f"'{self.source}': poses could not be estimated: tracking failed on all {n} frames")
        if self._no_depth > 0.5 * n:
            raise InputError(f"'{self.source}': poses cannot be estimated without depth: {self._no_depth} of {n} "
                             f"frames have less than {self.cfg.min_valid_depth:.0%} valid depth pixels")
        # Without loop closure (the realtime mode) nothing could join segments, and the frames were
        # mapped live with their causal poses: they stay.
        detached = self._detached_segments() if self.loop_closure else set()
        kf_T = [k.T_odom for k in self._keyframes]
        kf_opt = graph.optimise(kf_T, self._kf_lost_before, self._loops) if self.loop_closure else kf_T
        frame_T = graph.propagate(self._frame_T, [k.frame for k in self._keyframes], kf_T, kf_opt)
        up_from = "not levelled"
        T_level = np.eye(4)
        if self.cfg.up_from_floor:
            T_level, up_from = level.level(list(frame_T.values()),
                                           [(kf_opt[k], kf.cloud) for k, kf in enumerate(self._keyframes)],
                                           gravity_cam)
        poses = np.full((n, 4, 4), np.nan)
        ok = np.zeros(n, bool)
        for i, T in frame_T.items():
            if self._frame_segment[i] in detached:
                continue
            poses[i] = T_level @ T
            ok[i] = True
        self._seconds += time.perf_counter() - t0
        return EstimatedPoses(poses, ok, np.asarray(self._fitness, np.float32), len(self._keyframes),
                              len(self._loops), up_from, 1000 * self._seconds / max(n, 1), _ranges(~ok),
                              max(0, self.tracker.restarts - 1))
