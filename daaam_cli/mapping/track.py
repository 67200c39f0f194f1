"""BoT-SORT-style tracking of segments across frames, compensated by the known camera poses.

Per track a Kalman filter on the box centre and size with velocities (BoT-SORT's
``(x, y, w, h, vx, vy, vw, vh)`` state). Camera motion compensation does not estimate an
image warp as BoT-SORT does: the poses are known, so each track keeps a few hundred
world-frame points of its last mask, and every frame they are projected into the previous
and the current camera; the predicted box moves and scales with them, and their
rasterisation, minus the points hidden behind nearer depth, is the warped mask. A lost
track is re-anchored to its warped mask (its filter drifted while unseen); a track whose
points are almost all hidden is *occluded* and not matched in that frame.

Association cost is ``1 − similarity``, the similarity blending box IoU with the warped
mask's IoU. At the image border, where the seen part of an object changes, the containment
of the old mask in the new one and the overlap of the 3D surfaces also count. Matching is
two-stage (high-score segments against all tracks, then low-score segments against the
still-unmatched tracked ones) with Hungarian assignment, gated by a 3D centroid check.
Unmatched high-score segments start tracks. A track lost for more than ``track_buffer``
frames is removed, and a track that duplicates an older one (same warped pixels) is merged
into it.

Call :meth:`Tracker.step` once per frame, in order; batch and realtime runs call it the same way.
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
_DUPLICATE_IOU = 0.5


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
    """Public summary of one track (live or removed).

    ``merged_into``: for a removed track, the id of the track it duplicated (its fragment
    belongs to that one); None when it was removed after ``track_buffer`` frames unseen.
    """

    track_id: int
    n_obs: int
    first_frame: int
    last_frame: int
    lost: bool
    merged_into: int | None = None


@dataclass
class TrackerCounts:
    """Running totals: tracks created, removed after ``track_buffer`` frames unseen, merged as duplicates."""

    created: int = 0
    removed: int = 0
    merged: int = 0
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


def _grid_box(m: GridMask) -> tuple[int, int, int, int]:
    return m.x0, m.y0, m.x0 + m.crop.shape[1], m.y0 + m.crop.shape[0]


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
    proj_box: np.ndarray | None = field(default=None, repr=False)  # xyxy of the projected points, may lie outside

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

    def __init__(self, config: TrackerConfig | None = None) -> None:
        self.config = config or TrackerConfig()
        self.kf = KalmanXYWH()
        self.counts = TrackerCounts()
        self._tracks: list[_Track] = []
        self._next_id = 1
        self._step = 0
        self._T_cam_world_prev: np.ndarray | None = None
        self._stride = 1
        self._height = self._width = 0
        self.removed: list[TrackInfo] = []
        """Tracks removed by the latest :meth:`step` (the map stage closes their fragments;
        ``merged_into`` names the track a duplicate's observations belong to)."""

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
            t.warped_mask, t.view, t.proj_box = None, "visible", None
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
            self._compensate(warp, np.cumsum([0] + sizes[:-1]), uv, z, front, uv0, front0, depth_g, stride)

        self.removed = []
        self._merge_duplicates()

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
                pw = pw[:: -(-len(pw) // n)]  # raster-order stride: spatially even, deterministic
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

    def _compensate(self, warp: list[_Track], starts: np.ndarray, uv: np.ndarray, z: np.ndarray,
                    front: np.ndarray, uv0: np.ndarray, front0: np.ndarray, depth_g: np.ndarray,
                    stride: int) -> None:
        """Move the predicted boxes with the camera; rasterise the warped masks; flag occlusion.

        The tracks' points are concatenated (track k from ``starts[k]``): ``uv``/``z``/``front``
        projected into the current camera, ``uv0``/``front0`` into the previous one.
        """
        c = self.config
        gh, gw = depth_g.shape
        limit = 4.0 * max(gh, gw) * stride  # points far outside both views would swing the box wildly
        sane = front & np.all(np.abs(uv) < limit, axis=1)
        both = sane & front0 & np.all(np.abs(uv0) < limit, axis=1)

        def box_of(points: np.ndarray, keep: np.ndarray) -> np.ndarray:
            """Per track (x0, y0, x1, y1) of its kept points (inf where it has none)."""
            lo = np.where(keep[:, None], points, np.inf)
            hi = np.where(keep[:, None], points, -np.inf)
            return np.c_[np.minimum.reduceat(lo, starts), np.maximum.reduceat(hi, starts)]

        proj_boxes = box_of(uv, sane)
        b0, b1 = box_of(uv0, both), box_of(uv, both)
        n_both = np.add.reduceat(both.astype(np.int64), starts)
        gu = np.floor(uv[:, 0] / stride + 0.5).astype(np.int64)
        gv = np.floor(uv[:, 1] / stride + 0.5).astype(np.int64)
        inside = front & (gu >= 0) & (gu < gw) & (gv >= 0) & (gv < gh)
        d = depth_g[np.clip(gv, 0, gh - 1), np.clip(gu, 0, gw - 1)]
        occluded = inside & (d > 0) & (d < z - (0.1 + 0.05 * z))
        n_inside = np.add.reduceat(inside.astype(np.int64), starts)
        n_occluded = np.add.reduceat(occluded.astype(np.int64), starts)
        shown = inside & ~occluded
        ends = np.r_[starts[1:], len(z)]
        for k, t in enumerate(warp):
            t.proj_box = proj_boxes[k] if np.isfinite(proj_boxes[k, 0]) else None
            if n_both[k] >= 3:
                c0, c1 = (b0[k, :2] + b0[k, 2:]) / 2, (b1[k, :2] + b1[k, 2:]) / 2
                s0 = np.maximum(b0[k, 2:] - b0[k, :2], 1.0)
                s1 = np.maximum(b1[k, 2:] - b1[k, :2], 1.0)
                scale = np.clip(s1 / s0, 0.5, 2.0)
                t.mean[:2] += c1 - c0
                t.mean[2:4] *= scale
                t.mean[6:8] *= scale
            n = ends[k] - starts[k]
            if n_inside[k] < max(3, 0.05 * n):
                t.view = "out"  # its known part is out of view; only the 3D overlap can match it
                continue
            if n_occluded[k] > c.occluded_fraction * n_inside[k]:
                t.view = "occluded"
                continue
            sl = slice(starts[k], ends[k])
            keep = shown[sl]
            tu, tv = gu[sl][keep], gv[sl][keep]
            # the kept points are a subsample of the mask: close the gaps between them
            r = int(math.ceil(math.sqrt(max(t.mask_area_grid, 1.0) / n) / 2))
            x0, y0 = max(int(tu.min()) - r, 0), max(int(tv.min()) - r, 0)
            x1, y1 = min(int(tu.max()) + r + 1, gw), min(int(tv.max()) + r + 1, gh)
            m = np.zeros((y1 - y0, x1 - x0), np.uint8)
            m[tv - y0, tu - x0] = 1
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
        with_mask = [i for i, t in enumerate(tracks) if t.warped_mask is not None]
        if with_mask:
            wb = np.array([_grid_box(tracks[i].warped_mask) for i in with_mask]) * self._stride  # type: ignore[arg-type]
            sim[with_mask] = (1 - w) * biou[with_mask]
            hit = ((dboxes[None, :, 0] < wb[:, None, 2]) & (dboxes[None, :, 2] > wb[:, None, 0])
                   & (dboxes[None, :, 1] < wb[:, None, 3]) & (dboxes[None, :, 3] > wb[:, None, 1]))
            for k, j in zip(*np.nonzero(hit), strict=True):
                t = tracks[with_mask[k]]
                wm, dm = t.warped_mask, sel[j].grid_mask
                assert wm is not None
                inter = grid_mask_intersection(wm, dm)
                if not inter:
                    continue
                m_sim = inter / float(wm.area + dm.area - inter)
                if t.truncated:
                    # more of a border-cut object comes into view: the old part lies inside the new mask
                    m_sim = max(m_sim, _CONTAINMENT_WEIGHT * inter / max(wm.area, 1))
                sim[with_mask[k], j] += w * m_sim
        # 3D consistency: the segment's centroid must lie near the track's last centroid
        tc = np.array([t.centroid_xyz for t in tracks])
        dc = np.array([d.centroid_xyz for d in sel])
        dist = np.linalg.norm(tc[:, None, :] - dc[None, :, :], axis=-1)
        extent = np.maximum(np.array([t.extent_m for t in tracks])[:, None], np.array([d.extent_m for d in sel])[None, :])
        gate = c.centroid_gate_m + c.centroid_gate_extent * extent
        far = np.isfinite(dist) & (dist > gate)
        # at the image border the seen parts of an object change: compare the surfaces in 3D
        border = [j for j, d in enumerate(sel) if d.truncated and len(d.points_world)]
        for i, t in enumerate(tracks):
            if t.view == "out":
                sim[i] = 0.0
            if not border or not (t.view == "out" or t.truncated) or len(t.points_world) < 3:
                continue
            pb = t.proj_box
            if pb is None:
                continue
            margin = 0.15 * max(self._width, self._height)  # the unseen part lies beside the seen one
            tree = None
            for j in border:
                db = dboxes[j]
                if (sim[i, j] <= 1.0 - thresh and not far[i, j] and db[0] < pb[2] + margin and db[2] > pb[0] - margin
                        and db[1] < pb[3] + margin and db[3] > pb[1] - margin):
                    if tree is None:
                        from scipy.spatial import cKDTree

                        tree = cKDTree(t.points_world)
                    radius = max(0.04, 0.1 * t.extent_m)
                    q = sel[j].points_world
                    q = q[:: max(1, len(q) // 100)]  # a hundred points measure the overlap well enough
                    near_d, _ = tree.query(q, k=1, distance_upper_bound=radius)
                    sim[i, j] = max(sim[i, j], _CONTAINMENT_WEIGHT * float(np.isfinite(near_d).mean()))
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

    def _merge_duplicates(self) -> None:
        """Drop a track whose warped mask covers the same pixels as an older one's (one object, two ids).

        Two tracks on one object alternate forever otherwise (the unmatched one is re-anchored to
        its exact warped mask and wins the next frame). The track with fewer observations goes.
        """
        vis = [t for t in self._tracks if t.view == "visible" and t.warped_mask is not None]
        if len(vis) < 2:
            return
        vis.sort(key=lambda t: (-t.n_obs, t.track_id))  # the first of a pair is kept
        cen = np.array([t.centroid_xyz for t in vis])
        box = np.array([_grid_box(t.warped_mask) for t in vis])  # type: ignore[arg-type]
        close = np.linalg.norm(cen[:, None] - cen[None, :], axis=-1) < self.config.centroid_gate_m
        close &= ((box[:, None, 0] < box[None, :, 2]) & (box[:, None, 2] > box[None, :, 0])
                  & (box[:, None, 1] < box[None, :, 3]) & (box[:, None, 3] > box[None, :, 1]))
        gone: dict[int, int] = {}
        for a_i, b_i in zip(*np.nonzero(np.triu(close, 1)), strict=True):
            a, b = vis[a_i], vis[b_i]
            if a.track_id in gone or b.track_id in gone:
                continue
            if grid_mask_iou(a.warped_mask, b.warped_mask) > _DUPLICATE_IOU:  # type: ignore[arg-type]
                gone[b.track_id] = a.track_id
        if not gone:
            return
        for t in self._tracks:
            if t.track_id in gone:
                self.removed.append(TrackInfo(t.track_id, t.n_obs, t.first_frame, t.last_frame, t.lost,
                                              merged_into=gone[t.track_id]))
                self.counts.merged += 1
        self._tracks = [t for t in self._tracks if t.track_id not in gone]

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
