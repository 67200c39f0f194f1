"""Sightings: segments too small to track, which still say when an object was seen.

The segmenter keeps a segment from ``map.segmenter.min_area_px`` on: below that a segment is
too small to track, lift or describe. But a mug 3.6 m away fills 30 pixels of a 320×240 image,
and the robot may glimpse it like that minutes before it comes close enough to track it, or
last see it like that from the door. Segments between ``sighting_min_area_px`` and
``min_area_px`` are therefore kept as :class:`Sighting` s: their stamp, world centroid (the
median of their back-projected pixels), mean colour and size across. So are the observations of
the glimpses no track took in (tracks too short to be fragments whose surface no fragment's
revisit test matched, :mod:`daaam_cli.mapping.revisit`: a segment of a book that took in some of
the shelf under it): each observation's centroid, with the glimpse's colour and size.

At the end of the map stage (:func:`assign_sightings`) each sighting goes to the static
fragment whose points it lands on: a fragment point within ``distance_m`` (plus
``distance_per_m`` per metre of depth: depth noise grows with range) of its centroid, the
colours agreeing (``max_chroma_diff`` of mean chromaticity, against the fragment's points within
that reach, which must be of the fragment's own colour, ``own_colour_max_diff``: a sighting that
lands on a leak of a neighbour is the neighbour's), the sighting no larger than
``max_size_ratio`` × the fragment's largest side; the nearest such fragment when several are.
(The colour compared is that of the fragment's points where the sighting landed: a fragment may
hold a leak of its neighbour, whose colour is in its mean.)
A sighting counts on that fragment's timeline (first and last seen) and nowhere else: not on
its surface, its frames (the co-visibility tests) or its descriptions. A sighting after the
fragment's place was seen empty (``absent_since``) does not count, nor one before a view that saw
its place empty before the fragment was first observed (it was put there later: a sighting then
was of the shelf it was put on, whose leak the fragment may hold).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from daaam_cli.core.camera import backproject_pixels, transform_points
from daaam_cli.core.classes import chromaticity, mean_chromaticity
from daaam_cli.core.config_fields import doc
from daaam_cli.core.types import RGBDFrame


@dataclass
class SightingsConfig:
    """When a segment too small to track counts on an object's timeline (see :mod:`daaam_cli.mapping.sightings`;
    the segmenter's ``sighting_min_area_px`` says which segments are sightings)."""

    enabled: bool = field(default=True, metadata=doc(
        "Give sightings (the segmenter's too-small segments, the glimpses no track took in) to the objects they "
        "land on."))
    distance_m: float = field(default=0.04, metadata=doc(
        "A sighting lands on a fragment when one of the fragment's points is this close to its centroid ..."))
    distance_per_m: float = field(default=0.01, metadata=doc(
        "... plus this much per metre of the sighting's depth (depth noise grows with range), metres per metre."))
    max_chroma_diff: float = field(default=0.04, metadata=doc(
        "... their mean chromaticities (r, g, b / (r + g + b)) differ by at most this ..."))
    own_colour_max_diff: float = field(default=0.08, metadata=doc(
        "... the fragment's points where it landed are of the fragment's own colour: their mean chromaticity "
        "within this of the fragment's median, when at least half its points are within this of it (a book's "
        "fragment holds some of the shelf under it, and a sighting of the shelf's edge, before the book was put "
        "there, is not the book's; a fragment half of one colour, half of another has no colour of its own); "
        "0 turns it off ..."))
    max_size_ratio: float = field(default=2.5, metadata=doc(
        "... and the sighting is at most this many times the fragment's largest side across."))
    sample_points: int = field(default=2000, metadata=doc(
        "Points of each fragment the test uses (evenly spaced through its point set)."))


@dataclass(frozen=True)
class Sighting:
    frame_index: int
    stamp_ns: int
    centroid_xyz: np.ndarray  # (3,) world, metres
    chroma: np.ndarray  # (3,) mean chromaticity of its pixels
    size_m: float  # its extent across: sqrt(area) × depth / focal length, metres
    depth_m: float  # median depth of its pixels


def sightings_of(frame: RGBDFrame, masks: list[np.ndarray]) -> list[Sighting]:
    """The sightings of one frame's too-small segments (masks without valid depth give none)."""
    out: list[Sighting] = []
    depth = frame.depth_m
    for mask in masks:
        flat = np.flatnonzero(mask.reshape(-1) & (depth.reshape(-1) > 0))
        if flat.size < 3:
            continue
        pts_cam = backproject_pixels(depth, frame.intrinsics, flat)
        z = float(np.median(pts_cam[:, 2]))
        world = transform_points(np.asarray(frame.T_world_cam), np.median(pts_cam, axis=0)[None].astype(np.float64))
        chroma = mean_chromaticity(frame.rgb.reshape(-1, 3)[flat])
        if chroma is None:
            continue
        size = float(np.sqrt(flat.size) * z / frame.intrinsics.fx)
        out.append(Sighting(frame.index, frame.stamp_ns, world[0], chroma, size, z))
    return out


def assign_sightings(sightings: list[Sighting], points_xyz: list[np.ndarray], points_rgb: list[np.ndarray],
                     absent_since_ns: list[int | None], cfg: SightingsConfig,
                     empty_before_ns: list[int | None] | None = None) -> list[np.ndarray]:
    """For each fragment (its points, their colours, when its place was seen empty after it was
    last observed, and before it was first observed): the sorted stamps of the sightings that land
    on it (see the module docstring)."""
    from scipy.spatial import cKDTree

    n = len(points_xyz)
    out = [np.zeros(0, np.int64) for _ in range(n)]
    if not sightings or n == 0:
        return out
    owner, sample, colour = [], [], []
    own = np.full((n, 3), np.nan)  # each fragment's own colour: its median chromaticity, when most points have it
    for k, pts in enumerate(points_xyz):
        if len(pts):
            idx = np.linspace(0, len(pts) - 1, min(len(pts), cfg.sample_points)).astype(np.int64)
            sample.append(np.asarray(pts, np.float64)[idx])
            chroma = chromaticity(np.asarray(points_rgb[k], np.float64)[idx])  # each point's
            colour.append(chroma)
            owner.append(np.full(idx.size, k, np.int64))
            median = np.median(chroma, axis=0)
            if np.mean(np.abs(chroma - median).max(axis=1) <= cfg.own_colour_max_diff) >= 0.5:
                own[k] = median
    if not sample:
        return out
    pts_all, owner_all, chroma_all = np.concatenate(sample), np.concatenate(owner), np.concatenate(colour)
    side = np.array([float(np.max(np.ptp(p, axis=0))) if len(p) else 0.0 for p in points_xyz])
    tree = cKDTree(pts_all)
    c_xyz = np.stack([s.centroid_xyz for s in sightings])
    reach = cfg.distance_m + cfg.distance_per_m * np.array([s.depth_m for s in sightings])
    found: list[list[int]] = [[] for _ in range(n)]
    for i, near in enumerate(tree.query_ball_point(c_xyz, reach)):
        if not near:
            continue
        s = sightings[i]
        near = np.asarray(near)
        d = np.linalg.norm(pts_all[near] - s.centroid_xyz, axis=1)
        best: tuple[float, int] | None = None
        for k in np.unique(owner_all[near]):
            mine = near[owner_all[near] == k]  # the colour where it landed: a fragment may hold a leak
            there = chroma_all[mine].mean(axis=0)
            if float(np.abs(there - s.chroma).max()) > cfg.max_chroma_diff:
                continue
            if cfg.own_colour_max_diff > 0 and float(np.abs(there - own[k]).max()) > cfg.own_colour_max_diff:
                continue  # it landed on the leak of a neighbour (NaN, no colour of its own: never)
            if s.size_m > cfg.max_size_ratio * side[k]:
                continue
            absent = absent_since_ns[k]
            if absent is not None and s.stamp_ns >= absent:
                continue
            before = empty_before_ns[k] if empty_before_ns is not None else None
            if before is not None and s.stamp_ns <= before:
                continue
            dk = float(d[owner_all[near] == k].min())
            if best is None or dk < best[0]:
                best = (dk, int(k))
        if best is not None:
            found[best[1]].append(s.stamp_ns)
    return [np.unique(np.asarray(f, np.int64)) for f in found]
