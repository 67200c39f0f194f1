"""Detections guiding the map: split, carve and group segments by detector boxes (pure).

On every ``map.detector.every_n_frames``-th frame the detector's boxes act on the frame's
segments before tracking, and on the tracked masks after it:

* **split**: a segment that covers a good part (``split_min_box_cover``) of two or more boxes
  of different classes (a chair merged with the table it stands at) is cut between them:
  each pixel goes to the smallest box holding it, a pixel outside every box to the nearest;
* **carve**: a segment that covers most of a box (``carve_min_box_cover``) while little of
  the segment lies in it (``carve_max_mask_share``) holds the object without having cut it
  out (a magazine lying on the table top, of the same plane): the box's pixels whose colour
  differs from the segment's colour around the box by more than ``carve_min_colour_dist``
  (CIELAB ΔE) become a segment of their own, when they fill enough of the box;
* **seed**: a box whose pixels no segment holds (``seed_max_claimed``; a television flat on the
  wall, which the segmenter takes for part of the wall plane) gets a segment of its own: the
  box's unclaimed pixels with depth near the box's median depth, when they fill enough of it;
* **votes and groups**: each tracked mask votes for the boxes it overlaps
  (:func:`daaam_cli.core.classes.mask_votes`), and the tracks whose masks lie almost all
  (``group_min_inside``) inside one box are recorded as one group of that class; tracks
  grouped together in most of the frames where both were seen are parts of one object (a
  chair's back, seat and slats), which reconciliation joins. A group votes as one mask: the
  union of its members' masks votes for its box, and each member gets its area's share of that
  vote (a chair's slats, each too thin to cover its box, together do).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from daaam_cli.core.classes import ClassVote, box_pixels, mask_box_shares, mask_votes
from daaam_cli.core.config_fields import doc
from daaam_cli.mapping.segment import Segment
from daaam_cli.mapping.track import box_iou
from daaam_cli.models.config import DetectorConfig


@dataclass
class MapDetectorConfig(DetectorConfig):
    """The detector in the map stage: how often it runs and how its boxes act on segments."""

    every_n_frames: int = field(default=3, metadata=doc(
        "Run the detector on every n-th mapped frame to split, carve and group segments by its boxes and "
        "to collect class votes (0: off; describe still runs it on its selected frames). 3: on the 7-Scenes "
        "kitchen 80 % of the labelled objects the detector sees get their class (1 in 2 with 0) for about "
        "1.2x the map time (benchmarks/eval_real.py, bench_detector.py)."))
    guide_min_score: float = field(default=0.5, metadata=doc(
        "Only detections at least this confident split, carve, seed or group segments (all of them vote)."))
    guide_keep_score: float = field(default=0.3, metadata=doc(
        "... or this confident when they continue a guiding box of the previous detector frame (same class, "
        "IoU at least guide_keep_iou): a television scored 0.51, 0.34, 0.40 keeps guiding (hysteresis)."))
    guide_keep_iou: float = field(default=0.5, metadata=doc("See guide_keep_score."))
    split_min_box_cover: float = field(default=0.3, metadata=doc(
        "Split a segment between boxes of different classes when it covers at least this share of each."))
    carve_min_box_cover: float = field(default=0.6, metadata=doc(
        "Carve an object out of a segment that covers at least this share of its box ..."))
    carve_max_mask_share: float = field(default=0.35, metadata=doc(
        "... while at most this share of the segment lies inside the box."))
    carve_min_colour_dist: float = field(default=18.0, metadata=doc(
        "Carved pixels differ from the segment's colour around the box by at least this CIELAB distance."))
    carve_min_fill: float = field(default=0.2, metadata=doc("A carved object fills at least this share of its box."))
    group_min_inside: float = field(default=0.8, metadata=doc(
        "A track belongs to a box's group when at least this share of its mask lies inside the box."))
    seed_max_claimed: float = field(default=0.15, metadata=doc(
        "Seed a segment from a box when segments hold at most this share of its pixels with depth (0: never)."))
    seed_max_box_share: float = field(default=0.15, metadata=doc(
        "... and the box covers at most this share of the image (a large box is mostly floor or wall)."))
    seed_depth_band_m: float = field(default=0.15, metadata=doc(
        "A seeded segment keeps the box's pixels within this distance of their median depth (metres)."))
    seed_score: float = field(default=0.75, metadata=doc(
        "The seeded segment's confidence (at least map.tracker.new_track_thresh, so it can start a track)."))
    min_area_px: int = field(default=150, metadata=doc("Parts smaller than this (pixels) are not kept apart."))
    vote_min_overlap: float = field(default=0.2, metadata=doc(
        "A tracked mask votes for a box when (mask share inside) × (box share covered) is at least this."))


def sure_detections(boxes_xyxy: np.ndarray, class_ids: np.ndarray, scores: np.ndarray,
                    previous: tuple[np.ndarray, np.ndarray], cfg: MapDetectorConfig) -> np.ndarray:
    """(N,) bool: the detections that guide the segments: at least ``guide_min_score``, or at least
    ``guide_keep_score`` where they continue one of the ``previous`` guiding (boxes, class ids)."""
    scores = np.asarray(scores)
    sure = scores >= cfg.guide_min_score
    prev_boxes, prev_ids = previous
    if len(prev_ids) and len(scores):
        iou = box_iou(boxes_xyxy, prev_boxes)
        iou[np.asarray(class_ids)[:, None] != np.asarray(prev_ids)[None, :]] = 0.0
        sure |= (scores >= cfg.guide_keep_score) & (iou.max(axis=1) >= cfg.guide_keep_iou)
    return sure


def split_segment(mask: np.ndarray, boxes: list[tuple[int, int, int, int]]) -> list[np.ndarray]:
    """Cut ``mask`` between ``boxes``: each pixel to the smallest box holding it, else the nearest."""
    h, w = mask.shape
    ys, xs = np.nonzero(mask)
    dist = np.empty((len(boxes), len(xs)), np.float64)
    for k, (x0, y0, x1, y1) in enumerate(boxes):
        dx = np.maximum(np.maximum(x0 - xs, xs - (x1 - 1)), 0)
        dy = np.maximum(np.maximum(y0 - ys, ys - (y1 - 1)), 0)
        area = (x1 - x0) * (y1 - y0)
        # inside: prefer the smaller box (the cup over the table it stands on); outside: the nearest
        dist[k] = np.where((dx == 0) & (dy == 0), -1.0 / max(area, 1), np.hypot(dx, dy))
    owner = np.argmin(dist, axis=0)
    parts = []
    for k in range(len(boxes)):
        part = np.zeros((h, w), bool)
        part[ys[owner == k], xs[owner == k]] = True
        parts.append(part)
    return parts


def carve_segment(rgb: np.ndarray, mask: np.ndarray, box: tuple[int, int, int, int], min_dist: float,
                  min_fill: float) -> np.ndarray | None:
    """The pixels of ``mask`` inside ``box`` whose colour stands out from the mask's colour in a ring
    around the box (the largest connected part), or None when too little stands out."""
    h, w = mask.shape
    x0, y0, x1, y1 = box
    bw, bh = x1 - x0, y1 - y0
    if bw < 4 or bh < 4:
        return None
    pad = max(4, int(0.25 * max(bw, bh)))
    X0, Y0, X1, Y1 = max(x0 - pad, 0), max(y0 - pad, 0), min(x1 + pad, w), min(y1 + pad, h)
    lab = cv2.cvtColor(np.ascontiguousarray(rgb[Y0:Y1, X0:X1]), cv2.COLOR_RGB2LAB).astype(np.float32)
    lab[..., 0] *= 100.0 / 255.0
    lab[..., 1:] -= 128.0
    sub = mask[Y0:Y1, X0:X1]
    in_box = np.zeros(sub.shape, bool)
    in_box[y0 - Y0:y1 - Y0, x0 - X0:x1 - X0] = True
    ring = sub & ~in_box
    if np.count_nonzero(ring) < 30:
        return None
    ref = np.median(lab[ring], axis=0)
    stands_out = sub & in_box & (np.linalg.norm(lab - ref, axis=2) >= min_dist)
    stands_out = cv2.morphologyEx(stands_out.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8)) > 0
    n, labels, stats, _ = cv2.connectedComponentsWithStats(stands_out.astype(np.uint8), connectivity=8)
    if n <= 1:
        return None
    best = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    part = labels == best
    if np.count_nonzero(part) < min_fill * bw * bh:
        return None
    part = cv2.morphologyEx(part.astype(np.uint8), cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8)) > 0
    out = np.zeros((h, w), bool)
    out[Y0:Y1, X0:X1] = part & sub
    return out


def seed_segment(claimed: np.ndarray, depth_m: np.ndarray, box: tuple[int, int, int, int],
                 cfg: MapDetectorConfig) -> np.ndarray | None:
    """A segment for a box the segments left alone: its unclaimed pixels with depth within
    ``seed_depth_band_m`` of their median (the largest connected part), or None when segments
    already hold the box, it is too large, or too little of it is left."""
    h, w = depth_m.shape
    x0, y0, x1, y1 = box
    box_px = (x1 - x0) * (y1 - y0)
    if cfg.seed_max_claimed <= 0 or x1 - x0 < 4 or y1 - y0 < 4 or box_px > cfg.seed_max_box_share * h * w:
        return None
    d = depth_m[y0:y1, x0:x1]
    valid = np.isfinite(d) & (d > 0)
    n_valid = int(np.count_nonzero(valid))
    if n_valid < max(cfg.min_area_px, 0.25 * box_px):  # no depth here (a black screen with no frame)
        return None
    held = claimed[y0:y1, x0:x1] & valid
    if np.count_nonzero(held) > cfg.seed_max_claimed * n_valid:
        return None
    free = valid & ~held
    near = free & (np.abs(d - np.median(d[free])) <= cfg.seed_depth_band_m)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(near.astype(np.uint8), connectivity=8)
    if n <= 1:
        return None
    best = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    if stats[best, cv2.CC_STAT_AREA] < max(cfg.min_area_px, cfg.carve_min_fill * box_px):
        return None
    out = np.zeros((h, w), bool)
    out[y0:y1, x0:x1] = labels == best
    return out


def guide_segments(segments: list[Segment], rgb: np.ndarray, boxes_xyxy: np.ndarray, class_ids: np.ndarray,
                   cfg: MapDetectorConfig, depth_m: np.ndarray | None = None) -> tuple[list[Segment], dict[str, int]]:
    """Split and carve ``segments`` by the detection boxes and, given the frame's depth, seed a
    segment in a box no segment holds (see the module docstring); counts of each."""
    h, w = rgb.shape[:2]
    boxes = [box_pixels(b, w, h) for b in np.asarray(boxes_xyxy)]
    out: list[Segment] = []
    counts = {"split": 0, "carved": 0, "seeded": 0}
    for seg in segments:
        area = int(seg.area_px)
        shares = [mask_box_shares(seg.mask, area, b) for b in boxes]
        covered = [k for k, (in_share, cover) in enumerate(shares)
                   if cover >= cfg.split_min_box_cover and in_share >= 0.1]
        if len({int(class_ids[k]) for k in covered}) >= 2:
            parts = [p for p in split_segment(seg.mask, [boxes[k] for k in covered])
                     if np.count_nonzero(p) >= cfg.min_area_px]
            if len(parts) >= 2:
                counts["split"] += 1
                out.extend(Segment.from_mask(p, seg.score, seg.class_hint, seg.gt_id) for p in parts)
                continue
        mask = seg.mask
        for k, (in_share, cover) in enumerate(shares):
            if cover < cfg.carve_min_box_cover or in_share > cfg.carve_max_mask_share:
                continue
            part = carve_segment(rgb, mask, boxes[k], cfg.carve_min_colour_dist, cfg.carve_min_fill)
            if part is None or np.count_nonzero(part) < cfg.min_area_px:
                continue
            rest = mask & ~part
            if np.count_nonzero(rest) < cfg.min_area_px:
                break
            counts["carved"] += 1
            out.append(Segment.from_mask(part, seg.score, seg.class_hint, seg.gt_id))
            mask = rest
        out.append(seg if mask is seg.mask else Segment.from_mask(mask, seg.score, seg.class_hint, seg.gt_id))
    small = [b for b in boxes if (b[2] - b[0]) * (b[3] - b[1]) <= cfg.seed_max_box_share * h * w]
    if depth_m is not None and cfg.seed_max_claimed > 0 and small:
        claimed = np.zeros((h, w), bool)
        for seg in out:
            claimed |= seg.mask
        for box in sorted(small, key=lambda b: (b[2] - b[0]) * (b[3] - b[1])):  # the smaller boxes first
            part = seed_segment(claimed, depth_m, box, cfg)
            if part is not None:
                counts["seeded"] += 1
                out.append(Segment.from_mask(part, cfg.seed_score))
                claimed |= part
    return out, counts


def box_groups(masks: dict[int, np.ndarray], boxes_xyxy: np.ndarray, class_ids: np.ndarray,
               min_inside: float, min_cover: float = 0.05) -> list[tuple[int, list[int]]]:
    """(class id, track ids) of each box holding two or more tracks' masks: a track belongs to the
    box its mask overlaps best ((share inside) × (box share covered)), when at least ``min_inside``
    of the mask lies inside it and the mask covers at least ``min_cover`` of it (a mug on the
    table is in the table's box, but overlaps its own cup box better)."""
    members = box_members(masks, boxes_xyxy, min_inside, min_cover)
    return [(int(class_ids[k]), tids) for k, tids in members.items()]


def group_votes(masks: dict[int, np.ndarray], boxes_xyxy: np.ndarray, class_ids: np.ndarray, scores: np.ndarray,
                min_inside: float, min_overlap: float, valid: np.ndarray | None = None,
                members: dict[int, list[int]] | None = None) -> list[tuple[int, ClassVote]]:
    """(track id, vote) of the tracks in each box's group (:func:`box_groups`) whose own masks
    do not vote for that box: the union of the group's masks votes, and each member gets its
    share of the union's area of that vote. ``members``: the groups (:func:`box_members`), when
    already known."""
    out = []
    if members is None:
        members = box_members(masks, boxes_xyxy, min_inside)
    for k, tids in members.items():
        box = np.asarray(boxes_xyxy)[k:k + 1]
        own = {t for t in tids if mask_votes(masks[t], box, class_ids[k:k + 1], scores[k:k + 1], min_overlap, valid)}
        union = np.zeros_like(masks[tids[0]])
        for t in tids:
            union |= masks[t]
        total = int(np.count_nonzero(union))
        for v in mask_votes(union, box, class_ids[k:k + 1], scores[k:k + 1], min_overlap, valid):
            for t in tids:
                if t not in own:
                    share = np.count_nonzero(masks[t]) / total
                    out.append((t, ClassVote(v.class_id, v.weight * share, v.score, v.overlap)))
    return out


def box_members(masks: dict[int, np.ndarray], boxes_xyxy: np.ndarray, min_inside: float,
                 min_cover: float = 0.05) -> dict[int, list[int]]:
    """box index → the track ids of its group (two or more), as :func:`box_groups` assigns them."""
    boxes = np.asarray(boxes_xyxy)
    members: dict[int, list[int]] = {}
    for tid, mask in masks.items():
        h, w = mask.shape
        area = int(np.count_nonzero(mask))
        best, best_k = 0.0, -1
        for k, box in enumerate(boxes):
            in_share, cover = mask_box_shares(mask, area, box_pixels(box, w, h))
            if in_share >= min_inside and cover >= min_cover and in_share * cover > best:
                best, best_k = in_share * cover, k
            elif in_share * cover > best:  # a better box this mask does not lie inside: no group
                best, best_k = in_share * cover, -1
        if best_k >= 0:
            members.setdefault(best_k, []).append(int(tid))
    return {k: sorted(tids) for k, tids in sorted(members.items()) if len(tids) >= 2}
