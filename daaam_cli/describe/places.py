"""Place descriptions (paper §3D): each place's floor point is projected into the frames
that observe it; the floor patch around it is described there and the place takes the
majority vote of those descriptions.

The paper votes over the *ground fragments* covering a place. Our default segmenter sends
the floor to the background instead of making ground fragments, so the patch of floor
around the place — the pixels within ``radius`` of the floor point and on the floor plane —
plays that role and goes to the same describer.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from daaam_cli.core.types import RGBDFrame
from daaam_cli.describe.pipeline import majority_vote
from daaam_cli.models.describer import DescribeItem, Describer, describe_all


@dataclass
class PlaceDescription:
    place_id: int
    text: str
    votes: int
    views: list[int]  # frame indices described


def best_views(floor_xyz: np.ndarray, T_world_cam: np.ndarray, K: np.ndarray, size_wh: tuple[int, int],
               max_depth_m: float, n: int, min_separation: int = 10) -> list[int]:
    """Indices (into ``T_world_cam``) of up to ``n`` views that see the point near the image centre."""
    R = T_world_cam[:, :3, :3]
    t = T_world_cam[:, :3, 3]
    p_cam = np.einsum("kji,kj->ki", R, floor_xyz[None, :] - t)
    z = p_cam[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = K[0, 0] * p_cam[:, 0] / z + K[0, 2]
        v = K[1, 1] * p_cam[:, 1] / z + K[1, 2]
    w, h = size_wh
    ok = (z > 0.3) & (z < max_depth_m) & (u >= 0.1 * w) & (u < 0.9 * w) & (v >= 0.1 * h) & (v < 0.95 * h)
    cand = np.flatnonzero(ok)
    if cand.size == 0:
        return []
    off = np.hypot((u[cand] - w / 2) / w, (v[cand] - h / 2) / h)
    chosen: list[int] = []
    for k in cand[np.argsort(off, kind="stable")]:
        if all(abs(int(k) - c) >= min_separation for c in chosen):
            chosen.append(int(k))
        if len(chosen) == n:
            break
    return chosen


def floor_patch_mask(frame: RGBDFrame, floor_xyz: np.ndarray, up_world: np.ndarray, radius_m: float,
                     max_height_m: float = 0.08, stride: int = 2) -> np.ndarray | None:
    """(H, W) bool: pixels on the floor within ``radius_m`` of ``floor_xyz``; None when occluded/empty."""
    import cv2

    depth = frame.depth_m[::stride, ::stride]
    h, w = depth.shape
    K = frame.intrinsics
    vs, us = np.mgrid[0:h, 0:w]
    x = (us * stride - K.cx) / K.fx * depth
    y = (vs * stride - K.cy) / K.fy * depth
    pts_cam = np.stack([x, y, depth], axis=-1).reshape(-1, 3)
    T = frame.T_world_cam
    pts = pts_cam @ T[:3, :3].T + T[:3, 3]
    rel = pts - floor_xyz
    height = rel @ up_world
    horiz = np.linalg.norm(rel - np.outer(height, up_world), axis=1)
    mask = ((depth.reshape(-1) > 0) & (np.abs(height) <= max_height_m) & (horiz <= radius_m)).reshape(h, w)
    if mask.sum() < 20:
        return None
    full = cv2.resize(mask.astype(np.uint8), (frame.depth_m.shape[1], frame.depth_m.shape[0]),
                      interpolation=cv2.INTER_NEAREST).astype(bool)
    return full


def describe_places(place_ids: list[int], floor_xyz: np.ndarray, size_m: np.ndarray, traj_frame_index: np.ndarray,
                    traj_T_world_cam: np.ndarray, K: np.ndarray, size_wh: tuple[int, int],
                    get_frame: Callable[[int], RGBDFrame], describer: Describer, up_world: np.ndarray,
                    views: int = 3, radius_m: float = 0.5, max_depth_m: float = 4.0,
                    max_batch: int = 64) -> list[PlaceDescription]:
    """Describe every place from up to ``views`` frames and take the majority vote."""
    up = np.asarray(up_world, dtype=np.float64)
    up = up / np.linalg.norm(up)
    looks = [(k, int(traj_frame_index[v])) for k in range(len(place_ids))
             for v in best_views(floor_xyz[k], traj_T_world_cam, K, size_wh, max_depth_m, views)]
    found: dict[int, tuple[np.ndarray, int, np.ndarray]] = {}  # look → image, frame index, patch mask
    for n in sorted(range(len(looks)), key=lambda n: looks[n][1]):  # frames in file order: each read once
        k, frame_index = looks[n]
        frame = get_frame(frame_index)
        mask = floor_patch_mask(frame, floor_xyz[k], up, radius_m)
        if mask is not None:
            found[n] = (frame.rgb, frame.index, mask)
    items: list[DescribeItem] = []
    owners: list[tuple[int, int]] = []
    for n in sorted(found):  # the places' order, as they vote
        k = looks[n][0]
        image, frame_index, mask = found[n]
        sx, sy = (float(s) for s in size_m[k])
        items.append(DescribeItem(image=image, mask=mask, size_xyz_m=np.array([sx, sy, 0.0]),
                                  height_above_floor_m=0.0, centroid_xyz=floor_xyz[k], kind="floor"))
        owners.append((place_ids[k], frame_index))
    texts = describe_all(describer, items, max_batch=max_batch) if items else []
    by_place: dict[int, list[tuple[str, int]]] = {}
    for (pid, fidx), text in zip(owners, texts, strict=True):
        by_place.setdefault(pid, []).append((text, fidx))
    out = []
    for pid in place_ids:
        got = by_place.get(pid, [])
        winner = majority_vote([t for t, _ in got]) if got else ""
        out.append(PlaceDescription(pid, winner or "an unobserved floor area", sum(t == winner for t, _ in got),
                                    [f for _, f in got]))
    return out
