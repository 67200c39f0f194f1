"""Coarse per-frame depth views kept for tests done after the last frame.

Each mapped frame leaves a :class:`DepthView`: its pose, intrinsics and a min-pooled depth
image (the nearest surface in each ``scale``×``scale`` block, 40×30 at 640×480). Two questions
are asked of them at the end of the map stage:

- **place visibility** (:func:`in_view`): was a place's floor point in view and unoccluded, and
  when (first / last seen of a place);
- **seen through** (:func:`seen_through_votes`): where an object's surface was seen at one time,
  did a later frame look straight through that point? Min pooling keeps this conservative: a
  block counts as seen through only when even its nearest return lies beyond the point. A
  static object's surface stays "consistent" (a return at its depth); the space a moved object
  left is "seen through". The lifter uses it to confirm that a fragment whose centre travelled
  really moved (a long counter seen piece by piece also has a travelling centroid);
- **seen empty** (:func:`first_seen_empty`): when a static object's place was first looked
  through after it was last observed (it was taken away): its placement's ``absent_since_s``.
  A flat object (a book on a cabinet) leaves no hole to look through: the cabinet's top lies a
  few centimetres behind where the book was. Views taken every ``absence_every_s`` also keep a
  coarse colour image (block means), and a place whose colour changed in two such views in a
  row, where the depth still shows a surface, is seen empty too. Only blocks inside the object's
  projection vote (its edges blend into what lies around it);
- **seen empty before** (:func:`last_seen_empty_before`): the same test backwards in time, the
  last view before an object was first observed that looked through its place (it was not there
  yet: it was put there later). A sighting before that is of something else.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from daaam_cli.core.types import RGBDFrame


@dataclass
class DepthView:
    stamp_ns: int
    T_world_cam: np.ndarray  # (4, 4)
    K: np.ndarray  # (3, 3)
    size: tuple[int, int]  # (width, height) of the full image
    depth_small: np.ndarray  # (h, w) float32 min-pooled depth, 0 = none
    scale: int
    rgb_small: np.ndarray | None = None  # (h', w', 3) uint8 block-mean colour, when kept
    rgb_scale: int = 0  # its block size, pixels


def make_view(frame: RGBDFrame, scale: int = 16, colour_block_px: int = 0) -> DepthView:
    """The frame's view; ``colour_block_px`` > 0 also keeps its colour as block means."""
    d = np.where(frame.depth_m > 0, frame.depth_m, np.inf)
    h, w = d.shape
    hs, ws = h // scale, w // scale
    small = d[: hs * scale, : ws * scale].reshape(hs, scale, ws, scale).min(axis=(1, 3))
    small = np.where(np.isfinite(small), small, 0.0).astype(np.float32)
    rgb_small = None
    if colour_block_px > 0 and frame.rgb.shape[:2] == (h, w):
        c = colour_block_px
        hc, wc = h // c, w // c
        rgb_small = frame.rgb[: hc * c, : wc * c].reshape(hc, c, wc, c, 3).mean(axis=(1, 3)).astype(np.uint8)
    return DepthView(frame.stamp_ns, np.asarray(frame.T_world_cam), frame.intrinsics.K, (w, h), small, scale,
                     rgb_small, colour_block_px if rgb_small is not None else 0)


def project(view: DepthView, points_xyz: np.ndarray, min_depth_m: float = 0.1,
            max_depth_m: float = np.inf) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World points → (indices of the points inside the image within the depth range, their
    depth along the optical axis, the view's min-pooled depth at their block; 0 = no return)."""
    R = view.T_world_cam[:3, :3]
    p_cam = (np.asarray(points_xyz, dtype=np.float64) - view.T_world_cam[:3, 3]) @ R
    z = p_cam[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = view.K[0, 0] * p_cam[:, 0] / z + view.K[0, 2]
        v = view.K[1, 1] * p_cam[:, 1] / z + view.K[1, 2]
    ok = (z > min_depth_m) & (z < max_depth_m) & (u >= 0) & (u < view.size[0]) & (v >= 0) & (v < view.size[1])
    idx = np.flatnonzero(ok)
    ui = np.clip((u[idx] // view.scale).astype(int), 0, view.depth_small.shape[1] - 1)
    vi = np.clip((v[idx] // view.scale).astype(int), 0, view.depth_small.shape[0] - 1)
    return idx, z[idx], view.depth_small[vi, ui]


def in_view(view: DepthView, points_xyz: np.ndarray, max_depth_m: float, occlusion_margin_m: float = 0.5) -> np.ndarray:
    """Indices of the points in view and not hidden behind a nearer surface."""
    idx, z, d = project(view, points_xyz, max_depth_m=max_depth_m)
    return idx[(d > 0) & (z <= d + occlusion_margin_m)]


def seen_through_votes(views: list[DepthView], points_xyz: np.ndarray, last_seen_ns: np.ndarray,
                       through_margin_m: float = 0.1, consistent_margin_m: float = 0.05, after_s: float = 1.0,
                       max_depth_m: float = 4.0) -> tuple[int, int]:
    """(through, consistent) votes over the views (in time order) taken at least ``after_s`` after each point
    was last observed: "through" when the view's nearest return in the point's block lies more
    than ``through_margin_m`` beyond it, "consistent" when a return lies within
    ``consistent_margin_m`` of it (tight: an object taken off a table leaves the table top a few
    centimetres behind its lowest points).
    Blocks with a nearer surface (occluded) or no return do not vote."""
    pts = np.asarray(points_xyz, dtype=np.float64).reshape(-1, 3)
    seen = np.asarray(last_seen_ns, dtype=np.int64).reshape(-1)
    through = consistent = 0
    if pts.shape[0] == 0:
        return 0, 0
    wait_ns = int(after_s * 1e9)
    stamps = np.fromiter((v.stamp_ns for v in views), dtype=np.int64, count=len(views))
    # views are in time order: none before the earliest point may vote
    first = int(np.searchsorted(stamps, int(seen.min()) + wait_ns, side="right"))
    for view in views[first:]:
        later = np.flatnonzero(view.stamp_ns > seen + wait_ns)
        if later.size == 0:
            continue
        _, z, d = project(view, pts[later], min_depth_m=0.3, max_depth_m=max_depth_m)
        ret = d > 0
        through += int(np.count_nonzero(ret & (d > z + through_margin_m)))
        consistent += int(np.count_nonzero(ret & (np.abs(d - z) <= consistent_margin_m)))
    return through, consistent


def _colour_votes(view: DepthView, uv: np.ndarray, z: np.ndarray, d: np.ndarray, rgb: np.ndarray,
                  change: float, occlusion_margin_m: float) -> tuple[int, int]:
    """(changed, same) colour blocks of one object's projected points in a view with colour:
    blocks inside its projection (the hit blocks, closed by one block, then shrunk by two) where
    the depth shows a surface no nearer than ``occlusion_margin_m`` in front of the points, whose
    colour's chromaticity differs from the points' own by more than ``change`` (changed) or by at
    most half of it (same)."""
    import cv2

    from daaam_cli.core.classes import chromaticity

    cs = view.rgb_scale
    bu, bv = (uv[:, 0] // cs).astype(np.int64), (uv[:, 1] // cs).astype(np.int64)
    hc, wc = view.rgb_small.shape[:2]
    ok = (bu < wc) & (bv < hc) & (d > 0) & (d >= z - occlusion_margin_m)
    if np.count_nonzero(ok) < 3:
        return 0, 0
    bu, bv, rgb = bu[ok], bv[ok], rgb[ok]
    u0, v0 = bu.min() - 2, bv.min() - 2
    hit = np.zeros((bv.max() - v0 + 3, bu.max() - u0 + 3), np.uint8)
    hit[bv - v0, bu - u0] = 1
    closed = cv2.dilate(hit, np.ones((3, 3), np.uint8))
    inside = cv2.erode(closed, np.ones((5, 5), np.uint8))
    keep = inside[bv - v0, bu - u0] > 0
    if not keep.any():
        return 0, 0
    blocks, at = np.unique(bv[keep] * wc + bu[keep], return_inverse=True)
    count = np.bincount(at, minlength=blocks.size)[:, None]
    mine = np.stack([np.bincount(at, weights=c, minlength=blocks.size) for c in chromaticity(rgb[keep]).T],
                    axis=1) / count  # each block's mean chromaticity of the points in it
    seen = chromaticity(view.rgb_small.reshape(-1, 3)[blocks])
    diff = np.abs(mine - seen).max(axis=1)
    return int(np.count_nonzero(diff > change)), int(np.count_nonzero(diff <= 0.5 * change))


def first_seen_empty(views: list[DepthView], points_xyz: list[np.ndarray], last_seen_ns: np.ndarray, *,
                     min_share: float, min_votes: int, every_s: float = 0.5, after_s: float = 1.0,
                     through_margin_m: float = 0.1, consistent_margin_m: float = 0.05,
                     max_depth_m: float = 4.0,
                     colour_points: list[tuple[np.ndarray, np.ndarray]] | None = None,
                     colour_change: float = 0.0, colour_min_blocks: int = 2, colour_views: int = 2,
                     occlusion_margin_m: float = 0.1) -> list[int | None]:
    """For each fragment (its surface points, the stamp it was last observed): the stamp of the
    first view at least ``after_s`` later (views at most every ``every_s``) in which at least
    ``min_votes`` of its points, and ``min_share`` of those that vote, are seen through (votes as
    in :func:`seen_through_votes`); None when no view sees its place empty. One pass over the
    views for all fragments.

    With ``colour_points`` (each fragment's surface points and their colours, as many as the colour
    test needs) and ``colour_change`` > 0, views that kept their colour vote too
    (:func:`_colour_votes`): the place is seen empty at the first of
    ``colour_views`` such views in a row in which at least ``colour_min_blocks`` blocks changed,
    and ``min_share`` of those that vote; a view in which most blocks look the same starts again."""
    n = len(points_xyz)
    out: list[int | None] = [None] * n
    if n == 0 or not views:
        return out
    owner = np.concatenate([np.full(len(p), k, np.int64) for k, p in enumerate(points_xyz)])
    if owner.size == 0:
        return out
    pts = np.concatenate([np.asarray(p, np.float64).reshape(-1, 3) for p in points_xyz])
    ready_ns = np.asarray(last_seen_ns, np.int64) + int(after_s * 1e9)
    open_ = np.array([len(p) > 0 for p in points_xyz])
    colours = None
    if colour_points is not None and colour_change > 0:
        c_owner = np.concatenate([np.full(len(p), k, np.int64) for k, (p, _) in enumerate(colour_points)])
        c_xyz = np.concatenate([np.asarray(p, np.float64).reshape(-1, 3) for p, _ in colour_points])
        colours = np.concatenate([np.asarray(c, np.float64).reshape(-1, 3) for _, c in colour_points])
    streak = np.zeros(n, np.int64)  # views in a row whose colour changed at the place ...
    streak_ns = np.zeros(n, np.int64)  # ... from this one on
    next_ns = -(2 ** 62)
    for view in views:
        if view.stamp_ns < next_ns and not (colours is not None and view.rgb_small is not None):
            continue
        next_ns = max(next_ns, view.stamp_ns + int(every_s * 1e9))
        live = open_ & (ready_ns < view.stamp_ns)
        if not live.any():
            continue
        sel = np.flatnonzero(live[owner])
        idx, z, d = project(view, pts[sel], min_depth_m=0.3, max_depth_m=max_depth_m)
        if idx.size == 0:
            continue
        who = owner[sel[idx]]
        ret = d > 0
        through = np.bincount(who, weights=ret & (d > z + through_margin_m), minlength=n)
        consistent = np.bincount(who, weights=ret & (np.abs(d - z) <= consistent_margin_m), minlength=n)
        empty = live & (through >= min_votes) & (through >= min_share * (through + consistent))
        for k in np.flatnonzero(empty):
            out[k] = int(view.stamp_ns)
        if colours is not None and view.rgb_small is not None:
            c_sel = np.flatnonzero((live & ~empty)[c_owner])
            c_idx, c_z, c_d = project(view, c_xyz[c_sel], min_depth_m=0.3, max_depth_m=max_depth_m)
            c_pts = c_sel[c_idx]
            c_who = c_owner[c_pts]
            uv = _pixels(view, c_xyz[c_pts])
            for k in np.flatnonzero(np.bincount(c_who, minlength=n) >= 3):
                at = c_who == k
                changed, same = _colour_votes(view, uv[at], c_z[at], c_d[at], colours[c_pts[at]], colour_change,
                                              occlusion_margin_m)
                if changed >= colour_min_blocks and changed >= min_share * (changed + same):
                    streak_ns[k] = view.stamp_ns if streak[k] == 0 else streak_ns[k]
                    streak[k] += 1
                    if streak[k] >= colour_views:
                        out[k] = int(streak_ns[k])
                        empty[k] = True
                elif same > changed:
                    streak[k] = 0
        open_ &= ~empty
    return out


def last_seen_empty_before(views: list[DepthView], points_xyz: list[np.ndarray], first_seen_ns: np.ndarray,
                           **test: float) -> list[int | None]:
    """For each surface (its points, the stamp it was first observed): the stamp of the last view
    at least ``after_s`` earlier that saw its place empty, None when none did. The test of
    :func:`first_seen_empty` (its depth votes; ``test`` takes its keywords but the colour ones) run
    over the views backwards in time: their stamps negated, in reverse order."""
    back = [replace(v, stamp_ns=-v.stamp_ns) for v in reversed(views)]
    found = first_seen_empty(back, points_xyz, -np.asarray(first_seen_ns, np.int64), **test)  # type: ignore[arg-type]
    return [None if ns is None else -ns for ns in found]


def _pixels(view: DepthView, points_xyz: np.ndarray) -> np.ndarray:
    """(N, 2) pixel coordinates (u, v) of world points in front of the view's camera."""
    R = view.T_world_cam[:3, :3]
    p_cam = (np.asarray(points_xyz, dtype=np.float64) - view.T_world_cam[:3, 3]) @ R
    return np.stack([view.K[0, 0] * p_cam[:, 0] / p_cam[:, 2] + view.K[0, 2],
                     view.K[1, 1] * p_cam[:, 1] / p_cam[:, 2] + view.K[1, 2]], axis=1)
