"""Which fragments belong together before the agglomerative merge, seen together or not: a part
on its whole (part-of), one surface tracked twice (twins), a leg under what it holds up
(support), and two tracks of one confidently named thing."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from daaam_cli.core.classes import CLASS_MAX_SIZE_M, ClassVoteParams, chromaticity, classes_conflict
from daaam_cli.core.geometry import horizontal_basis
from daaam_cli.optimize.reconcile.points import PointSets, chroma_of, feature_cosine, inside_shares
from daaam_cli.optimize.reconcile.records import FragmentRecord, ReconcileParams, class_name_of


def part_of_parents(fragments: list[FragmentRecord], p: ReconcileParams,
                    cp: ClassVoteParams | None = None, sets: PointSets | None = None,
                    outvoted: set[int] | None = None) -> dict[int, int]:
    """Index of each fragment's part-of parent (see the module docstring); absent when none.
    A part whose class only its parent's votes outvote (``conflict_outvoted_share``) needs to be
    of the parent's size (``max_size_ratio``) and ``part_whole_min_attached`` of its points on
    the parent, as does a part of another shade (``part_shade_min_cosine``); the former are added to
    ``outvoted`` (when given), so the caller joins them despite that class."""
    if p.part_min_attached_fraction <= 0:
        return {}
    usable = [k for k, f in enumerate(fragments) if not f.dynamic and f.points_xyz is not None
              and len(f.points_xyz) and f.feature is not None]
    if len(usable) < 2:
        return {}
    sets = sets or PointSets(fragments)
    chroma = {k: chroma_of(fragments[k].points_rgb) for k in usable}

    light: dict[int, float | None] = {}  # mean brightness, for the few parts that need it

    def brightness(k: int) -> float | None:
        if k not in light:
            light[k] = mean_brightness(fragments[k].points_rgb)
        return light[k]

    looks: dict[int, tuple[np.ndarray, float]] = {}  # median looks, for the parents that need one

    def alike_where_attached(a: int, b: int) -> bool:
        """Whether part a lies all on parent b (``part_whole_min_attached``) and has, in its median
        colour and brightness, b's colour beneath it, and b's own chromaticity: a leaky track of a table top
        that took in some of the book on it, whose mean colour the book moves. (The book's own track
        lying on the table track that leaked onto it has the colour beneath it, not the table's.)"""
        d = p.part_attach_distance_m
        if p.part_whole_min_attached > 1.0 or sets.share_near(a, b, d, at_least=p.part_whole_min_attached) < \
                p.part_whole_min_attached:
            return False
        rgb_a, rgb_b = fragments[a].points_rgb, fragments[b].points_rgb
        under = sets.near(b, a, d)
        if rgb_a is None or rgb_b is None or not len(rgb_a) or not under.size:
            return False
        if b not in looks:
            looks[b] = _median_look(rgb_b)
        look_a, beneath, whole = _median_look(rgb_a), _median_look(np.asarray(rgb_b)[under]), looks[b]
        return _looks_alike(look_a, beneath, p) and bool(np.abs(look_a[0] - whole[0]).max() <= p.part_max_chroma_diff)

    lo = np.stack([fragments[k].bbox_min_xyz for k in usable])
    hi = np.stack([fragments[k].bbox_max_xyz for k in usable])
    size = np.array([len(fragments[k].points_xyz) for k in usable])
    side = (hi - lo).max(axis=1)
    # parent → (a possible part, whether their colours agree, whether the part's class is only
    # outvoted, whether it must lie all on the parent: a slip of class or another shade)
    candidates: dict[int, list[tuple[int, bool, bool, bool]]] = {}
    fallback: dict[int, list[tuple[int, bool, bool, bool]]] = {}  # ... by the colour beneath them
    for ia, a in enumerate(usable):
        fa = fragments[a]
        larger = (size > size[ia]) | ((size == size[ia]) & (np.arange(len(usable)) > ia))  # parents are larger
        for ib in np.flatnonzero(larger & (inside_shares(lo, hi, ia, p.part_box_margin_m) >= p.part_min_box_inside)):
            b = usable[ib]
            fb = fragments[b]
            cosine = feature_cosine(fa, fb)
            loose = cosine < p.part_min_cosine  # a piece described otherwise: its colour, all on the parent
            if cosine < min(p.part_min_cosine, p.part_piece_min_cosine):
                continue
            slip = fragments_conflict(fa, fb, cp)  # allowed only between things of a size, outvoted, all on it
            if slip and (p.part_whole_min_attached > 1.0 or fragments_conflict(fa, fb, cp, alike=True)
                         or side[ib] > p.max_size_ratio * side[ia]):
                continue
            ca, cb = chroma[a], chroma[b]
            diff = 0.0 if ca is None or cb is None else float(np.abs(ca - cb).max())
            colours_agree = diff <= p.part_max_chroma_diff
            # another shade of the same look (a monitor's base in its shadow), lying all on it
            shade = not colours_agree and diff <= 2 * p.part_max_chroma_diff and cosine >= p.part_shade_min_cosine
            # the colour beneath it, where its mean is another's (a leaky track): lying all on it
            beneath = not (colours_agree or shade) and alike_where_attached(a, b)
            if loose and not ((colours_agree and _alike(brightness(a), brightness(b), p.part_piece_max_brightness_ratio))
                              or beneath):
                continue  # chromaticity alone does not tell white from black
            if beneath:  # only for a part no other parent takes (it does not move settled parts)
                fallback.setdefault(b, []).append((a, True, slip, True))
            if (colours_agree or shade or p.part_duplicate_min_share > 0) and not (loose and beneath):
                candidates.setdefault(b, []).append((a, colours_agree or shade, slip, slip or shade or loose))
    # each fragment's best parent: the largest attached share, the first index among equals. Parents
    # in index order, so each one's points are indexed once for all its candidate parts.
    best: dict[int, tuple[float, int, bool]] = {}
    for pairs, settled in ((candidates, set()), (fallback, None)):
        settled = set(best) if settled is None else settled  # the parts the first pass placed
        for b in sorted(pairs):
            for a, colours_agree, slip, strict in pairs[b]:
                if a in settled:
                    continue
                least = max(p.part_min_attached_fraction, p.part_whole_min_attached) if strict else \
                    p.part_min_attached_fraction
                floor = least if a not in best else max(least, float(np.nextafter(best[a][0], np.inf)))
                attached = sets.share_near(a, b, p.part_attach_distance_m, at_least=floor)
                if attached >= floor and (colours_agree or sets.share_near(
                        b, a, p.part_attach_distance_m, at_least=p.part_duplicate_min_share)
                        >= p.part_duplicate_min_share):
                    best[a] = (attached, b, slip)
            sets.forget_tree(b)
    if outvoted is not None:
        outvoted.update(a for a, (_, _, slip) in best.items() if slip)
    return {a: b for a, (_, b, _) in sorted(best.items())}


def mean_brightness(rgb: np.ndarray | None) -> float | None:
    """Mean r + g + b of the colours (at least 1), or None without any."""
    if rgb is None or not len(rgb):
        return None
    return max(float(np.asarray(rgb, np.float64).sum(axis=1).mean()), 1.0)


def _across(points: np.ndarray, plane: np.ndarray) -> float:
    """Largest horizontal side (2-98 % of the points along the plane's two axes), metres."""
    ab = points @ plane.T
    lo, hi = np.percentile(ab, [2.0, 98.0], axis=0)
    return float(np.max(hi - lo))


def _median_look(rgb: np.ndarray) -> tuple[np.ndarray, float]:
    """(median chromaticity (3,), median brightness r + g + b, at least 1) of the colours."""
    rgb = np.asarray(rgb, np.float64)
    return np.median(chromaticity(rgb), axis=0), max(float(np.median(rgb.sum(axis=1))), 1.0)


def _looks_alike(a: tuple[np.ndarray, float], b: tuple[np.ndarray, float], p: ReconcileParams) -> bool:
    return bool(np.abs(a[0] - b[0]).max() <= p.part_max_chroma_diff) and _alike(a[1], b[1],
                                                                              p.part_piece_max_brightness_ratio)


def _alike(la: float | None, lb: float | None, max_ratio: float) -> bool:
    """Two mean brightnesses within ``max_ratio`` of each other (an unknown one: alike)."""
    return la is None or lb is None or max(la / lb, lb / la) <= max_ratio


def surface_twins(fragments: list[FragmentRecord], p: ReconcileParams,
                  cp: ClassVoteParams | None = None,
                  skip: Callable[[int, int], bool] | None = None,
                  sets: PointSets | None = None) -> Iterator[tuple[int, int, bool]]:
    """Pairs (indices) of static fragments that are one surface tracked twice: their points
    coincide (``twin_min_overlap`` of the smaller's, ``twin_min_overlap_larger`` of the larger's,
    within ``part_attach_distance_m``), their sizes agree (``max_size_ratio``), their colours too
    (``twin_max_chroma_diff``) and their classes do not conflict. Seen in the same frames or not:
    a revisit after a long gap, or two tracks of one table top. Each pair comes with whether it is
    a *whole* twin, the smaller lying all on the other (``part_whole_min_attached``): then their
    classes may conflict below ``twin_whole_conflict_min_support``, and the caller asks the same
    of the two groups.

    A generator, in a fixed order: ``skip(a, b)``, asked just before a pair's points are
    compared, passes over pairs the caller no longer needs (already one group)."""
    if p.twin_min_overlap <= 0:
        return
    usable = [k for k, f in enumerate(fragments) if not f.dynamic and f.points_xyz is not None
              and len(f.points_xyz) >= 10]
    if len(usable) < 2:
        return
    margin = p.part_attach_distance_m
    lo = np.stack([fragments[k].bbox_min_xyz for k in usable]) - margin
    hi = np.stack([fragments[k].bbox_max_xyz for k in usable]) + margin
    side = np.clip(hi - lo - 2 * margin, 1e-3, None).max(axis=1)
    chroma = {k: chroma_of(fragments[k].points_rgb) for k in usable}
    sets = sets or PointSets(fragments)

    def shares(a: int, b: int, least: float) -> bool:  # at least this share of a's points near b's
        return sets.share_near(a, b, margin, at_least=least) >= least

    for ia in range(len(usable) - 1):  # row by row: memory stays linear in the number of fragments
        touching = (np.minimum(hi[ia], hi[ia + 1:]) > np.maximum(lo[ia], lo[ia + 1:])).all(axis=1)
        ratio = np.maximum(side[ia] / side[ia + 1:], side[ia + 1:] / side[ia])
        for j in np.flatnonzero(touching & (ratio <= p.max_size_ratio)):
            a, b = usable[ia], usable[ia + 1 + int(j)]
            fa, fb = fragments[a], fragments[b]
            ca, cb = chroma[a], chroma[b]
            if ca is not None and cb is not None and float(np.abs(ca - cb).max()) > p.twin_max_chroma_diff:
                continue
            slip = fragments_conflict(fa, fb, cp, alike=True)  # allowed only for a whole twin
            if (slip and (p.part_whole_min_attached > 1.0 or classes_conflict(
                    fa.class_weights, fb.class_weights, cp, alike=True, min_support=p.twin_whole_conflict_min_support))) \
                    or (skip is not None and skip(a, b)):
                continue
            small, large = (a, b) if len(fa.points_xyz) <= len(fb.points_xyz) else (b, a)
            on_large = sets.share_near(small, large, margin, at_least=p.twin_min_overlap)  # exact from there on
            whole = on_large >= p.part_whole_min_attached
            if on_large >= p.twin_min_overlap and (whole or not slip) \
                    and shares(large, small, p.twin_min_overlap_larger):
                yield a, b, whole


def fragments_conflict(a: FragmentRecord, b: FragmentRecord, cp: ClassVoteParams | None, alike: bool = False) -> bool:
    return classes_conflict(a.class_weights, b.class_weights, cp, alike)


def coplanar_parents(fragments: list[FragmentRecord], up_world: np.ndarray, p: ReconcileParams,
                     cp: ClassVoteParams | None = None, sets: PointSets | None = None) -> dict[int, int]:
    """Index of each flat piece's parent surface (the coplanar merge); absent when none. A piece is
    flat (at most ``coplanar_max_thickness_m`` of height, 2-98 %) and lies in a horizontal surface
    of a larger fragment beside it: at least ``coplanar_min_attached`` of its points within
    ``part_attach_distance_m`` of the parent's points at its height (``coplanar_height_tol_m``),
    the parent holding at least as many points at that height as the piece, spread at least
    ``coplanar_min_parent_ratio`` times as wide as the piece (two books side by side are two),
    their colours (mean chromaticity, ``part_max_chroma_diff``) and brightness there
    (``part_piece_max_brightness_ratio``) and their features (``part_min_cosine``) agreeing and
    their classes not conflicting: the rest of a table top that the table's track did not cover,
    which touches it along an edge rather than lying on it. A book on the table stands out of the
    plane by its thickness; one of another colour differs in colour."""
    if p.coplanar_min_attached <= 0:
        return {}
    from scipy.spatial import cKDTree

    up = np.asarray(up_world, dtype=np.float64)
    up = up / max(np.linalg.norm(up), 1e-12)
    sets = sets or PointSets(fragments)
    usable = [k for k, f in enumerate(fragments) if not f.dynamic and f.points_xyz is not None
              and len(f.points_xyz) >= 10 and f.feature is not None]
    if len(usable) < 2:
        return {}
    lo = np.stack([fragments[k].bbox_min_xyz for k in usable])
    hi = np.stack([fragments[k].bbox_max_xyz for k in usable])
    size = np.array([len(fragments[k].points_xyz) for k in usable])
    heights = {k: sets.points(k) @ up for k in usable}
    plane = horizontal_basis(up)
    reach = p.part_attach_distance_m
    parents: dict[int, int] = {}
    for ia, a in enumerate(usable):
        h2, level, h98 = np.percentile(heights[a], [2.0, 50.0, 98.0])
        if h98 - h2 > p.coplanar_max_thickness_m:
            continue
        fa = fragments[a]
        across_a = _across(sets.points(a), plane)
        best: tuple[float, int] | None = None
        touch = ((lo <= hi[ia] + reach) & (hi >= lo[ia] - reach)).all(axis=1)  # the boxes touch
        for ib in np.flatnonzero((size > size[ia]) & touch):
            b = usable[ib]
            fb = fragments[b]
            in_plane = np.flatnonzero(np.abs(heights[b] - level) <= p.coplanar_height_tol_m)
            if in_plane.size < size[ia] or feature_cosine(fa, fb) < p.part_min_cosine or fragments_conflict(fa, fb, cp):
                continue
            plane_pts = sets.points(b)[in_plane]
            if _across(plane_pts, plane) < p.coplanar_min_parent_ratio * across_a:
                continue  # a surface this piece continues, not a neighbour of its size (two books side by side)
            ca, cb = chroma_of(fa.points_rgb), chroma_of(np.asarray(fb.points_rgb)[in_plane])
            if ca is not None and cb is not None and float(np.abs(ca - cb).max()) > p.part_max_chroma_diff:
                continue
            d, near = cKDTree(plane_pts).query(sets.points(a), distance_upper_bound=reach)
            touching = np.isfinite(d)
            attached = float(touching.mean())
            if attached < p.coplanar_min_attached or (best is not None and attached <= best[0]):
                continue
            beside = np.asarray(fb.points_rgb)[in_plane[np.unique(near[touching])]]
            if not _alike(mean_brightness(fa.points_rgb), mean_brightness(beside), p.part_piece_max_brightness_ratio):
                continue
            best = (attached, b)
        if best is not None:
            parents[a] = best[1]
    return parents


def support_parents(fragments: list[FragmentRecord], up_world: np.ndarray, floor_height_m: float,
                    p: ReconcileParams, cp: ClassVoteParams | None = None,
                    sets: PointSets | None = None) -> dict[int, int]:
    """Index of each leg's parent (the support merge, see :class:`ReconcileParams`); absent when
    none. A leg stands on the floor (or is a pole, ``pole_min_aspect``), is slender
    (``leg_max_width_m``, ``leg_min_aspect``), and at
    least half of its top 5 cm lie within ``leg_attach_m`` of a static fragment that is at least
    twice as wide and lies mostly above it (its median height above the leg's top minus
    ``leg_attach_m``); the parent
    may hold the upper part of the legs itself."""
    if not p.support_merge or not np.isfinite(floor_height_m):
        return {}
    up = np.asarray(up_world, dtype=np.float64)
    up = up / max(np.linalg.norm(up), 1e-12)
    plane = horizontal_basis(up)
    usable = [k for k, f in enumerate(fragments)
              if not f.dynamic and f.points_xyz is not None and len(f.points_xyz) >= 10]
    sets = sets or PointSets(fragments)
    geo: dict[int, tuple[np.ndarray, np.ndarray, float, float, float, float]] = {}
    for k in usable:
        pts = sets.points(k)
        h = pts @ up - floor_height_m
        ab = pts @ plane.T
        lo, hi = np.percentile(ab, [2.0, 98.0], axis=0)
        h2, h50, h98 = np.percentile(h, [2.0, 50.0, 98.0])
        geo[k] = (pts, h, float(np.max(hi - lo)), float(h2), float(h50), float(h98))
    width = np.array([geo[k][2] for k in usable])
    median = np.array([geo[k][4] for k in usable])
    parents: dict[int, int] = {}
    for ia, a in enumerate(usable):
        pts_a, h_a, width_a, bottom_a, _, top_a = geo[a]
        if width_a > p.leg_max_width_m or top_a - bottom_a < p.leg_min_aspect * max(width_a, 1e-3):
            continue
        if bottom_a > p.leg_floor_contact_m and top_a - bottom_a < p.pole_min_aspect * max(width_a, 1e-3):
            continue  # off the floor: only a pole (a lamp's, whose base the map did not keep)
        tip = pts_a[h_a >= top_a - 0.05]
        best: tuple[float, int, int] | None = None
        # wider, and mostly at or above the leg's top (a thin top's median is its underside)
        wider_above = (width >= 2.0 * width_a) & (median > top_a - p.leg_attach_m)
        wider_above[ia] = False
        for ib in np.flatnonzero(wider_above):
            b = usable[ib]
            if fragments_conflict(fragments[a], fragments[b], cp):
                continue
            floor = 0.5 if best is None else max(0.5, best[0])  # an equal share wins on size
            attached = sets.share_of(tip, b, p.leg_attach_m, at_least=floor)
            if attached >= floor and (best is None or (attached, len(geo[b][0])) > best[:2]):
                best = (attached, len(geo[b][0]), b)
        if best is not None:
            parents[a] = best[2]
    return parents


def join_same_class_overlaps(fragments: list[FragmentRecord], members: dict[int, list[int]],
                              weights: dict[int, dict[str, float]], boxes: dict[int, tuple[np.ndarray, np.ndarray]],
                              find: Any, join: Any, p: ReconcileParams, cp: ClassVoteParams) -> None:
    """Join groups, co-visible or not, whose summed votes name the same class confidently and whose
    boxes overlap by ``same_class_min_inside`` of the smaller one: two tracks of one chair (its back
    and its seat) seen in the same frames. Two chairs side by side overlap far less. A join whose
    box would be larger than the class's largest plausible side (``CLASS_MAX_SIZE_M``) is refused,
    so joins cannot chain through leaked fragment boxes into a room-sized "chair"."""
    named: dict[int, str] = {}
    for r in sorted(members):
        found = class_name_of(weights[r], cp)
        if found is not None and weights[r].get(found[0], 0.0) >= cp.conflict_min_support and not any(
                fragments[k].dynamic for k in members[r]):
            named[r] = found[0]
    by_class: dict[str, list[int]] = {}
    for r, name in named.items():
        by_class.setdefault(name, []).append(r)
    for name, roots in by_class.items():  # only groups of one class are compared; a join grows the kept box
        largest_m = CLASS_MAX_SIZE_M.get(name, np.inf)  # ... never past the class's size (no chain of chairs)
        changed = True
        while changed:
            changed = False
            live = [r for r in roots if find(r) == r]
            for i, a in enumerate(live):
                for b in live[i + 1:]:
                    if find(a) != a or find(b) != b:
                        continue
                    (amin, amax), (bmin, bmax) = boxes[a], boxes[b]
                    inter = np.clip(np.minimum(amax, bmax) - np.maximum(amin, bmin), 0, None).prod()
                    smaller = min(np.clip(amax - amin, 1e-9, None).prod(), np.clip(bmax - bmin, 1e-9, None).prod())
                    joined_side = float((np.maximum(amax, bmax) - np.minimum(amin, bmin)).max())
                    if inter / smaller >= p.same_class_min_inside and joined_side <= largest_m:
                        join(b, a)  # grows a's box to hold b's
                        changed = True
