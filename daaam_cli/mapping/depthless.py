"""Objects without depth: detections where the sensor measured nothing, placed by triangulation.

A structured-light or time-of-flight camera returns no depth on a steel sink, a black
counter top, glass or a lit screen, so the segmenter has no pixels there and the map holds no
object, however often the detector names one. Such a detection still fixes a ray: from the
camera centre through the centre of its box. Seen from several places, the rays of one object
meet at it.

On every detector frame, each detection at least ``min_score`` confident becomes a
:class:`BoxRay` when its box

* has depth on at most ``max_depth_share`` of its pixels (elsewhere the segments place things),
* is held by the frame's tracked segments on at most ``max_claimed`` of its pixels, and
* keeps ``border_px`` from the image border (a cut box's centre is not the object's).

At the end of the map stage (:func:`triangulate`), per class: a point where the rays of at
least ``min_views`` frames pass within ``ray_tolerance_m`` (+ ``ray_tolerance_per_m`` per
metre of range), their boxes agreeing in size there (``max_size_ratio``), is an object, when
the two of those rays furthest apart make at least ``min_parallax_deg`` (without parallax the
range along the rays is unknown). The point is the least-squares point nearest the rays, found
by RANSAC over pairs of rays and refitted on their inliers, in front of every camera within
``max_range_m``; the object's rays are then set aside and the next one sought.

:func:`depthless_fragment` makes a fragment of it: its points are the box of its most
confident view back-projected at the object's range (``grid`` × ``grid`` pixels, with their
colours), a flat stand-in for a surface the sensor did not measure, as wide and tall as the
box; its observations are its boxes (the masks: their pixels), so describe looks at it, and
each view's detection is a class vote.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from daaam_cli.core.config_fields import doc
from daaam_cli.core.types import RGBDFrame
from daaam_cli.mapping.lift import Fragment


@dataclass
class DepthlessConfig:
    """Detections where the depth has nothing, placed by triangulating their rays (see
    :mod:`daaam_cli.mapping.depthless`)."""

    enabled: bool = field(default=True, metadata=doc(
        "Make objects of detections the depth has nothing of (a steel sink, a black screen), where the rays "
        "through their boxes from several views meet."))
    min_score: float = field(default=0.3, metadata=doc("Detections at least this confident give rays."))
    max_depth_share: float = field(default=0.4, metadata=doc(
        "A box gives a ray when at most this share of its pixels has depth ..."))
    max_claimed: float = field(default=0.3, metadata=doc(
        "... at most this share of them is held by the frame's tracked segments ..."))
    border_px: int = field(default=3, metadata=doc(
        "... and it keeps this many pixels from the image border (a cut box's centre is not the object's)."))
    min_views: int = field(default=5, metadata=doc("An object needs the rays of at least this many frames ..."))
    min_parallax_deg: float = field(default=5.0, metadata=doc(
        "... the two furthest apart at least this many degrees apart (the range along parallel rays is unknown)."))
    ray_tolerance_m: float = field(default=0.05, metadata=doc(
        "A ray passes through the object when it comes this close to its point ..."))
    ray_tolerance_per_m: float = field(default=0.03, metadata=doc(
        "... plus this much per metre of range (a box's centre is a few pixels off), metres per metre."))
    max_range_m: float = field(default=8.0, metadata=doc("The point lies within this range of every camera."))
    max_size_ratio: float = field(default=1.6, metadata=doc(
        "... and its box, at the point's range, is within this factor of the median size across of the point's "
        "rays (one object has one size)."))
    hypotheses: int = field(default=400, metadata=doc(
        "Pairs of rays tried per object sought (all pairs, when there are fewer)."))
    grid: int = field(default=16, metadata=doc("The stand-in surface: this many × this many points."))


@dataclass(frozen=True)
class BoxRay:
    """One detection as a ray in the world frame, with the colours of its box on a grid."""

    frame_index: int
    stamp_ns: int
    class_id: int
    score: float
    box_xyxy: tuple[int, int, int, int]  # pixels, exclusive max
    origin_xyz: np.ndarray  # (3,) camera centre, world
    direction_xyz: np.ndarray  # (3,) unit, world: through the box centre
    grid_dirs_xyz: np.ndarray  # (G*G, 3) unit, world: through the grid pixels of the box
    size_rad: float  # the box's diagonal, as an angle (radians)
    grid_rgb: np.ndarray  # (G*G, 3) uint8


@dataclass(frozen=True)
class DepthlessObject:
    class_id: int
    position_xyz: np.ndarray  # (3,) world, metres
    rays: tuple[BoxRay, ...]  # in frame order
    parallax_deg: float
    rms_m: float  # the rays' RMS distance from the point


def _world_dirs(frame: RGBDFrame, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    k = frame.intrinsics
    cam = np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u)], axis=-1)
    world = cam @ np.asarray(frame.T_world_cam, dtype=np.float64)[:3, :3].T
    return world / np.linalg.norm(world, axis=-1, keepdims=True)


def box_rays(frame: RGBDFrame, boxes_xyxy: np.ndarray, class_ids: np.ndarray, scores: np.ndarray,
             claimed: np.ndarray, cfg: DepthlessConfig) -> list[BoxRay]:
    """The rays of a frame's detections whose boxes the depth and the segments leave empty.
    ``claimed``: (H, W) bool, the pixels the frame's tracked segments hold."""
    if not cfg.enabled or len(scores) == 0:
        return []
    h, w = frame.depth_m.shape
    depth = np.asarray(frame.depth_m)
    origin = np.asarray(frame.T_world_cam, dtype=np.float64)[:3, 3].copy()
    out = []
    for box, cid, score in zip(np.asarray(boxes_xyxy), np.asarray(class_ids), np.asarray(scores), strict=True):
        if score < cfg.min_score:
            continue
        x0, y0 = int(np.floor(box[0])), int(np.floor(box[1]))
        x1, y1 = int(np.ceil(box[2])), int(np.ceil(box[3]))
        b = cfg.border_px
        if x0 < b or y0 < b or x1 > w - b or y1 > h - b or x1 - x0 < 4 or y1 - y0 < 4:
            continue
        d = depth[y0:y1, x0:x1]
        n = d.size
        if np.count_nonzero(np.isfinite(d) & (d > 0)) > cfg.max_depth_share * n:
            continue
        if np.count_nonzero(claimed[y0:y1, x0:x1]) > cfg.max_claimed * n:
            continue
        g = max(2, int(cfg.grid))
        us = x0 + (np.arange(g) + 0.5) * (x1 - x0) / g
        vs = y0 + (np.arange(g) + 0.5) * (y1 - y0) / g
        uu, vv = np.meshgrid(us, vs)
        uu, vv = uu.ravel(), vv.ravel()
        rgb = frame.rgb[np.clip(vv.astype(np.int64), 0, h - 1), np.clip(uu.astype(np.int64), 0, w - 1)]
        dirs = _world_dirs(frame, np.append(uu, (x0 + x1) / 2.0), np.append(vv, (y0 + y1) / 2.0))  # grid, centre
        size = float(np.hypot((x1 - x0) / frame.intrinsics.fx, (y1 - y0) / frame.intrinsics.fy))
        out.append(BoxRay(int(frame.index), int(frame.stamp_ns), int(cid), float(score), (x0, y0, x1, y1),
                          origin, dirs[-1], dirs[:-1], size, np.asarray(rgb, np.uint8).reshape(-1, 3)))
    return out


def nearest_point(origins: np.ndarray, directions: np.ndarray) -> np.ndarray | None:
    """The least-squares point nearest the rays (origins, unit directions: (N, 3)); None when
    they are (near) parallel."""
    proj = np.eye(3)[None] - directions[:, :, None] * directions[:, None, :]
    a, b = proj.sum(axis=0), np.einsum("nij,nj->i", proj, origins)
    if np.linalg.cond(a) > 1e8:
        return None
    return np.linalg.solve(a, b)


def ray_distances(point: np.ndarray, origins: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(distance of ``point`` from each ray, its range along the ray), metres."""
    rel = point[None] - origins
    along = np.einsum("nj,nj->n", rel, directions)
    return np.linalg.norm(rel - along[:, None] * directions, axis=1), along


def _parallax_deg(directions: np.ndarray) -> float:
    cos = np.clip(directions @ directions.T, -1.0, 1.0)
    return float(np.degrees(np.arccos(cos.min())))


def triangulate(rays: list[BoxRay], cfg: DepthlessConfig, seed: int = 0) -> list[DepthlessObject]:
    """The objects the rays meet at (see the module docstring), per class, most rays first."""
    out: list[DepthlessObject] = []
    rng = np.random.default_rng(seed)
    for cid in sorted({r.class_id for r in rays}):
        left = [r for r in rays if r.class_id == cid]
        while len({r.frame_index for r in left}) >= cfg.min_views:
            found = _best_object(left, cfg, rng)
            if found is None:
                break
            out.append(found)
            taken = {id(r) for r in found.rays}
            left = [r for r in left if id(r) not in taken]
    return sorted(out, key=lambda o: (-len(o.rays), o.class_id))


def _inliers(point: np.ndarray, origins: np.ndarray, dirs: np.ndarray, sizes_rad: np.ndarray,
             cfg: DepthlessConfig) -> np.ndarray:
    """The rays through ``point``, of the boxes whose size across there agrees with the rest."""
    dist, along = ray_distances(point, origins, dirs)
    near = (along > 0.1) & (along <= cfg.max_range_m) & (dist <= cfg.ray_tolerance_m + cfg.ray_tolerance_per_m * along)
    if near.any():
        size_m = sizes_rad * along
        ratio = size_m / np.median(size_m[near])
        near &= (ratio <= cfg.max_size_ratio) & (ratio >= 1.0 / cfg.max_size_ratio)
    return near


def _best_object(rays: list[BoxRay], cfg: DepthlessConfig, rng: np.random.Generator) -> DepthlessObject | None:
    origins = np.stack([r.origin_xyz for r in rays])
    dirs = np.stack([r.direction_xyz for r in rays])
    sizes = np.asarray([r.size_rad for r in rays])
    frames = np.asarray([r.frame_index for r in rays])
    n = len(rays)
    if n * (n - 1) // 2 <= cfg.hypotheses:
        pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
    else:  # drawn, never listed: a long recording may hold thousands of rays of one class
        first = rng.integers(0, n, cfg.hypotheses)
        pairs = list(zip(first.tolist(), ((first + rng.integers(1, n, cfg.hypotheses)) % n).tolist(), strict=True))
    min_cos = np.cos(np.radians(1.0))  # a pair needs some parallax to fix a point at all
    best, best_key = None, (0, 0.0)
    for i, j in pairs:
        if dirs[i] @ dirs[j] > min_cos:
            continue
        point = nearest_point(origins[[i, j]], dirs[[i, j]])
        if point is None:
            continue
        inl = _inliers(point, origins, dirs, sizes, cfg)
        key = (len(set(frames[inl].tolist())), float(-np.sum(ray_distances(point, origins[inl], dirs[inl])[0])))
        if key > best_key:
            best, best_key = inl, key
    if best is None:
        return None
    for _ in range(3):  # refit on the inliers, then take the inliers of the refitted point
        point = nearest_point(origins[best], dirs[best])
        if point is None:
            return None
        refit = _inliers(point, origins, dirs, sizes, cfg)
        if not refit.any() or np.array_equal(refit, best):
            break
        best = refit
    views = len(set(frames[best].tolist()))
    parallax = _parallax_deg(dirs[best])
    if views < cfg.min_views or parallax < cfg.min_parallax_deg:
        return None
    dist, _ = ray_distances(point, origins[best], dirs[best])
    chosen = tuple(r for r, keep in zip(rays, best, strict=True) if keep)
    return DepthlessObject(chosen[0].class_id, point, chosen, parallax, float(np.sqrt(np.mean(dist ** 2))))


def stand_in_points(obj: DepthlessObject) -> tuple[np.ndarray, np.ndarray]:
    """(points (G*G, 3) float32, colours (G*G, 3) uint8): the box of the object's most
    confident view back-projected onto the plane through its point facing that camera."""
    ray = max(obj.rays, key=lambda r: (r.score, -r.frame_index))
    rng_m = float((obj.position_xyz - ray.origin_xyz) @ ray.direction_xyz)
    scale = rng_m / np.clip(ray.grid_dirs_xyz @ ray.direction_xyz, 1e-3, None)
    pts = ray.origin_xyz[None] + ray.grid_dirs_xyz * scale[:, None]
    return pts.astype(np.float32), ray.grid_rgb.copy()


def depthless_fragment(obj: DepthlessObject, fragment_id: int, track_id: int) -> Fragment:
    """A static fragment of ``obj``: its stand-in points, one observation per view."""
    pts, rgb = stand_in_points(obj)
    lo, hi = pts.min(axis=0).astype(np.float64), pts.max(axis=0).astype(np.float64)
    rays = obj.rays
    side = float(np.max(hi - lo))
    return Fragment(
        fragment_id=int(fragment_id), track_id=int(track_id), num_obs=len(rays),
        first_frame_index=rays[0].frame_index, last_frame_index=rays[-1].frame_index,
        first_stamp_ns=rays[0].stamp_ns, last_stamp_ns=rays[-1].stamp_ns,
        centroid_xyz=(lo + hi) / 2.0, bbox_min_xyz=lo, bbox_max_xyz=hi, extent_xyz=hi - lo,
        points_xyz=pts, points_rgb=rgb,
        obs_frame_index=np.asarray([r.frame_index for r in rays], np.int64),
        obs_stamp_ns=np.asarray([r.stamp_ns for r in rays], np.int64),
        obs_centroid_xyz=np.repeat(np.asarray(obj.position_xyz, np.float64)[None], len(rays), axis=0),
        obs_pixel_area=np.asarray([(r.box_xyxy[2] - r.box_xyxy[0]) * (r.box_xyxy[3] - r.box_xyxy[1]) for r in rays],
                                  np.int64),
        obs_bbox_xyxy=np.asarray([r.box_xyxy for r in rays], np.int32).reshape(-1, 4),
        obs_extent_m=np.full(len(rays), side),
        is_dynamic=False, centroid_spread_m=0.0, displacement_m=0.0, depthless=True)
