"""Default segmenter: geometric RGB-D segmentation on the CPU, with no learned weights.

Per frame, at a reduced working resolution (``work_width_px``: 320×240 for 640×480 input;
normals and planes at half of that):

1. Back-project the depth to camera-frame points; normals from smoothed point differences.
2. Planes by normal-guided one-point RANSAC, each judged as a whole. *Background*: the
   floor (horizontal, facing up, nothing seen below it, within ``floor_height_tol_m`` of the
   lowest such plane seen so far), the ceiling (facing down, above the camera) and walls
   (vertical, wider than ``wall_min_width_m``, or at least 0.8 m wide and reaching
   ``wall_min_height_m`` above the floor). Lower vertical planes such as cabinet fronts stay
   objects. Walls are remembered in the world frame (plane and extent): later, a narrow
   vertical plane in a known wall's plane, or a segment whose points lie almost all in it (the
   strip of wall beside a door or between two cabinets, too small to be found as a plane), is
   background too. The up direction comes from the caller or is estimated online (camera up
   vectors, refined by the normals of the dominant horizontal planes), so no axis
   convention of the world is assumed. Large horizontal foreground planes (table tops,
   counters; remembered in the world frame, so a table seen at the border still counts) are
   *support surfaces*: cut from what stands on them, not from their own legs.
3. The remaining pixels are split at depth discontinuities, concave creases (convex creases
   such as box corners never cut), colour edges in chromaticity (so the shaded faces of one
   object stay together) and support-surface borders. Connected components of the rest
   are grown back into the boundary pixels, tiny ones are dropped, and the label image is
   upsampled to the input resolution. The score favours compact, thick segments with
   valid depth.

The segmenter keeps a little state across frames (up direction, floor height, support
surfaces, walls), so call it in frame order; it is deterministic for a given sequence.
"""

from __future__ import annotations

import math
from typing import Any

import cv2
import numpy as np

from daaam_cli.core.types import RGBDFrame
from daaam_cli.errors import ConfigError
from daaam_cli.mapping.config import SegmenterConfig
from daaam_cli.mapping.segment import Segment, scaled_min_area

_HORIZONTAL_COS = math.cos(math.radians(15.0))
_VERTICAL_SIN = math.sin(math.radians(15.0))
_RANSAC_HYPOTHESES = 40
_RANSAC_SAMPLES = 1500
_NORMAL_COS = math.cos(math.radians(25.0))
_K3 = np.ones((3, 3), np.uint8)
_CEILING_ABOVE_CAMERA_M = 0.5
_WALL_NARROWEST_M = 0.8


def _unit(v: np.ndarray) -> np.ndarray:
    return v / max(float(np.linalg.norm(v)), 1e-12)


def _shift_pairs(axis: int, r: int) -> tuple[tuple[slice, slice], tuple[slice, slice], tuple[slice, slice]]:
    """Index tuples (a, b, mid) so that a[i] and b[i] are 2r pixels apart along ``axis``."""
    a = [slice(None), slice(None)]
    b = [slice(None), slice(None)]
    m = [slice(None), slice(None)]
    a[axis] = slice(0, -2 * r)
    b[axis] = slice(2 * r, None)
    m[axis] = slice(r, -r)
    return (a[0], a[1]), (b[0], b[1]), (m[0], m[1])


class _Points:
    """Camera-frame points of a depth image at one resolution (separate x, y, z planes)."""

    def __init__(self, depth: np.ndarray, valid: np.ndarray, fx: float, fy: float, cx: float, cy: float) -> None:
        h, w = depth.shape
        self.fx, self.fy = fx, fy
        self.Z = depth
        self.X = depth * ((np.arange(w, dtype=np.float32) - cx) / fx)[None, :]
        self.Y = depth * ((np.arange(h, dtype=np.float32) - cy) / fy)[:, None]
        self.valid = valid

    def flat(self) -> np.ndarray:
        return np.stack([self.X.ravel(), self.Y.ravel(), self.Z.ravel()], axis=1)


def _resize_nearest(img: np.ndarray, w: int, h: int) -> np.ndarray:
    if img.dtype == bool:
        return cv2.resize(img.view(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST).view(bool)
    return cv2.resize(img, (w, h), interpolation=cv2.INTER_NEAREST)


class GeometricSegmenter:
    """Depth / normal / colour segmentation with floor, wall and ceiling planes as background.

    ``up_world`` (3-vector) fixes the world's up direction (e.g. −gravity from ingest);
    without it the direction is estimated online. After each frame ``last_debug`` holds
    working-resolution masks (``background``, ``support``, ``boundary``, ``labels``) for
    debug pictures, and ``last_sightings`` the segments below ``min_area_px`` but at least
    ``sighting_min_area_px`` (not returned: too small to track, see :mod:`daaam_cli.mapping.sightings`).
    """

    def __init__(self, config: SegmenterConfig | None = None, up_world: Any = None,
                 **_context: Any) -> None:
        self.config = config or SegmenterConfig()
        up = up_world if up_world is not None else self.config.up_world
        self._up_fixed: np.ndarray | None = None
        if up is not None:
            vec = np.asarray(up, dtype=np.float64).reshape(-1)
            if vec.shape != (3,) or not np.all(np.isfinite(vec)) or np.linalg.norm(vec) < 1e-6:
                raise ConfigError(f"segmenter up_world must be a non-zero 3-vector, found {list(vec)}")
            self._up_fixed = _unit(vec)
        self._cam_up_sum = np.zeros(3)
        self._plane_up_sum = np.zeros(3)
        self._floor_height_w: float | None = None
        self._supports: list[dict[str, Any]] = []  # large horizontal surfaces seen: height, footprint
        self._walls: list[dict[str, Any]] = []  # walls seen: world normal, offset, extent along the wall
        self.last_debug: dict[str, np.ndarray] = {}
        self.last_sightings: list[Segment] = []  # the last frame's segments too small to track

    @property
    def up_world(self) -> np.ndarray | None:
        """Current world up estimate (unit 3-vector), None before the first frame."""
        if self._up_fixed is not None:
            return self._up_fixed
        if np.linalg.norm(self._plane_up_sum) > 0:
            return _unit(self._plane_up_sum)
        if np.linalg.norm(self._cam_up_sum) > 0:
            return _unit(self._cam_up_sum)
        return None

    @property
    def floor_height_m(self) -> float | None:
        """Height of the floor along :attr:`up_world` (world frame), None until a floor was seen."""
        return self._floor_height_w

    # ------------------------------------------------------------------ main
    def segment(self, frame: RGBDFrame) -> list[Segment]:
        """Segments of one frame (call in frame order: the up direction and floor are tracked)."""
        c = self.config
        H, W = frame.depth_m.shape
        scale = min(1.0, c.work_width_px / W)
        w = max(16, int(round(W * scale)) // 2 * 2)
        h = max(16, int(round(H * scale)) // 2 * 2)
        intr = frame.intrinsics

        def level(wl: int, hl: int) -> tuple[float, float, float, float]:
            sx, sy = wl / W, hl / H
            return intr.fx * sx, intr.fy * sy, (intr.cx + 0.5) * sx - 0.5, (intr.cy + 0.5) * sy - 0.5

        depth = np.nan_to_num(np.asarray(frame.depth_m, dtype=np.float32), nan=0.0, posinf=0.0, neginf=0.0)
        depth_f = _resize_nearest(depth, w, h)
        valid_f = (depth_f > 0.05) & (depth_f < c.max_depth_m)
        depth_f[~valid_f] = 0.0
        self.last_debug = {}
        self.last_sightings = []
        if np.count_nonzero(valid_f) < 0.01 * h * w:
            return []
        fine = _Points(depth_f, valid_f, *level(w, h))
        wc, hc = w // 2, h // 2
        depth_c = _resize_nearest(depth_f, wc, hc)
        coarse = _Points(depth_c, depth_c > 0, *level(wc, hc))
        nrm, nvalid = self._normals(coarse)

        T = np.asarray(frame.T_world_cam, dtype=np.float64)
        R_wc, t_wc = T[:3, :3], T[:3, 3]
        self._cam_up_sum += -R_wc[:, 1]
        rng = np.random.default_rng([c.seed, int(frame.index) & 0x7FFFFFFF])
        P = coarse.flat()
        Nf = nrm.reshape(-1, 3)
        planes = self._find_planes(P, Nf, (coarse.valid & nvalid).ravel(), coarse.Z.ravel(), (hc, wc), rng)
        up_cam = self._update_up(planes, R_wc)
        plane_id, is_support = self._classify_planes(planes, P, coarse, up_cam, R_wc, t_wc)

        background, support, below = self._refine_planes(plane_id, is_support, planes, fine)
        fg = valid_f & ~background
        crease = _resize_nearest(self._creases(coarse, nrm, nvalid), w, h)
        boundary = self._boundaries(frame.rgb, fine, fg, support, below, crease)
        labels = self._components(fg, boundary, depth_f)
        labels = self._drop_wall_pieces(labels, fine, R_wc, t_wc)
        segs = self._segments(labels, H, W, valid_f)
        self.last_debug = {"background": background, "support": support, "boundary": boundary,
                           "labels": labels}
        self.last_sightings = [s for s in segs if s.sighting]  # the frame's segments too small to track
        return [s for s in segs if not s.sighting]

    # ------------------------------------------------------------------ geometry
    @staticmethod
    def _normals(pts: _Points) -> tuple[np.ndarray, np.ndarray]:
        """(h, w, 3) unit normals facing the camera and their validity, from smoothed points."""
        vf = pts.valid.astype(np.float32)
        k = (5, 5)
        cnt = cv2.boxFilter(vf, -1, k, normalize=False, borderType=cv2.BORDER_CONSTANT)
        inv = 1.0 / np.maximum(cnt, 1.0)
        sX = cv2.boxFilter(pts.X, -1, k, normalize=False, borderType=cv2.BORDER_CONSTANT) * inv
        sY = cv2.boxFilter(pts.Y, -1, k, normalize=False, borderType=cv2.BORDER_CONSTANT) * inv
        sZ = cv2.boxFilter(pts.Z, -1, k, normalize=False, borderType=cv2.BORDER_CONSTANT) * inv
        h, w = vf.shape
        d = {}
        for name, arr in (("X", sX), ("Y", sY), ("Z", sZ)):
            ax = np.zeros((h, w), np.float32)
            ay = np.zeros((h, w), np.float32)
            ax[:, 1:-1] = arr[:, 2:] - arr[:, :-2]
            ay[1:-1] = arr[2:] - arr[:-2]
            d["x" + name], d["y" + name] = ax, ay
        nx = d["xY"] * d["yZ"] - d["xZ"] * d["yY"]
        ny = d["xZ"] * d["yX"] - d["xX"] * d["yZ"]
        nz = d["xX"] * d["yY"] - d["xY"] * d["yX"]
        norm = np.sqrt(nx * nx + ny * ny + nz * nz)
        sign = np.where(nx * pts.X + ny * pts.Y + nz * pts.Z > 0, -1.0, 1.0) / np.maximum(norm, 1e-12)
        n = np.stack([nx * sign, ny * sign, nz * sign], axis=-1).astype(np.float32)
        # a normal is trusted where its window was mostly valid and did not straddle a depth jump
        good = pts.valid & (cnt >= 12) & (norm > 1e-12) & (np.abs(sZ - pts.Z) < 0.03 + 0.03 * pts.Z)
        return n, good

    def _find_planes(self, P: np.ndarray, N: np.ndarray, usable: np.ndarray, Z: np.ndarray,
                     shape: tuple[int, int], rng: np.random.Generator) -> list[dict[str, Any]]:
        """Planes by normal-guided one-point RANSAC, largest first.

        ``P``, ``N``: (h·w, 3) points and normals of the coarse level; ``usable``: (h·w,) bool.
        Each plane: unit normal ``n`` facing the camera, offset ``d`` (n·x + d = 0), and its
        flat inlier ``mask``.
        """
        c = self.config
        cand_all = np.flatnonzero(usable)
        if cand_all.size < 100:
            return []
        remaining = usable.copy()
        min_inliers = c.plane_min_fraction * cand_all.size
        tol_all = (c.plane_inlier_m * np.maximum(Z, 1.0)).astype(np.float32)
        planes: list[dict[str, Any]] = []
        for _ in range(c.max_planes):
            cand = np.flatnonzero(remaining)
            if cand.size < min_inliers:
                break
            sample = cand if cand.size <= _RANSAC_SAMPLES else rng.choice(cand, _RANSAC_SAMPLES, replace=False)
            hyp = rng.choice(sample, min(_RANSAC_HYPOTHESES, sample.size), replace=False)
            hn = N[hyp]
            hd = -np.einsum("ij,ij->i", hn, P[hyp])
            Ps = P[sample]
            ok = (np.abs(hn @ Ps.T + hd[:, None]) < tol_all[sample][None, :]) & ((hn @ N[sample].T) > _NORMAL_COS)
            counts = ok.sum(axis=1)
            best = int(np.argmax(counts))
            if counts[best] * cand.size / sample.size < min_inliers:
                break
            inl = Ps[ok[best]]
            centre = inl.mean(axis=0)
            _, _, vt = np.linalg.svd(inl - centre, full_matrices=False)
            n = vt[2].astype(np.float64)
            if n @ centre > 0:
                n = -n
            d = -float(n @ centre)
            near = remaining & (np.abs(P @ n + d) < tol_all)
            mask = near & ((N @ n) > _NORMAL_COS)
            if mask.sum() < min_inliers:
                break
            # fill pinholes left by noisy normals (Kinect) with distance inliers
            closed = cv2.morphologyEx(mask.reshape(shape).view(np.uint8), cv2.MORPH_CLOSE, _K3).view(bool)
            mask |= near & closed.ravel()
            remaining &= ~mask
            planes.append({"n": n, "d": d, "mask": mask})
        return planes

    def _update_up(self, planes: list[dict[str, Any]], R_wc: np.ndarray) -> np.ndarray:
        """Up direction in the camera frame; refines the world estimate with horizontal planes."""
        if self._up_fixed is None:
            prior = self.up_world
            assert prior is not None
            refined = np.linalg.norm(self._plane_up_sum) > 0
            cos_gate = math.cos(math.radians(15.0 if refined else 40.0))
            for pl in planes:
                n_w = R_wc @ pl["n"]
                s = float(n_w @ prior)
                if abs(s) > cos_gate:
                    self._plane_up_sum += np.sign(s) * n_w * float(pl["mask"].sum())
        up_w = self.up_world
        assert up_w is not None
        return R_wc.T @ up_w

    def _classify_planes(self, planes: list[dict[str, Any]], P: np.ndarray, pts: _Points,
                         up_cam: np.ndarray, R_wc: np.ndarray, t_wc: np.ndarray) -> tuple[np.ndarray, dict[int, bool]]:
        """(h, w) int8 map of plane ids kept as background or support (−1 none), and which are support.

        Planes are judged as a whole (the union of their sizeable connected regions), so a wall
        cut up by posters or a floor cut up by furniture is still one wall or one floor.
        """
        c = self.config
        cam_height_w = float(t_wc @ (R_wc @ up_cam))
        h, w = pts.Z.shape
        plane_id = np.full((h, w), -1, np.int8)
        is_support: dict[int, bool] = {}
        heights = P[pts.valid.ravel()] @ up_cam  # along up, relative to the camera centre
        min_region = max(30, int(0.006 * h * w))
        pix_area = ((pts.Z / pts.fx) * (pts.Z / pts.fy)).ravel()
        for i, pl in enumerate(planes):
            n = pl["n"]
            s = float(n @ up_cam)
            nreg, reg, stats, _ = cv2.connectedComponentsWithStats(pl["mask"].reshape(h, w).view(np.uint8),
                                                                   connectivity=8)
            big = np.flatnonzero(stats[:, cv2.CC_STAT_AREA] >= min_region)
            big = big[big > 0]
            if big.size == 0:
                continue
            region = np.isin(reg, big).ravel()
            touches_top = bool(np.any(stats[big, cv2.CC_STAT_TOP] <= 3))  # border rows lack normals
            rp = P[region]
            hr = rp @ up_cam
            kind = None
            if s > _HORIZONTAL_COS:  # facing up: floor or a support surface
                h_reg = float(np.median(hr))
                tol = max(0.1, 3 * c.plane_inlier_m * float(np.median(rp[:, 2])))
                floor_like = np.count_nonzero(heights < h_reg - tol) < 0.005 * heights.size
                h_world = h_reg + cam_height_w
                if floor_like and (self._floor_height_w is None or h_world < self._floor_height_w):
                    self._floor_height_w = h_world
                floor = self._floor_height_w
                if floor_like and floor is not None and h_world < floor + c.floor_height_tol_m:
                    kind = "background"
                else:
                    cos_inc = np.abs(rp @ n) / np.maximum(np.linalg.norm(rp, axis=1), 1e-6)
                    area_m2 = float(np.sum(pix_area[region] / np.maximum(cos_inc, 0.2)))
                    if self._is_support(rp @ R_wc.T + t_wc, h_world, area_m2 >= c.support_min_area_m2):
                        kind = "support"
            elif s < -_HORIZONTAL_COS:  # facing down: the ceiling, not the underside of a table
                if float(np.median(hr)) > _CEILING_ABOVE_CAMERA_M:
                    kind = "background"
            elif abs(s) < _VERTICAL_SIN:  # vertical: a wall when wide or tall
                a = rp @ _unit(np.cross(up_cam, n))
                width = float(np.percentile(a, 99) - np.percentile(a, 1))
                top_w = float(np.percentile(hr, 99)) + cam_height_w
                floor = self._floor_height_w
                if floor is not None:
                    tall = top_w >= floor + c.wall_min_height_m or (touches_top and top_w >= floor + 1.0)
                else:
                    tall = touches_top and top_w >= cam_height_w - 0.2
                # narrow tall planes are the faces of tall objects (a person, a shelf's side), not walls
                rp_w = rp @ R_wc.T + t_wc
                if width >= c.wall_min_width_m or (tall and width >= _WALL_NARROWEST_M):
                    kind = "background"
                    if tall:  # a wide low plane (a row of cabinet fronts, a sofa's back) is no wall to remember:
                        self._remember_wall(R_wc @ n, rp_w)  # its memory would hide those cabinets ever after
                elif self._on_known_wall(R_wc @ n, rp_w):
                    kind = "background"  # a narrow piece of a wall seen whole before (above a door, beside a shelf)
            if kind is not None:
                plane_id.ravel()[region] = i
                is_support[i] = kind == "support"
        return plane_id, is_support

    def _drop_wall_pieces(self, labels: np.ndarray, pts: _Points, R_wc: np.ndarray, t_wc: np.ndarray) -> np.ndarray:
        """Labels whose points lie almost all (90 %) in a remembered wall's plane are background:
        wall pieces too small to be found as planes of their own (a strip beside a door, the
        wall above it)."""
        c = self.config
        n = int(labels.max())
        if n == 0 or not self._walls or c.wall_plane_tol_m <= 0:
            return labels
        flat = labels.ravel()
        idx = np.flatnonzero(flat)
        if idx.size > 6000:  # an even sample is enough for a 90 % test
            idx = idx[:: -(-idx.size // 6000)]
        P = np.stack([pts.X.ravel()[idx], pts.Y.ravel()[idx], pts.Z.ravel()[idx]], axis=1).astype(np.float64)
        Pw = P @ R_wc.T + t_wc
        lab = flat[idx]
        up = self.up_world
        assert up is not None
        normals = np.stack([w["n"] for w in self._walls])  # (W, 3)
        alongs = np.cross(up, normals)
        offset = Pw @ normals.T - np.array([w["d"] for w in self._walls])  # (n, W)
        along = Pw @ alongs.T
        lo = np.array([w["lo"] for w in self._walls]) - c.wall_extend_m
        hi = np.array([w["hi"] for w in self._walls]) + c.wall_extend_m
        on_wall = ((np.abs(offset) < c.wall_plane_tol_m) & (along > lo) & (along < hi)).any(axis=1)
        total = np.bincount(lab, minlength=n + 1)
        hit = np.bincount(lab, weights=on_wall, minlength=n + 1)
        drop = np.flatnonzero((total > 0) & (hit >= 0.9 * total))
        drop = drop[drop > 0]
        if drop.size == 0:
            return labels
        out = labels.copy()
        out[np.isin(out, drop)] = 0
        return out

    def _wall_frame(self, normal_w: np.ndarray, points_w: np.ndarray) -> tuple[np.ndarray, float, float, float]:
        """(horizontal unit normal, offset n·p, extent along the wall lo, hi) of a vertical plane."""
        up = self.up_world
        assert up is not None
        n = _unit(normal_w - (normal_w @ up) * up)
        if n[int(np.argmax(np.abs(n)))] < 0:  # one sign per plane, whichever way the fit faced
            n = -n
        along = points_w @ _unit(np.cross(up, n))
        return n, float(np.median(points_w @ n)), float(np.percentile(along, 1)), float(np.percentile(along, 99))

    def _remember_wall(self, normal_w: np.ndarray, points_w: np.ndarray) -> None:
        n, d, lo, hi = self._wall_frame(normal_w, points_w)
        for wall in self._walls:
            if wall["n"] @ n > math.cos(math.radians(5.0)) and abs(wall["d"] - d) < self.config.wall_plane_tol_m:
                wall["lo"], wall["hi"] = min(wall["lo"], lo), max(wall["hi"], hi)
                return
        self._walls.append({"n": n, "d": d, "lo": lo, "hi": hi})

    def _on_known_wall(self, normal_w: np.ndarray, points_w: np.ndarray) -> bool:
        """Whether a vertical plane lies in a wall remembered earlier: facing the same way,
        within ``wall_plane_tol_m`` of its plane and within ``wall_extend_m`` of its extent."""
        if not self._walls or self.config.wall_plane_tol_m <= 0:
            return False
        n, d, lo, hi = self._wall_frame(normal_w, points_w)
        for wall in self._walls:
            if wall["n"] @ n > math.cos(math.radians(10.0)) and abs(wall["d"] - d) < self.config.wall_plane_tol_m:
                if lo < wall["hi"] + self.config.wall_extend_m and hi > wall["lo"] - self.config.wall_extend_m:
                    return True
        return False

    def _is_support(self, points_w: np.ndarray, height_w: float, large: bool) -> bool:
        """Whether a horizontal region is a support surface; remembers large ones in the world frame.

        A region too small to qualify on its own (a table seen at the image border) still is one
        when it lies on a remembered support: same height within 5 cm, overlapping footprint.
        """
        up = self.up_world
        assert up is not None
        a = np.eye(3)[int(np.argmin(np.abs(up)))]
        e1 = _unit(np.cross(up, a))
        e2 = np.cross(up, e1)
        uv = points_w @ np.stack([e1, e2], axis=1)
        lo, hi = np.percentile(uv, 2, axis=0), np.percentile(uv, 98, axis=0)
        for sup in self._supports:
            if (abs(sup["height"] - height_w) < 0.05 and np.all(lo < sup["hi"] + 0.3)
                    and np.all(hi > sup["lo"] - 0.3)):
                if large:
                    sup["lo"], sup["hi"] = np.minimum(sup["lo"], lo), np.maximum(sup["hi"], hi)
                return True
        if large:
            self._supports.append({"height": height_w, "lo": lo, "hi": hi})
        return large

    def _refine_planes(self, plane_id: np.ndarray, is_support: dict[int, bool], planes: list[dict[str, Any]],
                       fine: _Points) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Background, support and below-support masks at working resolution.

        Coarse plane labels re-tested per pixel; "below support" marks pixels near a support
        surface that lie beneath its plane (away from the camera): the table's own legs and sides.
        """
        h, w = fine.Z.shape
        background = np.zeros((h, w), dtype=bool)
        support = np.zeros((h, w), dtype=bool)
        below = np.zeros((h, w), dtype=bool)
        if not is_support:
            return background, support, below
        # each kept plane claims the pixels near its coarse region (grown by three cells, the reach of the normal filter) that lie on it,
        # so object borders are decided at full working resolution
        tol = 1.2 * self.config.plane_inlier_m * np.maximum(fine.Z, 1.0)
        k7 = np.ones((7, 7), np.uint8)
        for i, sup in sorted(is_support.items(), key=lambda kv: kv[1]):
            near_c = cv2.dilate((plane_id == i).view(np.uint8), k7)
            near = _resize_nearest(near_c, w, h).view(bool) & fine.valid
            n, d = planes[i]["n"], planes[i]["d"]
            signed = n[0] * fine.X + n[1] * fine.Y + n[2] * fine.Z + d
            on = near & (np.abs(signed) < tol)
            if sup:
                support |= on & ~background
                # what stands on the surface (mugs) rises above it, towards the camera; legs hang below
                below |= near & (signed <= -tol)
            else:
                background |= on
        background = cv2.morphologyEx(background.view(np.uint8), cv2.MORPH_CLOSE, _K3).view(bool) & fine.valid
        return background, support & ~background, below

    def _creases(self, pts: _Points, nrm: np.ndarray, nvalid: np.ndarray) -> np.ndarray:
        """Concave creases: normals two pixels apart that turn towards each other by > the threshold."""
        h, w = pts.Z.shape
        out = np.zeros((h, w), dtype=bool)
        cos_t = math.cos(math.radians(self.config.concave_edge_deg))
        P = (pts.X, pts.Y, pts.Z)
        for axis in (0, 1):
            a, b, m = _shift_pairs(axis, 1)
            n1, n2 = nrm[a], nrm[b]
            cosang = (n1 * n2).sum(-1)
            conv = sum((n1[..., k] - n2[..., k]) * (P[k][a] - P[k][b]) for k in range(3))
            out[m] |= nvalid[a] & nvalid[b] & (cosang < cos_t) & (conv < 0)
        return out

    # ------------------------------------------------------------------ boundaries
    def _boundaries(self, rgb: np.ndarray, fine: _Points, fg: np.ndarray, support: np.ndarray,
                    below: np.ndarray, crease: np.ndarray) -> np.ndarray:
        """Pixels that separate segments: depth jumps, concave creases, colour edges, support borders."""
        c = self.config
        depth = fine.Z
        h, w = depth.shape
        boundary = crease.copy()
        thr = c.depth_edge_abs_m + c.depth_edge_rel * depth
        jx = np.abs(depth[:, 1:] - depth[:, :-1]) > np.minimum(thr[:, 1:], thr[:, :-1])
        jy = np.abs(depth[1:] - depth[:-1]) > np.minimum(thr[1:], thr[:-1])
        boundary[:, 1:] |= jx
        boundary[:, :-1] |= jx
        boundary[1:] |= jy
        boundary[:-1] |= jy
        small = cv2.resize(rgb, (w, h), interpolation=cv2.INTER_AREA)
        small = cv2.GaussianBlur(small, (3, 3), 0).astype(np.float32)
        total = small.sum(axis=-1)
        inv = 200.0 / (total + 30.0)  # the offset damps chromaticity noise of dark pixels
        feats = (small[..., 0] * inv, small[..., 1] * inv, total * (c.color_intensity_weight / 3.0))
        e2 = np.zeros((h, w), np.float32)
        ey = np.zeros((h, w), np.float32)
        for arr in feats:
            e2[:, 1:-1] += (arr[:, 2:] - arr[:, :-2]) ** 2
            ey[1:-1] += (arr[2:] - arr[:-2]) ** 2
        boundary |= np.maximum(e2, ey) > c.color_edge ** 2
        if support.any():
            # cut support surfaces from what stands on them, not from their own legs and sides
            sup = support.view(np.uint8)
            ring_out = cv2.dilate(sup, _K3).view(bool) & ~support & ~below
            ring_in = support & cv2.dilate(ring_out.view(np.uint8), _K3).view(bool)
            boundary |= ring_out | ring_in
        return boundary & fg

    def _components(self, fg: np.ndarray, boundary: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """(h, w) int32 labels (0 = none): components of the interior, grown into the boundary."""
        c = self.config
        interior = (fg & ~boundary).view(np.uint8)
        _, labels = cv2.connectedComponents(interior, connectivity=4, ltype=cv2.CV_32S)
        thr = c.depth_edge_abs_m + c.depth_edge_rel * depth
        for _ in range(3):
            todo = fg & (labels == 0)
            if not todo.any():
                break
            grown = labels.copy()
            for axis in (0, 1):
                for fwd in (True, False):
                    if axis == 1:
                        dst = (slice(None), slice(1, None)) if fwd else (slice(None), slice(0, -1))
                        src = (slice(None), slice(0, -1)) if fwd else (slice(None), slice(1, None))
                    else:
                        dst = (slice(1, None), slice(None)) if fwd else (slice(0, -1), slice(None))
                        src = (slice(0, -1), slice(None)) if fwd else (slice(1, None), slice(None))
                    take = (todo[dst] & (grown[dst] == 0) & (labels[src] > 0)
                            & (np.abs(depth[src] - depth[dst]) < thr[dst]))
                    gd = grown[dst]
                    gd[take] = labels[src][take]
            labels = grown
        return labels

    def _segments(self, labels: np.ndarray, H: int, W: int, valid: np.ndarray) -> list[Segment]:
        """Full-resolution segments of the labels that pass the size limits, with scores."""
        from scipy import ndimage

        c = self.config
        h, w = labels.shape
        n = int(labels.max())
        if n == 0:
            return []
        sx, sy = W / w, H / h
        min_area_full = scaled_min_area(c, H, W)
        sighting_full = scaled_min_area(c, H, W, c.sighting_min_area_px) if 0 < c.sighting_min_area_px \
            < c.min_area_px else min_area_full
        areas = np.bincount(labels.ravel(), minlength=n + 1)
        limit_lo = 0.8 * sighting_full / (sx * sy)
        limit_hi = c.max_area_fraction * h * w
        full = _resize_nearest(labels.astype(np.uint16) if n < 65535 else labels.astype(np.float32), W, H)
        out: list[Segment] = []
        for k, sl in enumerate(ndimage.find_objects(labels), start=1):
            if sl is None or not (limit_lo <= areas[k] <= limit_hi):
                continue
            y0, y1, x0, x1 = sl[0].start, sl[0].stop, sl[1].start, sl[1].stop
            Y0, Y1 = int(y0 * sy), min(H, int(math.ceil(y1 * sy)))
            X0, X1 = int(x0 * sx), min(W, int(math.ceil(x1 * sx)))
            crop = full[Y0:Y1, X0:X1] == k
            area = int(np.count_nonzero(crop))
            if area < sighting_full:
                continue
            mask = np.zeros((H, W), dtype=bool)
            mask[Y0:Y1, X0:X1] = crop
            if area < min_area_full:  # a sighting: its pixels are all it needs
                out.append(Segment(mask=mask, box_xyxy=np.array([X0, Y0, X1, Y1], np.float64), score=0.0,
                                   area_px=area, sighting=True))
                continue
            rows = np.flatnonzero(crop.any(axis=1))
            cols = np.flatnonzero(crop.any(axis=0))
            box = np.array([X0 + cols[0], Y0 + rows[0], X0 + cols[-1] + 1, Y0 + rows[-1] + 1], dtype=np.float64)
            fill = area / max(1.0, float((box[2] - box[0]) * (box[3] - box[1])))
            valid_frac = float(valid[y0:y1, x0:x1].mean())
            size = min(1.0, area / (10.0 * min_area_full))
            # thin slivers (mixed pixels along depth edges) are rarely objects
            thickness = area / max(1.0, float(max(box[2] - box[0], box[3] - box[1])))
            thin = min(1.0, thickness / (0.025 * math.sqrt(H * W)))
            score = (0.35 + 0.45 * fill + 0.2 * size) * (0.6 + 0.4 * valid_frac) * (0.3 + 0.7 * thin)
            out.append(Segment(mask=mask, box_xyxy=box, score=float(np.clip(score, 0.0, 1.0)), area_px=area))
        out.sort(key=lambda s: -s.area_px)
        return out
