"""Step 1 of the places: the up direction and the floor. Up is the source's (−gravity) or the
normal of the dominant horizontal plane of the background, seeded by the cameras' mean up
(:func:`estimate_up_world`); the floor is the lowest strong peak of the height histogram of
up-facing surface points below the cameras (:func:`estimate_floor_height`), then refitted by
RANSAC with a normal close to that up (:func:`refine_floor_plane`).
"""

from __future__ import annotations

import math

import numpy as np

from daaam_cli.core.geometry import camera_up_world  # noqa: F401 - part of this module's API
from daaam_cli.mapping.places.config import PlacesConfig


def _unit(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64).reshape(3)
    n = float(np.linalg.norm(v))
    if not np.isfinite(n) or n < 1e-9:
        raise ValueError(f"cannot normalise vector {v.tolist()}")
    return v / n


def _ransac_plane(points: np.ndarray, prior_up: np.ndarray, max_angle_deg: float, inlier_m: float,
                  iters: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray] | None:
    """Largest plane with normal within ``max_angle_deg`` of ``prior_up`` → (unit normal oriented
    like prior_up, inlier mask), refined by least squares on the inliers."""
    n = points.shape[0]
    if n < 3:
        return None
    cos_max = math.cos(math.radians(max_angle_deg))
    eval_pts = points if n <= 20000 else points[rng.choice(n, 20000, replace=False)]
    tri = rng.integers(0, n, size=(iters, 3))
    p0, p1, p2 = points[tri[:, 0]], points[tri[:, 1]], points[tri[:, 2]]
    normals = np.cross(p1 - p0, p2 - p0)
    norm = np.linalg.norm(normals, axis=1)
    ok = norm > 1e-9
    normals = normals[ok] / norm[ok, None]
    p0 = p0[ok]
    normals *= np.sign(normals @ prior_up)[:, None] + (normals @ prior_up == 0)[:, None]
    ok = normals @ prior_up >= cos_max
    normals, p0 = normals[ok], p0[ok]
    if normals.shape[0] == 0:
        return None
    offsets = np.einsum("ij,ij->i", normals, p0)
    best, best_count = -1, -1
    for start in range(0, normals.shape[0], 64):
        dist = np.abs(eval_pts @ normals[start:start + 64].T - offsets[start:start + 64])
        counts = (dist <= inlier_m).sum(axis=0)
        k = int(np.argmax(counts))
        if counts[k] > best_count:
            best, best_count = start + k, int(counts[k])
    normal, offset = normals[best], offsets[best]
    inliers = np.abs(points @ normal - offset) <= inlier_m
    sel = points[inliers]
    if sel.shape[0] >= 3:
        centre = sel.mean(axis=0)
        _, _, vt = np.linalg.svd(sel - centre, full_matrices=False)
        refined = vt[2] * (1.0 if vt[2] @ prior_up >= 0 else -1.0)
        if refined @ prior_up >= cos_max:
            normal = refined
            inliers = np.abs((points - centre) @ normal) <= inlier_m
    return _unit(normal), inliers


def estimate_up_world(points_xyz: np.ndarray, normals_xyz: np.ndarray | None, T_world_cams: np.ndarray,
                      config: PlacesConfig | None = None) -> tuple[np.ndarray, str]:
    """Up from the dominant horizontal plane of the background, seeded by the cameras' mean up.
    Returns (up_world, source) with source "estimated", or "cameras" when no plane was found."""
    cfg = config or PlacesConfig()
    cam_up = camera_up_world(T_world_cams)
    pts = np.asarray(points_xyz, dtype=np.float64)
    if normals_xyz is not None and len(normals_xyz) == len(pts):
        cand = pts[np.asarray(normals_xyz, dtype=np.float64) @ cam_up >= math.cos(math.radians(cfg.up_max_angle_deg))]
    else:
        cand = pts
    if cand.shape[0] < cfg.floor_min_points:
        return cam_up, "cameras"
    rng = np.random.default_rng(cfg.seed)
    fit = _ransac_plane(cand, cam_up, cfg.up_max_angle_deg, 0.03, 300, rng)
    if fit is None or int(fit[1].sum()) < cfg.floor_min_points:
        return cam_up, "cameras"
    return fit[0], "estimated"


def estimate_floor_height(points_xyz: np.ndarray, normals_xyz: np.ndarray | None, up_world: np.ndarray,
                          config: PlacesConfig | None = None, below_height_m: float | None = None
                          ) -> float | None:
    """Signed floor height along ``up_world`` (``p · up = h`` on the floor): the lowest strong
    peak of the height histogram of up-facing surface points, refined by the median of the
    points in it. ``below_height_m``: only heights below this are searched (the cameras').
    None when no horizontal plane is large enough."""
    cfg = config or PlacesConfig()
    up = _unit(up_world)
    pts = np.asarray(points_xyz, dtype=np.float64)
    h = pts @ up
    if normals_xyz is not None and len(normals_xyz) == len(pts):
        h = h[np.asarray(normals_xyz, dtype=np.float64) @ up >= math.cos(math.radians(cfg.floor_normal_max_angle_deg))]
    if below_height_m is not None:
        h = h[h < below_height_m]
    if h.size < cfg.floor_min_points:
        return None
    lo, hi = float(h.min()), float(h.max())
    nbins = max(1, int(math.ceil((hi - lo) / cfg.floor_bin_m)) + 1)
    counts = np.bincount(((h - lo) / cfg.floor_bin_m).astype(np.int64), minlength=nbins)
    # a plane with a little noise spreads over two or three bins
    smooth = counts + np.concatenate([[0], counts[:-1]]) + np.concatenate([counts[1:], [0]])
    need = max(cfg.floor_min_points, cfg.floor_min_fraction * smooth.max())
    strong = np.flatnonzero(smooth >= need)
    if strong.size == 0:
        return None
    k = int(strong[0])
    # climb to the local maximum of that peak
    while k + 1 < smooth.size and smooth[k + 1] > smooth[k]:
        k += 1
    centre = lo + (k + 0.5) * cfg.floor_bin_m
    near = h[np.abs(h - centre) <= 1.5 * cfg.floor_bin_m]
    return float(np.median(near)) if near.size else centre


def refine_floor_plane(points_xyz: np.ndarray, normals_xyz: np.ndarray | None, up_world: np.ndarray,
                       floor_height_m: float, config: PlacesConfig | None = None
                       ) -> tuple[np.ndarray, float] | None:
    """Refit the floor plane near ``floor_height_m`` with a normal within
    ``floor_refine_max_angle_deg`` of ``up_world`` → (floor normal, floor height along it), or
    None when too few floor points support a plane."""
    cfg = config or PlacesConfig()
    if cfg.floor_refine_max_angle_deg <= 0:
        return None
    up = _unit(up_world)
    pts = np.asarray(points_xyz, dtype=np.float64)
    h = pts @ up - floor_height_m
    near = np.abs(h) <= cfg.step_height_m
    if normals_xyz is not None and len(normals_xyz) == len(pts):
        near &= np.asarray(normals_xyz, dtype=np.float64) @ up >= math.cos(math.radians(cfg.floor_normal_max_angle_deg))
    cand = pts[near]
    if cand.shape[0] < cfg.floor_min_points:
        return None
    rng = np.random.default_rng(cfg.seed + 1)
    fit = _ransac_plane(cand, up, cfg.floor_refine_max_angle_deg, 0.025, 300, rng)
    if fit is None or int(fit[1].sum()) < cfg.floor_min_points:
        return None
    normal, inliers = fit
    return normal, float(np.median(cand[inliers] @ normal))
