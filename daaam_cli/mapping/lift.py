"""3D lifting of tracked 2D masks into world-frame fragments (paper §3A).

A :class:`FragmentAccumulator` is fed one observation at a time (a track id, its mask and
the RGB-D frame it was seen in) and keeps, per track, a voxel-downsampled world-frame point
set plus one robust 3D centroid per observation. :meth:`FragmentAccumulator.finalize` turns
tracks into :class:`Fragment` records: robust bounding box, centroid, per-observation
timeline and, for objects whose centre moved more than ``dynamic_threshold_m``, a trajectory.

The same calls serve the batch stage (feed every frame, finalize once) and a realtime runner
(feed each frame as it arrives, finalize tracks as the tracker retires them).
"""

from __future__ import annotations

from collections.abc import Callable, Collection
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from daaam_cli.core.types import RGBDFrame
from daaam_cli.mapping.config import LiftConfig
from daaam_cli.mapping.lift_mask import HALF_NEIGHBOUR_KEY_OFFSETS, LiftedMask, lift_mask, unpack_keys


@dataclass
class Observation:
    """One lifted mask observation (what a per-observation table row needs)."""

    frame_index: int
    stamp_ns: int
    track_id: int
    centroid_xyz: np.ndarray  # (3,) float64 world, NaN when too few valid depth pixels
    pixel_area: int  # mask pixels
    num_valid_px: int  # mask pixels with usable depth after outlier rejection
    bbox_xyxy: tuple[int, int, int, int]  # mask box in pixels, inclusive (x0, y0, x1, y1)
    extent_m: float = float("nan")  # largest side of the 5-95 % box of the observed points


@dataclass
class Fragment:
    """A tracked object lifted to 3D. All positions in the world frame, metres.

    ``centroid_xyz`` is the centre of the robust, world-axis-aligned bounding box (percentiles
    of the voxelised surface points, so uneven sampling of the surface does not pull it, and
    stray points do not stretch it); for a dynamic
    fragment the box, centroid and points describe its last position.
    Per-observation arrays (``obs_*``) are in feeding order (time order).
    """

    fragment_id: int
    track_id: int
    num_obs: int
    first_frame_index: int
    last_frame_index: int
    first_stamp_ns: int
    last_stamp_ns: int
    centroid_xyz: np.ndarray  # (3,) float64
    bbox_min_xyz: np.ndarray  # (3,) float64
    bbox_max_xyz: np.ndarray  # (3,) float64
    extent_xyz: np.ndarray  # (3,) float64
    points_xyz: np.ndarray  # (N, 3) float32
    points_rgb: np.ndarray  # (N, 3) uint8
    obs_frame_index: np.ndarray  # (M,) int64
    obs_stamp_ns: np.ndarray  # (M,) int64
    obs_centroid_xyz: np.ndarray  # (M, 3) float64, NaN rows where no valid depth
    obs_pixel_area: np.ndarray  # (M,) int64
    obs_bbox_xyxy: np.ndarray  # (M, 4) int32
    obs_extent_m: np.ndarray  # (M,) float64, NaN where no valid depth
    is_dynamic: bool
    centroid_spread_m: float  # max distance between smoothed observation centroids
    displacement_m: float  # centroid_spread_m minus the object's size (≥ 0): the move the dynamic test uses
    trajectory_stamp_ns: np.ndarray | None = None  # (K,) int64, dynamic fragments only
    trajectory_xyz: np.ndarray | None = None  # (K, 3) float64, smoothed centroids
    motion_votes: tuple[int, int] | None = None  # motion check (through, consistent); None: not tested
    depthless: bool = False  # placed by triangulating detections, not from depth (mapping.depthless)

    @property
    def num_points(self) -> int:
        return int(self.points_xyz.shape[0])


@dataclass
class _VoxelChunk:
    keys: np.ndarray  # (K,) int64 packed voxel index
    sums_xyz: np.ndarray  # (K, 3) float64
    sums_rgb: np.ndarray  # (K, 3) float64
    counts: np.ndarray  # (K,) int64
    last_obs: np.ndarray  # (K,) int64, index of the last observation that hit the voxel
    views: np.ndarray  # (K,) int64, how many observations hit the voxel


@dataclass
class _TrackState:
    frame_index: list[int] = field(default_factory=list)
    stamp_ns: list[int] = field(default_factory=list)
    centroid: list[np.ndarray] = field(default_factory=list)
    pixel_area: list[int] = field(default_factory=list)
    bbox: list[tuple[int, int, int, int]] = field(default_factory=list)
    extent: list[float] = field(default_factory=list)
    store: _VoxelChunk | None = None
    pending: list[_VoxelChunk] = field(default_factory=list)
    pending_size: int = 0
    spilled: Path | None = None  # the store of a retired track, on disk until the end


def _merge_chunks(chunks: list[_VoxelChunk]) -> _VoxelChunk:
    """Merge voxel chunks (given in observation order) into one with unique keys."""
    if len(chunks) == 1:
        return chunks[0]
    keys = np.concatenate([c.keys for c in chunks])
    last_obs = np.concatenate([c.last_obs for c in chunks])
    uniq, inverse = np.unique(keys, return_inverse=True)
    n = uniq.size
    sums_xyz = np.empty((n, 3))
    sums_rgb = np.empty((n, 3))
    xyz = np.concatenate([c.sums_xyz for c in chunks])
    rgb = np.concatenate([c.sums_rgb for c in chunks])
    for a in range(3):
        sums_xyz[:, a] = np.bincount(inverse, weights=xyz[:, a], minlength=n)
        sums_rgb[:, a] = np.bincount(inverse, weights=rgb[:, a], minlength=n)
    counts = np.bincount(inverse, weights=np.concatenate([c.counts for c in chunks]), minlength=n)
    views = np.bincount(inverse, weights=np.concatenate([c.views for c in chunks]), minlength=n)
    last = np.full(n, -1, dtype=np.int64)
    np.maximum.at(last, inverse, last_obs)
    return _VoxelChunk(uniq, sums_xyz, sums_rgb, counts.astype(np.int64), last, views.astype(np.int64))


def _running_median(values: np.ndarray, window: int) -> np.ndarray:
    if window <= 1 or values.shape[0] < 3:
        return values.copy()
    from scipy.ndimage import median_filter

    w = min(window, values.shape[0] if values.shape[0] % 2 else values.shape[0] - 1)
    return median_filter(values, size=(w, 1), mode="nearest")


def _max_pairwise_distance(points: np.ndarray, limit: int = 1500) -> float:
    if points.shape[0] < 2:
        return 0.0
    if points.shape[0] > limit:
        points = points[np.linspace(0, points.shape[0] - 1, limit).astype(int)]
    from scipy.spatial.distance import pdist

    return float(pdist(points).max())


class FragmentAccumulator:
    """Accumulates per-track world-frame geometry from masked depth.

    ``add`` costs O(mask pixels) for the mask scan plus O(max_pixels_per_observation log) for
    the voxel update; it never touches other tracks.
    """

    def __init__(self, config: LiftConfig | None = None,
                 seen_through: Callable[[np.ndarray, np.ndarray], tuple[int, int]] | None = None,
                 spill_dir: Path | None = None) -> None:
        """``seen_through(points_xyz, last_seen_ns) -> (through, consistent)`` answers the motion
        check (``config.motion_check``; :func:`daaam_cli.mapping.views.seen_through_votes` over
        the frames mapped so far); without it, the centroid test alone decides.

        ``spill_dir``: where retired tracks' voxel stores wait for the end of the run (read back
        exactly, so the fragments are the same), which keeps the memory of a long recording from
        growing with every track it ever saw; None keeps them in memory."""
        self.config = config or LiftConfig()
        self.seen_through = seen_through
        self._tracks: dict[int, _TrackState] = {}
        self._next_fragment_id = 0
        self.spill_dir = None if spill_dir is None else Path(spill_dir)
        if self.spill_dir is not None:
            import shutil

            shutil.rmtree(self.spill_dir, ignore_errors=True)  # a killed run's leftovers
            self.spill_dir.mkdir(parents=True)
        self.spilled = 0

    @property
    def track_ids(self) -> list[int]:
        return list(self._tracks)

    def num_observations(self, track_id: int) -> int:
        state = self._tracks.get(track_id)
        return 0 if state is None else len(state.frame_index)

    def last_stamp_ns(self, track_id: int) -> int | None:
        """The stamp of the track's last observation; None for an unknown or empty track."""
        state = self._tracks.get(track_id)
        return None if state is None or not state.stamp_ns else int(state.stamp_ns[-1])

    def frame_span(self, track_id: int) -> tuple[int, int] | None:
        """(first, last) frame index the track was observed in; None for an unknown or empty track."""
        state = self._tracks.get(track_id)
        return None if state is None or not state.frame_index else (state.frame_index[0], state.frame_index[-1])

    def add(self, frame_index: int, stamp_ns: int, track_id: int, mask: np.ndarray | None, frame: RGBDFrame,
            bbox_xyxy: tuple[int, int, int, int] | None = None, lifted: LiftedMask | None = None) -> Observation:
        """Lift one mask of ``frame`` for ``track_id``.

        ``mask``: (H, W) bool in the frame's image. ``bbox_xyxy`` (optional, inclusive pixel
        box that contains the mask) only speeds up the mask scan. ``lifted``: the mask already
        lifted by :func:`~daaam_cli.mapping.lift_mask.lift_mask` with this config (the map's
        prepare process does it), used instead of ``mask``.
        Returns the :class:`Observation` (its centroid is NaN when the mask has fewer than
        ``min_valid_pixels`` usable depth readings; the observation still counts).
        """
        cfg = self.config
        if lifted is None:
            if mask is None:
                raise ValueError("add needs a mask or its lifted voxels")
            lifted = lift_mask(cfg, mask, frame, bbox_xyxy)
        state = self._tracks.setdefault(track_id, _TrackState())
        obs_idx = len(state.frame_index)
        if lifted.keys is not None:
            n = lifted.keys.size
            state.pending.append(_VoxelChunk(lifted.keys, lifted.sums_xyz, lifted.sums_rgb, lifted.counts,
                                             np.full(n, obs_idx, np.int64), np.ones(n, np.int64)))
            state.pending_size += n
            if state.pending_size > max(4096, cfg.max_points_per_fragment):
                self._compact(state)
        state.frame_index.append(int(frame_index))
        state.stamp_ns.append(int(stamp_ns))
        state.centroid.append(lifted.centroid_xyz)
        state.pixel_area.append(lifted.area_px)
        state.bbox.append(lifted.box)
        state.extent.append(lifted.extent_m)
        return Observation(int(frame_index), int(stamp_ns), int(track_id), lifted.centroid_xyz, lifted.area_px,
                           lifted.num_valid, lifted.box, lifted.extent_m)

    def current_points(self, track_id: int) -> np.ndarray:
        """(N, 3) voxel-averaged world points of a live track so far (empty when unknown)."""
        state = self._tracks.get(track_id)
        if state is None:
            return np.zeros((0, 3))
        self._compact(state)
        if state.store is None or state.store.keys.size == 0:
            return np.zeros((0, 3))
        return state.store.sums_xyz / state.store.counts.astype(np.float64)[:, None]

    def cloud(self, track_id: int) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) voxel-averaged world points and (N, 3) mean colours (0-255, float) of a track
        so far, live or retired (a spilled store is read back and stays in memory until
        :meth:`close` spills it again); empty arrays when it has none."""
        state = self._tracks.get(track_id)
        if state is not None:
            self._compact(state)
        if state is None or state.store is None or state.store.keys.size == 0:
            return np.zeros((0, 3)), np.zeros((0, 3))
        counts = state.store.counts.astype(np.float64)[:, None]
        return state.store.sums_xyz / counts, state.store.sums_rgb / counts

    def displacement_m(self, track_id: int) -> float:
        """How far the track's smoothed centre moved beyond its size (the dynamic test's measure,
        see ``dynamic_threshold_m``); 0 for an unknown track."""
        state = self._tracks.get(track_id)
        return 0.0 if state is None else self._motion(state)[4]

    def centre_spread_m(self, track_id: int) -> float:
        """The largest distance between the track's smoothed centres (its size not taken off:
        :meth:`displacement_m` does that); 0 for an unknown track."""
        state = self._tracks.get(track_id)
        return 0.0 if state is None else self._motion(state)[2]

    def _motion(self, state: _TrackState) -> tuple[np.ndarray, np.ndarray, float, float, float]:
        """(smoothed valid centroids, their observation indices, spread, size, displacement)."""
        cent = np.vstack(state.centroid) if state.centroid else np.zeros((0, 3))
        valid_idx = np.flatnonzero(np.all(np.isfinite(cent), axis=1))
        smooth = _running_median(cent[valid_idx], self.config.smoothing_window)
        spread = _max_pairwise_distance(smooth)
        extents = np.asarray(state.extent, dtype=np.float64)
        size = float(np.median(extents[valid_idx])) if valid_idx.size else 0.0
        return smooth, valid_idx, spread, size, max(0.0, spread - size)

    def merge_tracks(self, src_track: int, dst_track: int) -> None:
        """Fold ``src_track``'s observations into ``dst_track`` (the tracker found one object
        under two ids); observation order stays by frame."""
        src = self._tracks.pop(src_track, None)
        if src is None or src_track == dst_track:
            if src is not None:
                self._tracks[src_track] = src
            return
        dst = self._tracks.get(dst_track)
        if dst is None:
            self._tracks[dst_track] = src
            return
        self._compact(src)  # (also brings a spilled store back)
        self._compact(dst)
        n_dst = len(dst.frame_index)
        order = np.argsort(np.asarray(dst.frame_index + src.frame_index), kind="stable")
        new_pos = np.empty(order.size, dtype=np.int64)
        new_pos[order] = np.arange(order.size)
        for name in ("frame_index", "stamp_ns", "centroid", "pixel_area", "bbox", "extent"):
            combined = getattr(dst, name) + getattr(src, name)
            setattr(dst, name, [combined[k] for k in order])
        chunks = []
        if dst.store is not None:
            dst.store.last_obs = new_pos[dst.store.last_obs]
            chunks.append(dst.store)
        if src.store is not None:
            src.store.last_obs = new_pos[src.store.last_obs + n_dst]
            chunks.append(src.store)
        dst.store = _merge_chunks(chunks) if chunks else None
        self._compact(dst)

    def forget_points(self, track_id: int) -> None:
        """Drop a track's voxels, keeping its observations (a glimpse taken in by a later track
        adds to that track's timeline, not to its surface: a glimpse's edges are often a leak)."""
        state = self._tracks.get(track_id)
        if state is None:
            return
        if state.spilled is not None:
            state.spilled.unlink(missing_ok=True)
        state.store, state.pending, state.pending_size, state.spilled = None, [], 0, None

    def close(self, track_id: int) -> None:
        """A track that gets no more observations (its tracker retired it): merge its voxel chunks
        now, so a finished track holds one compact store until the end, not one chunk per view."""
        state = self._tracks.get(track_id)
        if state is None:
            return
        if state.pending:
            self._compact(state)
        if self.spill_dir is not None and state.store is not None and state.spilled is None:
            path = self.spill_dir / f"track_{int(track_id)}.npz"
            st = state.store
            np.savez(path, keys=st.keys, sums_xyz=st.sums_xyz, sums_rgb=st.sums_rgb, counts=st.counts,
                     last_obs=st.last_obs, views=st.views)
            state.store, state.spilled = None, path
            self.spilled += 1

    def _restore(self, state: _TrackState) -> None:
        """Bring a spilled store back (a retired track that is merged, queried or finalized)."""
        if state.spilled is None:
            return
        with np.load(state.spilled) as z:
            state.store = _VoxelChunk(z["keys"], z["sums_xyz"], z["sums_rgb"], z["counts"], z["last_obs"], z["views"])
        state.spilled.unlink(missing_ok=True)
        state.spilled = None

    def cleanup(self) -> None:
        """Remove the spill folder (after finalize, or when a run stops)."""
        if self.spill_dir is not None:
            import shutil

            shutil.rmtree(self.spill_dir, ignore_errors=True)

    def _compact(self, state: _TrackState) -> None:
        self._restore(state)
        chunks = ([state.store] if state.store is not None else []) + state.pending
        if not chunks:
            return
        merged = _merge_chunks(chunks)
        cap = 4 * self.config.max_points_per_fragment
        if merged.keys.size > cap:
            keep = np.sort(np.argsort(-merged.last_obs, kind="stable")[:cap])
            merged = _VoxelChunk(merged.keys[keep], merged.sums_xyz[keep], merged.sums_rgb[keep],
                                 merged.counts[keep], merged.last_obs[keep], merged.views[keep])
        state.store = merged
        state.pending = []
        state.pending_size = 0

    def finalize(self, min_obs: int | None = None, dynamic_threshold_m: float | None = None,
                 track_ids: list[int] | None = None, keep: Collection[int] = ()) -> list[Fragment]:
        """Turn tracks into fragments and forget them.

        ``track_ids``: the tracks to finalize (default: all, e.g. at the end of a batch run;
        a realtime runner passes the tracks its tracker retired). Tracks with fewer than
        ``min_obs`` observations (unless in ``keep``), or with no observation that had usable depth,
        are dropped.
        Fragment ids are assigned in order of first observation, continuing across calls.
        """
        cfg = self.config
        min_obs = cfg.min_obs if min_obs is None else min_obs
        thr = cfg.dynamic_threshold_m if dynamic_threshold_m is None else dynamic_threshold_m
        ids = list(self._tracks) if track_ids is None else [t for t in track_ids if t in self._tracks]
        states = [(tid, self._tracks.pop(tid)) for tid in ids]
        states.sort(key=lambda s: (s[1].frame_index[0] if s[1].frame_index else 0, s[0]))
        out = []
        for tid, state in states:
            if len(state.frame_index) >= min_obs or tid in keep:
                frag = self._build(tid, state, thr)
                if frag is not None:
                    out.append(frag)
            # its voxel store is done with (a spilled one was read back): memory holds the fragments
            # only, not every track's store at once
            state.store, state.pending = None, []
            if state.spilled is not None:
                state.spilled.unlink(missing_ok=True)
                state.spilled = None
        return out

    def _build(self, track_id: int, state: _TrackState, thr: float) -> Fragment | None:
        cfg = self.config
        self._compact(state)
        if state.store is None or state.store.keys.size == 0:
            return None
        store = state.store
        cent = np.vstack(state.centroid)
        extents = np.asarray(state.extent, dtype=np.float64)
        smooth, valid_idx, spread, size, displacement = self._motion(state)
        is_dynamic = displacement > thr
        votes = None
        if is_dynamic and cfg.motion_check and self.seen_through is not None:
            votes = self._motion_votes(state, smooth, valid_idx)
            through, consistent = votes
            if through + consistent >= cfg.motion_min_votes and through < cfg.motion_min_through * (through + consistent):
                is_dynamic = False  # the surface it "left" is still there: a static object seen piecewise
        sel = np.ones(store.keys.size, dtype=bool)
        traj_stamp = traj_xyz = None
        if is_dynamic:
            # Keep the geometry of the last position: voxels last hit by observations whose
            # smoothed centre lies within half the object's size of the final one.
            near = np.linalg.norm(smooth - smooth[-1], axis=1) <= max(0.5 * size, 0.05)
            near_obs = np.zeros(len(state.frame_index), dtype=bool)
            near_obs[valid_idx[near]] = True
            sel = near_obs[store.last_obs]
            traj_stamp = np.asarray(state.stamp_ns, dtype=np.int64)[valid_idx]
            traj_xyz = smooth.astype(np.float64)
        sel = self._confirmed(sel, store, len(state.frame_index))
        counts = store.counts[sel].astype(np.float64)[:, None]
        pts = store.sums_xyz[sel] / counts
        rgb = store.sums_rgb[sel] / counts
        if pts.shape[0] > cfg.max_points_per_fragment:
            pick = np.linspace(0, pts.shape[0] - 1, cfg.max_points_per_fragment).astype(np.int64)
            pts, rgb = pts[pick], rgb[pick]
        q_lo, q_hi = cfg.bbox_percentiles
        lo, hi = np.percentile(pts, [q_lo, q_hi], axis=0)
        # widen the percentile box to the full range a uniform spread would have
        # (the 2-98 % box of a uniformly sampled side is 96 % of it)
        span = hi - lo
        lo = lo - span * q_lo / max(q_hi - q_lo, 1e-6)
        hi = hi + span * (100.0 - q_hi) / max(q_hi - q_lo, 1e-6)
        frag = Fragment(
            fragment_id=self._next_fragment_id,
            track_id=int(track_id),
            num_obs=len(state.frame_index),
            first_frame_index=state.frame_index[0],
            last_frame_index=state.frame_index[-1],
            first_stamp_ns=state.stamp_ns[0],
            last_stamp_ns=state.stamp_ns[-1],
            centroid_xyz=(lo + hi) / 2.0,
            bbox_min_xyz=lo,
            bbox_max_xyz=hi,
            extent_xyz=hi - lo,
            points_xyz=pts.astype(np.float32),
            points_rgb=np.clip(np.rint(rgb), 0, 255).astype(np.uint8),
            obs_frame_index=np.asarray(state.frame_index, dtype=np.int64),
            obs_stamp_ns=np.asarray(state.stamp_ns, dtype=np.int64),
            obs_centroid_xyz=cent,
            obs_pixel_area=np.asarray(state.pixel_area, dtype=np.int64),
            obs_bbox_xyxy=np.asarray(state.bbox, dtype=np.int32).reshape(-1, 4),
            obs_extent_m=extents,
            is_dynamic=bool(is_dynamic),
            centroid_spread_m=spread,
            displacement_m=displacement,
            trajectory_stamp_ns=traj_stamp,
            trajectory_xyz=traj_xyz,
            motion_votes=votes,
        )
        self._next_fragment_id += 1
        return frag

    def _confirmed(self, sel: np.ndarray, store: _VoxelChunk, num_obs: int) -> np.ndarray:
        """``sel`` less the islands no second view confirms: voxels are grouped into pieces that
        touch (26-neighbours on the voxel grid), and a piece none of whose voxels at least
        ``min_voxel_views`` of the track's views hit is dropped. One frame whose segment leaked
        onto a neighbour (a mug joined to the bottle beside it) adds such an island; a surface's
        edge seen once touches the rest and stays. A track with fewer views than twice
        ``min_voxel_views``, or whose confirmed pieces would hold less than
        ``min_confirmed_share`` of the selection, keeps every voxel."""
        cfg = self.config
        if cfg.min_voxel_views <= 1 or num_obs < 2 * cfg.min_voxel_views:
            return sel
        idx = np.flatnonzero(sel)  # the store's keys are sorted (np.unique), so these are too
        weak = store.views[idx] < cfg.min_voxel_views
        if not weak.any() or weak.all():
            return sel
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components
        from scipy.spatial import cKDTree

        keys = store.keys[idx]
        rows, cols = [], []
        for offset in HALF_NEIGHBOUR_KEY_OFFSETS:
            want = keys + offset
            at = np.minimum(np.searchsorted(keys, want), keys.size - 1)
            hit = np.flatnonzero(keys[at] == want)
            rows.append(hit)
            cols.append(at[hit])
        r, c = np.concatenate(rows), np.concatenate(cols)
        graph = coo_matrix((np.ones(r.size, np.int8), (r, c)), shape=(idx.size, idx.size))
        _, label = connected_components(graph, directed=False)
        confirmed_piece = np.zeros(label.max() + 1, dtype=bool)
        confirmed_piece[label[~weak]] = True
        keep = confirmed_piece[label]
        if not keep.all():  # an island within island_gap_m of the confirmed surface is of it
            ijk = unpack_keys(keys)
            reach = cfg.island_gap_m / cfg.voxel_size_m
            d, _ = cKDTree(ijk[keep].astype(np.float64)).query(ijk[~keep].astype(np.float64),
                                                              distance_upper_bound=reach + 1e-6)
            near_piece = np.zeros_like(confirmed_piece)
            near_piece[label[~keep][np.isfinite(d)]] = True
            keep |= near_piece[label]
        if keep.sum() < cfg.min_confirmed_share * idx.size:
            return sel
        out = np.zeros_like(sel)
        out[idx[keep]] = True
        return out

    def _motion_votes(self, state: _TrackState, smooth: np.ndarray, valid_idx: np.ndarray) -> tuple[int, int]:
        """Seen-through votes on the voxels this track saw away from its final position, from
        the frames taken once the object had arrived there (closer to its final than to its first
        position): if it really moved, its old place is empty by then; a static object seen piece
        by piece is still there. Frames before that may show an object that moves only later."""
        cfg = self.config
        store = state.store
        assert store is not None and self.seen_through is not None
        pts = store.sums_xyz / store.counts.astype(np.float64)[:, None]
        left = np.flatnonzero(np.linalg.norm(pts - smooth[-1], axis=1) > 0.5)
        if left.size == 0:
            return 0, 0
        if left.size > cfg.motion_sample_points:
            left = left[np.linspace(0, left.size - 1, cfg.motion_sample_points).astype(np.int64)]
        stamps = np.asarray(state.stamp_ns, dtype=np.int64)
        # "arrived": the first observation closer to the final position than to the first one
        past_half = np.flatnonzero(np.linalg.norm(smooth - smooth[-1], axis=1)
                                   < np.linalg.norm(smooth - smooth[0], axis=1))
        arrived_ns = int(stamps[valid_idx[past_half[0]]]) if past_half.size else int(stamps[-1])
        last_seen = np.maximum(stamps[store.last_obs[left]], arrived_ns)
        return self.seen_through(pts[left], last_seen)
