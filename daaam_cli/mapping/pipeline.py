"""The map stage as step functions: one call per frame, one ``finish`` at the end.

:class:`MapStep` owns the segmenter, the tracker, the fragment accumulator and the
background volume; the batch stage (``mapping/stage.py``) and the realtime runner feed it
the same frames in order. Everything here is arrays in, dataclasses out.
"""

from __future__ import annotations

import time
from collections import defaultdict
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from daaam_cli.core.classes import ClassTally, ClassVoteParams, classes_conflict, mask_votes
from daaam_cli.core.types import RGBDFrame
from daaam_cli.mapping.background import BackgroundVolume
from daaam_cli.mapping.depthless import BoxRay, box_rays, depthless_fragment, triangulate
from daaam_cli.mapping.detections import box_members, group_votes
from daaam_cli.mapping.freespace import FreeSpaceGrid
from daaam_cli.mapping.lift import Fragment, FragmentAccumulator
from daaam_cli.mapping.places import PlacesResult, extract_places, resolve_platform
from daaam_cli.mapping.prepare import FramePreparer, PreparedFrame, tracker_association
from daaam_cli.mapping.revisit import RevisitIndex
from daaam_cli.mapping.sightings import Sighting, assign_sightings
from daaam_cli.mapping.stage_config import MapConfig
from daaam_cli.mapping.track import TrackedSegment, Tracker
from daaam_cli.mapping.views import DepthView, first_seen_empty, in_view, last_seen_empty_before, seen_through_votes

_CLASS_PARAMS = ClassVoteParams()  # when the detector's votes of two tracks name different classes

SUBSTAGES = ("segment", "detect", "track", "lift", "integrate", "freespace", "finalize", "places")


@dataclass
class ObservationRow:
    frame_index: int
    stamp_ns: int
    track_id: int
    box_xyxy: np.ndarray
    area_px: int
    score: float
    centroid_xyz: np.ndarray
    mask_box: list[int]
    mask_png: bytes
    gt_id: int


@dataclass
class FrameOutput:
    frame_index: int
    tracked: list[TrackedSegment]
    rows: list[ObservationRow]


@dataclass
class MapResult:
    fragments: list[Fragment]
    track_to_fragment: dict[int, int]
    observations: list[ObservationRow]
    places: PlacesResult
    place_seen_ns: dict[int, tuple[int, int, int]]  # place id → (first, last, frames seen)
    background: BackgroundVolume
    poses: list[tuple[int, int, np.ndarray]]  # (frame index, stamp_ns, T_world_cam)
    timings_ms: dict[str, list[float]]
    tracker_counts: dict[str, int]
    frames_without_depth: int
    floor_fragments_dropped: int = 0
    # (fragment id, frame index, class id, weight, score, overlap) from the map's detector
    class_votes: list[tuple[int, int, int, float, float, float]] = field(default_factory=list)
    box_groups: list[tuple[int, int, list[int]]] = field(default_factory=list)  # (frame, class id, fragment ids)
    detector_status: dict[str, Any] = field(default_factory=dict)
    detector_classes: tuple[str, ...] = ()
    guide_counts: dict[str, int] = field(default_factory=dict)
    absent_since_ns: dict[int, int] = field(default_factory=dict)  # fragment id → its place first seen empty
    sighting_stamps_ns: dict[int, np.ndarray] = field(default_factory=dict)  # fragment id → its sightings' stamps
    sightings: int = 0  # segments too small to track (mapping.sightings), assigned or not
    revisit_joins: int = 0  # retired tracks folded into the finished track of their surface
    glimpses_taken_in: int = 0  # of those, joins that took in an earlier glimpse of the surface
    gone_glimpses: int = 0  # glimpses kept as fragments: their place was seen empty later
    depthless: int = 0  # fragments placed by triangulating detections the depth had nothing of

    def fragment_gt_id(self, fragment: Fragment) -> int:
        ids = [r.gt_id for r in self.observations if r.track_id == fragment.track_id and r.gt_id >= 0]
        return int(np.bincount(ids).argmax()) if ids else -1


def drop_floor_fragments(fragments: list[Fragment], places: PlacesResult,
                         max_height_m: float) -> tuple[list[Fragment], int]:
    """Drop fragments whose points all lie within ``max_height_m`` of the floor (they are floor)."""
    if max_height_m <= 0 or not places.floor_found:
        return fragments, 0
    up = np.asarray(places.up_world, dtype=np.float64)
    kept = []
    for f in fragments:
        if len(f.points_xyz) and not f.is_dynamic:
            h = np.asarray(f.points_xyz, dtype=np.float64) @ up - places.floor_height_m
            if np.percentile(h, 98) <= max_height_m:
                continue
        kept.append(f)
    return kept, len(fragments) - len(kept)


def _apart(a: tuple[int, int] | None, b: tuple[int, int] | None) -> bool:
    """Whether two (first, last) frame spans do not overlap."""
    return a is not None and b is not None and (a[1] < b[0] or b[1] < a[0])


@dataclass
class MapStep:
    cfg: MapConfig
    up_world: np.ndarray | None = None
    platform: str | None = None  # the source's hint ("handheld" | "robot" | "unknown")
    spill_dir: Path | None = None  # where retired tracks' geometry waits for finish() (None: in memory)
    timings_ms: dict[str, list[float]] = field(default_factory=lambda: defaultdict(list))

    def __post_init__(self) -> None:
        self.places_cfg, self.platform_used = resolve_platform(self.cfg.places, self.platform)
        self.preparer = FramePreparer(self.cfg, None if self.up_world is None else tuple(self.up_world))
        association = tracker_association(self.cfg)
        if association not in ("botsort", "ground_truth"):
            from daaam_cli.errors import ConfigError

            raise ConfigError(f"map.tracker.association '{association}' is not one of auto, botsort, ground_truth")
        if association == "ground_truth":
            from daaam_cli.mapping.gt_tracker import GroundTruthTracker

            self.tracker: Tracker | GroundTruthTracker = GroundTruthTracker()
        else:
            self.tracker = Tracker(self.cfg.tracker)
        self.lifter = FragmentAccumulator(self.cfg.lift, seen_through=self._seen_through, spill_dir=self.spill_dir if self.cfg.lift.spill_retired_tracks else None)
        self.background = BackgroundVolume(self.cfg.background)
        self.free_space = FreeSpaceGrid(self.cfg.free_space) if self.cfg.places.free_space else None
        self.rows: list[ObservationRow] = []
        self.poses: list[tuple[int, int, np.ndarray]] = []
        self._views: list[DepthView] = []
        self.sightings: list[Sighting] = []  # segments too small to track, for the objects' timelines
        self._count = 0
        self.frames_without_depth = 0
        self.merged: dict[int, int] = {}  # track id → the track it was folded into
        # the preparer's state as of the last consumed frame (the preparer may run elsewhere, ahead)
        self.detector_status: dict[str, Any] = dict(self.preparer.detector_status)
        self.detector_classes: tuple[str, ...] = ()
        self.floor_height_m: float | None = getattr(self.preparer.segmenter, "floor_height_m", None)
        up = getattr(self.preparer.segmenter, "up_world", None)
        self.segmenter_up: tuple[float, ...] | None = None if up is None else tuple(float(v) for v in up)
        self.class_votes: list[tuple[int, int, int, float, float, float]] = []  # by track id
        self.box_groups: list[tuple[int, int, list[int]]] = []  # by track id
        self.guide_counts = {"frames": 0, "split": 0, "carved": 0, "seeded": 0}
        self.revisits = RevisitIndex(self.cfg.revisit)  # finished tracks a retiring one may be a revisit of
        self.revisit_joins = self.glimpses_taken_in = 0
        self._glimpses: set[int] = set()  # indexed tracks too short to be fragments on their own
        self._tally = ClassTally()  # the detector's votes by track id, for the revisit test
        self._members: dict[int, list[int]] = {}  # track id → the tracks folded into it (and itself)
        self._last_sure = np.zeros(0, bool)  # which of the latest detections guided the segments (the preparer's)
        self.box_rays: list[BoxRay] = []  # detections the depth has nothing of (mapping.depthless)

    def _tick(self, name: str, start: float) -> float:
        now = time.perf_counter()
        self.timings_ms[name].append((now - start) * 1e3)
        return now

    def step(self, frame: RGBDFrame) -> FrameOutput:
        """Segment, track, lift and integrate one frame."""
        return self.consume(self.prepare(frame))

    def prepare(self, frame: RGBDFrame) -> PreparedFrame:
        """Segmentation, detection and the depth view of one frame, in this process (see
        :func:`daaam_cli.mapping.prepare.prepared_frames` for the other places it can run)."""
        return self.preparer.prepare(frame)

    def consume(self, prepared: PreparedFrame) -> FrameOutput:
        """Track, lift (the preparer made each mask's voxels) and integrate a frame :meth:`prepare` made ready."""
        from daaam_cli.artifacts.map_tables import encode_mask

        frame, valid, segments, dets = prepared.frame, prepared.valid_px, prepared.segments, prepared.dets
        self.detector_status, self.detector_classes = prepared.detector_status, prepared.detector_classes
        self.floor_height_m, self.segmenter_up = prepared.floor_height_m, prepared.segmenter_up
        for name, seconds in prepared.ticks_s.items():
            self.timings_ms[name].append(seconds * 1e3)
        if valid == 0:
            self.frames_without_depth += 1
        self._last_sure = prepared.sure
        for k, v in prepared.guide_counts.items():
            self.guide_counts[k] += v
        t = time.perf_counter()
        tracked = self.tracker.step(frame, segments)
        self._fold_duplicates()
        if dets is not None and len(dets):
            self._vote(frame.index, tracked, dets, np.isfinite(frame.depth_m) & (frame.depth_m > 0))
        t = self._tick("track", t)
        rows = []
        exclude = np.zeros(frame.depth_m.shape, bool)
        for ts in tracked:
            seg = ts.segment
            x0, y0, x1, y1 = (int(v) for v in seg.box_xyxy)  # x1, y1 exclusive: as inclusive, one spare pixel
            obs = self.lifter.add(frame.index, frame.stamp_ns, ts.track_id, seg.mask, frame, (x0, y0, x1, y1),
                                  lifted=seg.lifted)
            box, png = encode_mask(seg.mask, seg.box_xyxy)
            rows.append(ObservationRow(frame.index, frame.stamp_ns, ts.track_id, seg.box_xyxy.astype(np.float32),
                                       int(seg.area_px), float(seg.score), np.asarray(obs.centroid_xyz), box, png,
                                       -1 if seg.gt_id is None else int(seg.gt_id)))
            exclude |= seg.mask
        self.rows.extend(rows)
        if dets is not None and len(dets):
            self.box_rays.extend(box_rays(frame, dets.boxes_xyxy, dets.class_ids, dets.scores, exclude,
                                          self.cfg.depthless))
        now = time.perf_counter()
        self.timings_ms["lift"][-1] += (now - t) * 1e3  # after the preparer's part (the masks' voxels)
        t = now
        integrate = valid and self._count % max(1, self.cfg.integrate_stride) == 0
        if integrate:
            self.background.integrate(frame, exclude)
        t = self._tick("integrate", t)
        if self.free_space is not None:
            if integrate:
                self.free_space.integrate(frame)
            self._tick("freespace", t)
        self.poses.append((frame.index, frame.stamp_ns, np.asarray(frame.T_world_cam)))
        self._views.append(prepared.view)
        self.sightings.extend(prepared.sightings)
        self._count += 1
        return FrameOutput(frame.index, tracked, rows)

    def _vote(self, frame_index: int, tracked: list[TrackedSegment], dets: Any, valid: np.ndarray) -> None:
        """Class votes of the tracked masks, and the groups of tracks inside one box."""
        dc = self.cfg.detector
        masks = {ts.track_id: ts.segment.mask for ts in tracked}
        for tid, mask in masks.items():
            for v in mask_votes(mask, dets.boxes_xyxy, dets.class_ids, dets.scores, dc.vote_min_overlap, valid):
                self.class_votes.append((tid, frame_index, v.class_id, v.weight, v.score, v.overlap))
                self._tally.add(tid, v.class_id, v.weight, frame_index)
        sure = self._last_sure  # the boxes that guided this frame's segments (dets are this frame's)
        boxes, class_ids, scores = dets.boxes_xyxy[sure], dets.class_ids[sure], dets.scores[sure]
        groups = box_members(masks, boxes, dc.group_min_inside)
        for tid, v in group_votes(masks, boxes, class_ids, scores, dc.group_min_inside, dc.vote_min_overlap, valid,
                                  members=groups):
            self.class_votes.append((tid, frame_index, v.class_id, v.weight, v.score, v.overlap))
            self._tally.add(tid, v.class_id, v.weight, frame_index)
        for k, members in groups.items():
            self.box_groups.append((frame_index, int(class_ids[k]), members))

    def _fold_duplicates(self) -> None:
        """Tracks the tracker merged as duplicates of one object: move their observations over."""
        for info in getattr(self.tracker, "removed", []):
            into = getattr(info, "merged_into", None)
            if into is None:
                self._retire(info.track_id)  # its geometry is final: a revisit joins its surface's track
                continue
            self.lifter.merge_tracks(info.track_id, into)
            self._fold(info.track_id, into)
            for row in self.rows:
                if row.track_id == info.track_id:
                    row.track_id = into

    def _fold(self, track_id: int, into: int) -> None:
        self.merged[track_id] = into
        self._members.setdefault(into, [into]).extend(self._members.pop(track_id, [track_id]))

    def _class_weights(self, track_id: int) -> dict[int, float]:
        weights: dict[int, float] = {}
        for t in self._members.get(track_id, [track_id]):
            for cid, w in self._tally.weights(t, _CLASS_PARAMS.min_frames).items():
                weights[cid] = weights.get(cid, 0.0) + w
        return weights

    def _retire(self, track_id: int) -> None:
        """A track that gets no more observations: fold it into the finished track of its surface
        when it is a revisit (:mod:`daaam_cli.mapping.revisit`), else index it as finished; spill
        its geometry either way."""
        rc, lift = self.cfg.revisit, self.lifter
        n_obs = lift.num_observations(track_id)
        if not rc.enabled or n_obs < rc.min_obs or lift.displacement_m(track_id) > self.cfg.lift.dynamic_threshold_m:
            lift.close(track_id)
            return
        pts, rgb = lift.cloud(track_id)
        mine = self._class_weights(track_id)
        glimpse = n_obs < self.cfg.tracker.min_obs_per_track

        def conflicts(other: int) -> bool:
            return other in self._glimpses or classes_conflict(mine, self._class_weights(other), _CLASS_PARAMS, alike=True)

        # the finished object of its surface first; failing that, a track that is not a glimpse takes in
        # a glimpse of its surface seen at other times (one seen alongside it is a leak of a segment, not
        # a sighting) and no larger than itself (a larger one saw more than this part of it); two glimpses
        # together make an object only with revisit.join_glimpses
        into = self.revisits.match(pts, rgb, conflicts=conflicts) if len(self.revisits) else None
        if into is None and (not glimpse or rc.join_glimpses) and self._glimpses:
            span, side = lift.frame_span(track_id), float(np.ptp(pts, axis=0).max()) if len(pts) else 0.0

            def unfit(other: int) -> bool:
                if other in self._glimpses and not glimpse and not self._may_take_in(span, side, other):
                    return True
                return classes_conflict(mine, self._class_weights(other), _CLASS_PARAMS, alike=True)

            into = self.revisits.match(pts, rgb, conflicts=unfit)
        if into is None:
            lift.close(track_id)
            # a glimpse (too short to be a fragment) is indexed too: a later track of its surface takes it
            # in, so the object's timeline starts at its first sighting, not at its first long track
            self.revisits.put(track_id, pts, rgb, glimpse=glimpse)
            if glimpse:
                self._glimpses.add(track_id)
            return
        took_glimpse = into in self._glimpses and not glimpse
        if took_glimpse:
            lift.forget_points(into)  # the track's own surface; the glimpse adds its observations
        lift.merge_tracks(track_id, into)
        self._fold(track_id, into)
        self.revisit_joins += 1
        if into in self._glimpses and lift.num_observations(into) >= self.cfg.tracker.min_obs_per_track:
            self._glimpses.discard(into)
            self.glimpses_taken_in += 1
        if lift.displacement_m(into) > self.cfg.lift.dynamic_threshold_m:  # together they travel: not a revisit
            self.revisits.remove(into)
            self._glimpses.discard(into)
        else:
            self.revisits.put(into, *lift.cloud(into), glimpse=into in self._glimpses)
        lift.close(into)

    def _may_take_in(self, span: tuple[int, int] | None, side: float, glimpse: int) -> bool:
        """Whether a track seen over the frames ``span``, whose largest side is ``side``, may take in
        the indexed ``glimpse``: seen at other times (one seen alongside it is a leak of a segment,
        not a sighting) and no larger (a larger one saw more than this part of it)."""
        return _apart(span, self.lifter.frame_span(glimpse)) and self.revisits.largest_side(glimpse) <= side

    def _cannot_take_in(self, glimpse: int, its_classes: dict[int, float], track: int) -> bool:
        """Whether ``glimpse`` may not join the finished ``track``: the glimpse itself, another
        glimpse, against :meth:`_may_take_in`, or classes in conflict."""
        return (track == glimpse or track in self._glimpses
                or not self._may_take_in(self.lifter.frame_span(track), self.revisits.largest_side(track), glimpse)
                or classes_conflict(its_classes, self._class_weights(track), _CLASS_PARAMS, alike=True))

    def _take_in_glimpses(self) -> None:
        """Glimpses that no track took in when it retired, offered once more to the finished tracks
        as they stand at the end: a glimpse of one side of an object, before its first long track
        saw another side, coincides with the surface its later revisits added (the same rules as at
        retirement: seen at other times, no larger than the track, no class conflict)."""
        if not self.cfg.revisit.enabled or not self._glimpses:
            return
        lift = self.lifter
        for g in sorted((t for t in self._glimpses if t in self.revisits), key=lambda t: lift.frame_span(t) or (0, 0)):
            pts, chroma, n_pts = self.revisits.points(g)  # as indexed: no spilled store is read back
            unfit = partial(self._cannot_take_in, g, self._class_weights(g))
            into = self.revisits.match(pts, None, conflicts=unfit, chroma=chroma, size=n_pts)
            if into is None:
                continue
            lift.forget_points(g)  # the track's own surface; the glimpse adds its observations
            lift.merge_tracks(g, into)
            self._fold(g, into)
            self.revisits.remove(g)
            self._glimpses.discard(g)
            self.revisit_joins += 1
            self.glimpses_taken_in += 1
            lift.close(into)

    def _gone_glimpses(self) -> set[int]:
        """The glimpses no track took in whose place a later frame saw empty (revisit.gone_glimpses):
        an object glimpsed before it was taken away. They become fragments however short, so the
        memory keeps the old place and when it was seen gone. A glimpse of a surface that is still
        there is never seen through, and stays out; so does one that moved while it was seen, or
        was gone within seconds (it passed through the view)."""
        rc = self.cfg.revisit
        if not rc.enabled or not rc.gone_glimpses:
            return set()
        lift = self.lifter
        glimpses = sorted(g for g in self._glimpses
                          if g in self.revisits and lift.num_observations(g) >= rc.gone_glimpse_min_obs
                          and lift.centre_spread_m(g) <= rc.gone_glimpse_max_spread_m)
        last_ns = [lift.last_stamp_ns(g) or 0 for g in glimpses]
        found = self._first_seen_empty([self.revisits.points(g)[0] for g in glimpses], last_ns)
        gap_ns = int(rc.gone_glimpse_min_gap_s * 1e9)
        return {g for g, last, ns in zip(glimpses, last_ns, found, strict=True) if ns is not None and ns - last >= gap_ns}

    def resolve_track(self, track_id: int) -> int:
        """The track a (possibly merged) track id ended up in."""
        seen = set()
        while track_id in self.merged and track_id not in seen:
            seen.add(track_id)
            track_id = self.merged[track_id]
        return track_id

    def finish(self) -> MapResult:
        """Fragments from the tracks, places from the background volume."""
        t = time.perf_counter()
        for info in getattr(self.tracker, "tracks", []):  # still live: they end here, and may be revisits too
            self._retire(info.track_id)
        self._take_in_glimpses()
        gone = self._gone_glimpses()
        for row in self.rows:  # folded at retirement: the rows follow
            row.track_id = self.resolve_track(row.track_id)
        try:
            fragments = self.lifter.finalize(self.cfg.tracker.min_obs_per_track, self.cfg.lift.dynamic_threshold_m,
                                             keep=gone)
        finally:
            self.lifter.cleanup()
        t = self._tick("finalize", t)
        surface = self.background.extract_points()
        static_pts = [f.points_xyz for f in fragments if not f.is_dynamic and len(f.points_xyz)]
        obstacles = np.concatenate(static_pts) if static_pts else None
        T = np.stack([p[2] for p in self.poses]) if self.poses else np.zeros((0, 4, 4))
        places = extract_places(surface.points_xyz, surface.normals_xyz, T, self.up_world, obstacles,
                                self.places_cfg, free_space=self.free_space)
        places.platform = self.platform_used
        fragments, dropped = drop_floor_fragments(fragments, places, self.cfg.floor_fragment_max_height_m)
        track_to_fragment = {f.track_id: f.fragment_id for f in fragments}
        seen = self._place_visibility(places)
        self._tick("places", t)
        result = MapResult(fragments, track_to_fragment, self.rows, places, seen, self.background, self.poses,
                           dict(self.timings_ms), dict(vars(self.tracker.counts)),
                           self.frames_without_depth)
        result.floor_fragments_dropped = dropped
        result.revisit_joins = self.revisit_joins
        result.glimpses_taken_in = self.glimpses_taken_in
        result.gone_glimpses = len(gone)

        def fragment_of(track_id: int) -> int:
            return track_to_fragment.get(self.resolve_track(track_id), -1)

        result.class_votes = [(fragment_of(tid), *rest) for tid, *rest in self.class_votes  # type: ignore[misc]
                              if fragment_of(tid) >= 0]
        for frame_index, cid, members in self.box_groups:
            fids = sorted({fragment_of(tid) for tid in members} - {-1})
            if len(fids) >= 2:
                result.box_groups.append((frame_index, cid, fids))
        result.detector_status = self.detector_status
        result.detector_classes = self.detector_classes
        result.guide_counts = dict(self.guide_counts)
        t = time.perf_counter()
        result.absent_since_ns = self._absences(fragments)
        t = self._tick("absence", t)
        static = [f for f in fragments if not f.is_dynamic]
        sightings = self.sightings + self._glimpse_sightings(track_to_fragment) if self.cfg.sightings.enabled else []
        static_xyz = [f.points_xyz for f in static]
        empty_before = self._first_seen_empty(static_xyz, [f.first_stamp_ns for f in static],
                                              backwards=True) if sightings else None
        stamps = assign_sightings(sightings, static_xyz, [f.points_rgb for f in static],
                                  [result.absent_since_ns.get(f.fragment_id) for f in static], self.cfg.sightings,
                                  empty_before)
        result.sighting_stamps_ns = {f.fragment_id: s for f, s in zip(static, stamps, strict=True) if s.size}
        result.sightings = len(sightings)
        self._tick("sightings", t)
        t = time.perf_counter()
        self._add_depthless(result)
        self._tick("depthless", t)
        result.timings_ms = dict(self.timings_ms)  # with the end's own steps (absence, sightings, depthless)
        return result

    def _add_depthless(self, result: MapResult) -> None:
        """The objects the depth has nothing of, triangulated from their detections' rays, as
        fragments with one observation (its box) and one class vote per view."""
        from daaam_cli.artifacts.map_tables import encode_mask

        objects = triangulate(self.box_rays, self.cfg.depthless) if self.cfg.depthless.enabled else []
        next_fid = max((f.fragment_id for f in result.fragments), default=-1) + 1
        next_tid = max([r.track_id for r in result.observations] + [f.track_id for f in result.fragments],
                       default=-1) + 1
        for k, obj in enumerate(objects):
            frag = depthless_fragment(obj, next_fid + k, next_tid + k)
            result.fragments.append(frag)
            result.track_to_fragment[frag.track_id] = frag.fragment_id
            for ray in obj.rays:
                x0, y0, x1, y1 = ray.box_xyxy
                mask = np.zeros((y1, x1), bool)
                mask[y0:y1, x0:x1] = True
                box, png = encode_mask(mask, np.asarray(ray.box_xyxy))
                result.observations.append(ObservationRow(
                    ray.frame_index, ray.stamp_ns, frag.track_id, np.asarray(ray.box_xyxy, np.float32),
                    (x1 - x0) * (y1 - y0), ray.score, np.asarray(obj.position_xyz, np.float64), box, png, -1))
                result.class_votes.append((frag.fragment_id, ray.frame_index, ray.class_id, ray.score, ray.score, 1.0))
        result.depthless = len(objects)

    def _glimpse_sightings(self, track_to_fragment: dict[int, int]) -> list[Sighting]:
        """The observations of the glimpses no track took in (too short to be fragments, their
        surface not one a fragment's revisit test matched: a segment that took in some of the shelf
        under the book) as sightings: each observation's centroid, the glimpse's colour and size."""
        left = {g for g in self._glimpses if g in self.revisits and g not in track_to_fragment}
        if not left:
            return []
        cam = {index: np.asarray(T)[:3, 3] for index, _, T in self.poses}
        out = []
        for row in self.rows:
            if row.track_id not in left or not np.all(np.isfinite(row.centroid_xyz)) or row.frame_index not in cam:
                continue
            _, chroma, _ = self.revisits.points(row.track_id)
            if chroma is None:
                continue
            xyz = np.asarray(row.centroid_xyz, np.float64)
            out.append(Sighting(row.frame_index, row.stamp_ns, xyz, chroma, self.revisits.largest_side(row.track_id),
                                float(np.linalg.norm(xyz - cam[row.frame_index]))))
        return out

    def _absences(self, fragments: list[Fragment]) -> dict[int, int]:
        """Fragment id → the stamp its place was first seen empty (static fragments; see
        :func:`daaam_cli.mapping.views.first_seen_empty`)."""
        static = [f for f in fragments if not f.is_dynamic and len(f.points_xyz)]
        found = self._first_seen_empty([f.points_xyz for f in static], [f.last_stamp_ns for f in static],
                                       [f.points_rgb for f in static])
        return {f.fragment_id: ns for f, ns in zip(static, found, strict=True) if ns is not None}

    def _first_seen_empty(self, points_xyz: list[np.ndarray], seen_ns: list[int],
                          points_rgb: list[np.ndarray] | None = None, backwards: bool = False) -> list[int | None]:
        """For each surface (its points, when it was last observed): the stamp its place was first
        seen empty, None when never (map.lift.absence_*; by colour too with ``points_rgb``). With
        ``backwards`` (``seen_ns``: when it was first observed), the last stamp before that at which
        it was seen empty (:func:`~daaam_cli.mapping.views.last_seen_empty_before`; depth only)."""
        lc = self.cfg.lift
        if lc.absence_min_share <= 0 or not points_xyz:
            return [None] * len(points_xyz)

        def sample(n: int, most: int) -> np.ndarray:
            return np.linspace(0, n - 1, min(n, most)).astype(np.int64)

        pts = [np.asarray(p, np.float64)[sample(len(p), lc.absence_sample_points)] for p in points_xyz]
        coloured = [(np.asarray(p, np.float64)[k], np.asarray(c)[k])
                    for p, c in zip(points_xyz, points_rgb, strict=True)
                    for k in [sample(len(p), lc.absence_colour_sample_points)]] \
            if lc.absence_colour_change > 0 and points_rgb is not None else None
        depth_test = {"min_share": lc.absence_min_share, "min_votes": lc.absence_min_votes,
                      "every_s": lc.absence_every_s, "through_margin_m": lc.absence_through_margin_m,
                      "consistent_margin_m": min(lc.motion_consistent_margin_m, lc.absence_through_margin_m)}
        if backwards:
            return last_seen_empty_before(self._views, pts, np.array(seen_ns, np.int64), **depth_test)
        return first_seen_empty(self._views, pts, np.array(seen_ns, np.int64), **depth_test, colour_points=coloured,
                                colour_change=lc.absence_colour_change, colour_min_blocks=lc.absence_colour_min_blocks,
                                colour_views=lc.absence_colour_views)

    def _seen_through(self, points_xyz: np.ndarray, last_seen_ns: np.ndarray) -> tuple[int, int]:
        lc = self.cfg.lift
        return seen_through_votes(self._views, points_xyz, last_seen_ns, lc.motion_through_margin_m,
                                  lc.motion_consistent_margin_m)

    def _place_visibility(self, places: PlacesResult) -> dict[int, tuple[int, int, int]]:
        """First/last stamp at which each place's floor point was in view and not occluded."""
        if not places.places or not self._views:
            return {}
        pts = np.stack([p.floor_xyz for p in places.places])
        first = np.full(len(pts), -1, np.int64)
        last = np.full(len(pts), -1, np.int64)
        count = np.zeros(len(pts), np.int64)
        for v in self._views:
            # min-pooled depth (nearest surface in the block): visible unless something is in front
            hit = in_view(v, pts, self.cfg.place_visibility_depth_m)
            first[hit] = np.where(first[hit] < 0, v.stamp_ns, first[hit])
            last[hit] = v.stamp_ns
            count[hit] += 1
        return {p.place_id: (int(first[k]), int(last[k]), int(count[k])) for k, p in enumerate(places.places)}

