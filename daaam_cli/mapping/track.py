"""BoT-SORT-style tracking of segments across frames, compensated by the known camera poses.

Per track a Kalman filter on the box centre and size with velocities (BoT-SORT's
``(x, y, w, h, vx, vy, vw, vh)`` state). Camera motion compensation does not estimate an
image warp as BoT-SORT does: the poses are known, so each track keeps a few hundred
world-frame points of its last mask, and every frame they are projected into the previous
and the current camera; the box prediction moves and scales with them and their
rasterisation is the warped mask. Association cost is ``1 − IoU`` blended from box IoU and
mask IoU of the warped mask; matching is two-stage (high-score segments against all tracks,
then low-score segments against the still unmatched tracked ones) with Hungarian assignment,
gated by a 3D centroid check; unmatched high-score segments start tracks; a track lost for
more than ``track_buffer`` frames is removed.

Call :meth:`Tracker.step` once per frame, in order; it is the same for batch and realtime.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy.optimize import linear_sum_assignment

from daaam_cli.core.geometry import invert_T
from daaam_cli.core.types import RGBDFrame
from daaam_cli.mapping.config import TrackerConfig
from daaam_cli.mapping.segment import Segment

GRID_WIDTH = 160  # masks are compared and back-projected on a grid about this wide
_INF = 1e6
_CONTAINMENT_WEIGHT = 0.8


@dataclass
class TrackedSegment:
    """A segment with its track.

    ``track_id``: stable id (1, 2, …); ``centroid_xyz``: (3,) world-frame median of the
    segment's valid depth points in metres (NaN when it has no valid depth); ``is_new``: the
    track starts in this frame.
    """

    track_id: int
    segment: Segment
    centroid_xyz: np.ndarray
    is_new: bool


@dataclass
class TrackInfo:
    """Public summary of one track (live or removed)."""

    track_id: int
    n_obs: int
    first_frame: int
    last_frame: int
    lost: bool


@dataclass
class TrackerCounts:
    """Running totals: tracks created, tracks removed after ``track_buffer`` frames unseen."""

    created: int = 0
    removed: int = 0
    matched_high: int = 0
    matched_low: int = 0


class KalmanXYWH:
    """BoT-SORT's constant-velocity Kalman filter on (x, y, w, h) box centre and size, pixels."""

    std_weight_position = 1.0 / 20
    std_weight_velocity = 1.0 / 160

    def __init__(self) -> None:
        self.F = np.eye(8)
        self.F[:4, 4:] = np.eye(4)
        self.H = np.eye(4, 8)

    def initiate(self, xywh: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        mean = np.r_[xywh, np.zeros(4)]
        w, h = xywh[2], xywh[3]
        p, v = self.std_weight_position, self.std_weight_velocity
        std = [2 * p * w, 2 * p * h, 2 * p * w, 2 * p * h, 10 * v * w, 10 * v * h, 10 * v * w, 10 * v * h]
        return mean, np.diag(np.square(std))

    def predict(self, mean: np.ndarray, cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        w, h = mean[2], mean[3]
        p, v = self.std_weight_position, self.std_weight_velocity
        q = np.square([p * w, p * h, p * w, p * h, v * w, v * h, v * w, v * h])
        return self.F @ mean, self.F @ cov @ self.F.T + np.diag(q)

    def update(self, mean: np.ndarray, cov: np.ndarray, xywh: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        w, h = mean[2], mean[3]
        p = self.std_weight_position
        R = np.diag(np.square([p * w, p * h, p * w, p * h]))
        S = self.H @ cov @ self.H.T + R
        gain = np.linalg.solve(S, self.H @ cov).T
        mean = mean + gain @ (xywh - self.H @ mean)
        cov = cov - gain @ S @ gain.T
        return mean, cov


@dataclass
class GridMask:
    """A mask on the tracker's grid stored as its bounding crop: rows y0.., columns x0.."""

    y0: int
    x0: int
    crop: np.ndarray  # (h, w) bool
    area: int

    @classmethod
    def empty(cls) -> GridMask:
        return cls(0, 0, np.zeros((0, 0), bool), 0)


def grid_mask_intersection(a: GridMask, b: GridMask) -> int:
    """Pixels two grid masks share."""
    if a.area == 0 or b.area == 0:
        return 0
    y0, x0 = max(a.y0, b.y0), max(a.x0, b.x0)
    y1 = min(a.y0 + a.crop.shape[0], b.y0 + b.crop.shape[0])
    x1 = min(a.x0 + a.crop.shape[1], b.x0 + b.crop.shape[1])
    if y1 <= y0 or x1 <= x0:
        return 0
    return int(np.count_nonzero(a.crop[y0 - a.y0:y1 - a.y0, x0 - a.x0:x1 - a.x0]
                                & b.crop[y0 - b.y0:y1 - b.y0, x0 - b.x0:x1 - b.x0]))


def grid_mask_iou(a: GridMask, b: GridMask) -> float:
    """IoU of two grid masks (0 when either is empty)."""
    inter = grid_mask_intersection(a, b)
    return inter / float(a.area + b.area - inter) if inter else 0.0


@dataclass
class _Track:
    track_id: int
    mean: np.ndarray
    cov: np.ndarray
    points_world: np.ndarray  # (M, 3) world-frame points of the last observed mask
    centroid_xyz: np.ndarray
    extent_m: float
    n_obs: int
    first_frame: int
    last_frame: int
    last_step: int
    lost: bool = False
    mask_area_grid: float = 0.0
    truncated: bool = False  # the last mask touched the image border: the object may be larger
    warped_mask: GridMask | None = field(default=None, repr=False)
    view: str = "visible"  # this frame: visible, occluded (hidden behind nearer depth) or out (of view)

    def box_xyxy(self) -> np.ndarray:
        x, y, w, h = self.mean[:4]
        return np.array([x - w / 2, y - h / 2, x + w / 2, y + h / 2])


@dataclass
class _Detection:
    segment: Segment
    grid_mask: GridMask
    points_world: np.ndarray
    centroid_xyz: np.ndarray
    extent_m: float
    truncated: bool


def _xyxy_to_xywh(b: np.ndarray) -> np.ndarray:
    return np.array([(b[0] + b[2]) / 2, (b[1] + b[3]) / 2, max(b[2] - b[0], 1.0), max(b[3] - b[1], 1.0)])


def box_iou(a_xyxy: np.ndarray, b_xyxy: np.ndarray) -> np.ndarray:
    """(N, 4) × (M, 4) boxes → (N, M) IoU."""
    a = np.asarray(a_xyxy, float).reshape(-1, 4)
    b = np.asarray(b_xyxy, float).reshape(-1, 4)
    ix = np.clip(np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0]), 0, None)
    iy = np.clip(np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1]), 0, None)
    inter = ix * iy
    area_a = (a[:, 2] - a[:, 0]).clip(0) * (a[:, 3] - a[:, 1]).clip(0)
    area_b = (b[:, 2] - b[:, 0]).clip(0) * (b[:, 3] - b[:, 1]).clip(0)
    union = area_a[:, None] + area_b[None, :] - inter
    return np.where(union > 0, inter / np.maximum(union, 1e-9), 0.0)


class Tracker:
    """Associates each frame's segments with persistent tracks (see the module docstring)."""

    def __init__(self, config: TrackerConfig | None = None, seed: int = 0) -> None:
        self.config = config or TrackerConfig()
        self.kf = KalmanXYWH()
        self.counts = TrackerCounts()
        self._tracks: list[_Track] = []
        self._next_id = 1
        self._step = 0
        self._T_cam_world_prev: np.ndarray | None = None
        self._rng = np.random.default_rng(seed)
        self._stride = 1
        self._height = self._width = 0
        self.removed: list[TrackInfo] = []
        """Tracks removed by the latest :meth:`step` (the map stage closes their fragments)."""

    # ------------------------------------------------------------------ public
    @property
    def tracks(self) -> list[TrackInfo]:
        """The live tracks (tracked and lost), oldest first."""
        return [TrackInfo(t.track_id, t.n_obs, t.first_frame, t.last_frame, t.lost) for t in self._tracks]

    def step(self, frame: RGBDFrame, segments: list[Segment]) -> list[TrackedSegment]:
        """Track one frame's segments; returns the segments that belong to a track, in input order."""
        c = self.config
        self._step += 1
        H, W = frame.depth_m.shape
        stride = max(1, int(round(W / GRID_WIDTH)))
        self._stride = stride
        self._height, self._width = H, W
        depth_g = np.asarray(frame.depth_m, dtype=np.float32)[::stride, ::stride]
        depth_g = np.where(np.isfinite(depth_g), depth_g, 0.0)
        gh, gw = depth_g.shape
        T_world_cam = np.asarray(frame.T_world_cam, dtype=np.float64)
        T_cam_world = invert_T(T_world_cam)
        K = frame.intrinsics
        proj = (K.fx, K.fy, K.cx, K.cy, stride, gh, gw)

        for s in segments:
            if np.shape(s.mask) != (H, W):
                raise ValueError(f"segment mask of shape {np.shape(s.mask)} does not match the frame ({H}, {W})")
        dets = [self._detection(s, depth_g, T_world_cam, proj) for s in segments]
        for t in self._tracks:
            if t.lost:
                t.mean[6:8] = 0.0  # as ByteTrack: a lost track's size stops changing
            t.mean, t.cov = self.kf.predict(t.mean, t.cov)
            t.warped_mask, t.view = None, "visible"
        # project every track's points into the previous and the current camera at once
        warp = [t for t in self._tracks if len(t.points_world) >= 3]
        if warp:
            sizes = [len(t.points_world) for t in warp]
            allp = np.concatenate([t.points_world for t in warp])
            uv, z, front = self._project(allp, T_cam_world, proj)
            if self._T_cam_world_prev is not None:
                uv0, _, front0 = self._project(allp, self._T_cam_world_prev, proj)
            else:
                uv0, front0 = uv, np.zeros_like(front)
            start = 0
            for t, n in zip(warp, sizes, strict=True):
                sl = slice(start, start + n)
                start += n
                self._compensate(t, uv[sl], z[sl], front[sl], uv0[sl], front0[sl], depth_g, stride)

        high = [i for i, s in enumerate(segments) if s.score >= c.high_thresh]
        low = [i for i, s in enumerate(segments) if c.low_thresh <= s.score < c.high_thresh]
        assigned: dict[int, _Track] = {}

        pool = list(self._tracks)
        pairs, pool_left, high_left = self._associate(pool, high, dets, c.match_thresh)
        for ti, di in pairs:
            assigned[di] = pool[ti]
        self.counts.matched_high += len(pairs)
        tracked_left = [pool[i] for i in pool_left if not pool[i].lost]
        pairs, _, _ = self._associate(tracked_left, low, dets, c.low_match_thresh)
        for ti, di in pairs:
            assigned[di] = tracked_left[ti]
        self.counts.matched_low += len(pairs)

        out: list[TrackedSegment] = []
        matched_ids = set()
        for di, t in assigned.items():
            self._update(t, dets[di], frame.index)
            matched_ids.add(t.track_id)
        new_ids: dict[int, _Track] = {}
        for di in high_left:
            if segments[high[di]].score >= c.new_track_thresh:
                new_ids[high[di]] = self._new_track(dets[high[di]], frame.index)
        for t in self._tracks:
            if t.track_id not in matched_ids and t.last_step < self._step:
                t.lost = True

        self.removed = []
        keep = []
        for t in self._tracks:
            if t.lost and self._step - t.last_step > c.track_buffer:
                self.removed.append(TrackInfo(t.track_id, t.n_obs, t.first_frame, t.last_frame, True))
                self.counts.removed += 1
            else:
                keep.append(t)
        self._tracks = keep
        self._T_cam_world_prev = T_cam_world

        for di, det in enumerate(dets):
            if di in assigned:
                out.append(TrackedSegment(assigned[di].track_id, det.segment, det.centroid_xyz, False))
            elif di in new_ids:
                out.append(TrackedSegment(new_ids[di].track_id, det.segment, det.centroid_xyz, True))
        return out

    # ------------------------------------------------------------------ internals
    def _detection(self, seg: Segment, depth_g: np.ndarray, T_world_cam: np.ndarray,
                   proj: tuple[float, float, float, float, int, int, int]) -> _Detection:
        fx, fy, cx, cy, stride, gh, gw = proj
        # sample the mask on the grid inside its box only (masks are mostly empty)
        x0, y0, x1, y1 = (int(v) for v in np.asarray(seg.box_xyxy, float))
        gx0, gy0 = -(-max(x0, 0) // stride), -(-max(y0, 0) // stride)
        gx1, gy1 = min(gw, -(-x1 // stride)), min(gh, -(-y1 // stride))
        if gx1 > gx0 and gy1 > gy0:
            crop = np.asarray(seg.mask, dtype=bool)[gy0 * stride:gy1 * stride:stride, gx0 * stride:gx1 * stride:stride]
        else:
            crop = np.zeros((0, 0), bool)
        gm = GridMask(gy0, gx0, crop, int(np.count_nonzero(crop)))
        vi, ui = np.nonzero(crop & (depth_g[gy0:gy0 + crop.shape[0], gx0:gx0 + crop.shape[1]] > 0))
        vi, ui = vi + gy0, ui + gx0
        z = depth_g[vi, ui].astype(np.float64)
        if z.size:
            pc = np.stack([(ui * stride - cx) / fx * z, (vi * stride - cy) / fy * z, z], axis=1)
            pw = pc @ T_world_cam[:3, :3].T + T_world_cam[:3, 3]
            centroid = np.median(pw, axis=0)
            # size of a uniform box with the same spread: robust to a few stray depth pixels
            extent = float(np.linalg.norm(math.sqrt(12.0) * pw.std(axis=0)))
            n = self.config.track_points
            if len(pw) > n:
                pw = pw[self._rng.choice(len(pw), n, replace=False)]
        else:
            pw = np.zeros((0, 3))
            centroid = np.full(3, np.nan)
            extent = 0.0
        bx = np.asarray(seg.box_xyxy, float)
        truncated = bool(bx[0] <= 2 or bx[1] <= 2 or bx[2] >= self._width - 2 or bx[3] >= self._height - 2)
        return _Detection(seg, gm, pw, centroid, extent, truncated)

    def _project(self, pw: np.ndarray, T_cam_world: np.ndarray,
                 proj: tuple[float, float, float, float, int, int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World points → (u, v) full-resolution pixels, depth z, and in-front flags."""
        fx, fy, cx, cy = proj[:4]
        pc = pw @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
        z = pc[:, 2]
        front = z > 0.05
        zs = np.where(front, z, 1.0)
        return np.stack([fx * pc[:, 0] / zs + cx, fy * pc[:, 1] / zs + cy], axis=1), z, front

    def _compensate(self, t: _Track, uv: np.ndarray, z: np.ndarray, front: np.ndarray, uv0: np.ndarray,
                    front0: np.ndarray, depth_g: np.ndarray, stride: int) -> None:
        """Move the predicted box with the camera; rasterise the warped mask; flag occlusion.

        ``uv``/``z``/``front``: the track's points projected into the current camera; ``uv0``/
        ``front0``: into the previous one.
        """
        c = self.config
        gh, gw = depth_g.shape
        limit = 4.0 * max(gh, gw) * stride  # points far outside both views would swing the box wildly
        both = front & front0 & np.all(np.abs(uv) < limit, axis=1) & np.all(np.abs(uv0) < limit, axis=1)
        if both.sum() >= 3:
            a, b = uv0[both], uv[both]
            c0, c1 = (a.min(0) + a.max(0)) / 2, (b.min(0) + b.max(0)) / 2
            s0, s1 = np.maximum(a.max(0) - a.min(0), 1.0), np.maximum(b.max(0) - b.min(0), 1.0)
            scale = np.clip(s1 / s0, 0.5, 2.0)
            t.mean[:2] += c1 - c0
            t.mean[2:4] *= scale
            t.mean[6:8] *= scale
        gu = np.floor(uv[:, 0] / stride + 0.5).astype(np.int64)
        gv = np.floor(uv[:, 1] / stride + 0.5).astype(np.int64)
        inside = front & (gu >= 0) & (gu < gw) & (gv >= 0) & (gv < gh)
        if inside.sum() < max(3, 0.05 * len(z)):
            t.view = "out"  # its known part is out of view; only the 3D overlap can match it
            return
        gu, gv, zi = gu[inside], gv[inside], z[inside]
        d = depth_g[gv, gu]
        occluded = (d > 0) & (d < zi - (0.1 + 0.05 * zi))
        if occluded.mean() > c.occluded_fraction:
            t.view = "occluded"
            return
        gu, gv = gu[~occluded], gv[~occluded]
        # the kept points are a subsample of the mask: close the gaps between them
        spacing = math.sqrt(max(t.mask_area_grid, 1.0) / len(t.points_world))
        r = int(math.ceil(spacing / 2))
        x0, y0 = max(int(gu.min()) - r, 0), max(int(gv.min()) - r, 0)
        x1, y1 = min(int(gu.max()) + r + 1, gw), min(int(gv.max()) + r + 1, gh)
        m = np.zeros((y1 - y0, x1 - x0), np.uint8)
        m[gv - y0, gu - x0] = 1
        m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, np.ones((2 * r + 1, 2 * r + 1), np.uint8),
                             borderType=cv2.BORDER_CONSTANT, borderValue=0).view(bool)
        t.warped_mask = GridMask(y0, x0, m, int(np.count_nonzero(m)))
        if t.lost:
            # a lost track's filter drifted while unseen; its warped points say where it is now
            t.mean[:4] = _xyxy_to_xywh(np.array([x0, y0, x1, y1], float) * stride)
            t.mean[4:] = 0.0

    def _associate(self, tracks: list[_Track], det_idx: list[int], dets: list[_Detection],
                   thresh: float) -> tuple[list[tuple[int, int]], list[int], list[int]]:
        """Hungarian matching; returns (track index, detection id) pairs and the unmatched of each."""
        if not tracks or not det_idx:
            return [], list(range(len(tracks))), list(range(len(det_idx)))
        c = self.config
        sel = [dets[i] for i in det_idx]
        biou = box_iou(np.array([t.box_xyxy() for t in tracks]), np.array([d.segment.box_xyxy for d in sel]))
        w = c.mask_iou_weight
        sim = biou.copy()
        # mask IoU where it can be non-zero: warped track mask and segment boxes overlap
        dboxes = np.array([d.segment.box_xyxy for d in sel])
        for i, t in enumerate(tracks):
            wm = t.warped_mask
            if wm is None:
                continue
            stride = self._stride
            tb = np.array([wm.x0, wm.y0, wm.x0 + wm.crop.shape[1], wm.y0 + wm.crop.shape[0]], float) * stride
            near = np.flatnonzero((dboxes[:, 0] < tb[2]) & (dboxes[:, 2] > tb[0])
                                  & (dboxes[:, 1] < tb[3]) & (dboxes[:, 3] > tb[1]))
            sim[i] = (1 - w) * biou[i]
            for j in near:
                dm = sel[j].grid_mask
                inter = grid_mask_intersection(wm, dm)
                m_sim = inter / float(wm.area + dm.area - inter) if inter else 0.0
                if t.truncated:
                    # more of a border-cut object comes into view: the old part lies inside the new mask
                    m_sim = max(m_sim, _CONTAINMENT_WEIGHT * inter / max(wm.area, 1))
                sim[i, j] += w * m_sim
        # 3D consistency: the segment's centroid must lie near the track's last centroid
        tc = np.array([t.centroid_xyz for t in tracks])
        dc = np.array([d.centroid_xyz for d in sel])
        dist = np.linalg.norm(tc[:, None, :] - dc[None, :, :], axis=-1)
        extent = np.maximum(np.array([t.extent_m for t in tracks])[:, None], np.array([d.extent_m for d in sel])[None, :])
        gate = c.centroid_gate_m + c.centroid_gate_extent * extent
        far = np.isfinite(dist) & (dist > gate)
        # at the image border the seen parts of an object change: compare the surfaces in 3D
        for i, t in enumerate(tracks):
            if t.view == "out":
                sim[i] = 0.0
            if t.view == "occluded" or len(t.points_world) < 3:
                continue
            for j, d in enumerate(sel):
                if d.truncated and sim[i, j] < 0.5 and not far[i, j] and len(d.points_world):
                    sim[i, j] = max(sim[i, j], _CONTAINMENT_WEIGHT * self._overlap_3d(t, d))
        cost = 1.0 - sim
        cost[far] = _INF
        cost[[i for i, t in enumerate(tracks) if t.view == "occluded"]] = _INF
        cost[cost > thresh] = _INF
        r_idx, c_idx = linear_sum_assignment(cost)
        pairs = [(int(r), det_idx[int(k)]) for r, k in zip(r_idx, c_idx, strict=True) if cost[r, k] < _INF]
        matched_t = {p[0] for p in pairs}
        matched_d = {int(k) for r, k in zip(r_idx, c_idx, strict=True) if cost[r, k] < _INF}
        return (pairs, [i for i in range(len(tracks)) if i not in matched_t],
                [j for j in range(len(det_idx)) if j not in matched_d])

    @staticmethod
    def _overlap_3d(t: _Track, d: _Detection) -> float:
        """Fraction of the segment's world points near the track's points (surface overlap)."""
        from scipy.spatial import cKDTree

        radius = max(0.04, 0.1 * t.extent_m)
        dist, _ = cKDTree(t.points_world).query(d.points_world, k=1, distance_upper_bound=radius)
        return float(np.isfinite(dist).mean())

    def _update(self, t: _Track, det: _Detection, frame_index: int) -> None:
        t.mean, t.cov = self.kf.update(t.mean, t.cov, _xyxy_to_xywh(det.segment.box_xyxy))
        if len(det.points_world):
            t.points_world = det.points_world
            t.centroid_xyz = det.centroid_xyz
            t.extent_m = det.extent_m
            t.mask_area_grid = float(det.grid_mask.area)
        t.truncated = det.truncated
        t.n_obs += 1
        t.last_frame = frame_index
        t.last_step = self._step
        t.lost = False

    def _new_track(self, det: _Detection, frame_index: int) -> _Track:
        mean, cov = self.kf.initiate(_xyxy_to_xywh(det.segment.box_xyxy))
        t = _Track(self._next_id, mean, cov, det.points_world, det.centroid_xyz, det.extent_m, 1,
                   frame_index, frame_index, self._step)
        t.mask_area_grid = float(det.grid_mask.area)
        t.truncated = det.truncated
        self._next_id += 1
        self._tracks.append(t)
        self.counts.created += 1
        return t
