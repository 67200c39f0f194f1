"""Wiring of the map stage: frames.parquet → MapStep → map/ artifacts."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from daaam_cli.artifacts import frames as frames_artifact
from daaam_cli.artifacts import layout
from daaam_cli.artifacts import map_tables as mt
from daaam_cli.artifacts.atomic import atomic_path, write_json_atomic
from daaam_cli.artifacts.parquet_io import TableHeader, write_table
from daaam_cli.artifacts.run_dir import RunDir, StageOutcome, fingerprint_of
from daaam_cli.core.config_fields import config_hash
from daaam_cli.errors import InputError
from daaam_cli.ingest.feed import IngestFeed

OUTPUTS = [layout.MAP_OBSERVATIONS, layout.MAP_FRAGMENTS, layout.MAP_PLACES, layout.MAP_PLACE_EDGES,
           layout.MAP_BACKGROUND_MESH, layout.MAP_TRAJECTORY, layout.MAP_CLASS_VOTES, layout.MAP_BOX_GROUPS,
           layout.MAP_SUMMARY]


def _header(fmt: str, cfg_hash: str, extra: dict[str, Any] | None = None) -> TableHeader:
    return TableHeader(format=fmt, schema_version=mt.SCHEMA_VERSION, config_hash=cfg_hash, extra=extra or {})


def write_map_artifacts(run: RunDir, result: Any, cfg_hash: str, up_world: np.ndarray | None,
                        run_facts: dict[str, Any] | None = None) -> dict[str, Any]:
    import open3d as o3d
    import pyarrow as pa

    from daaam_cli.mapping.pipeline import MapResult

    assert isinstance(result, MapResult)
    rows = result.observations
    write_table(run / layout.MAP_OBSERVATIONS, pa.Table.from_pydict({
        "frame_index": [r.frame_index for r in rows],
        "stamp_ns": [r.stamp_ns for r in rows],
        "track_id": [r.track_id for r in rows],
        "fragment_id": [result.track_to_fragment.get(r.track_id, -1) for r in rows],
        "box_xyxy": [r.box_xyxy.tolist() for r in rows],
        "area_px": [r.area_px for r in rows],
        "score": [r.score for r in rows],
        "centroid_xyz": [np.asarray(r.centroid_xyz, float).tolist() for r in rows],
        "mask_box": [r.mask_box for r in rows],
        "mask_png": [r.mask_png for r in rows],
        "gt_id": [r.gt_id for r in rows],
    }, schema=mt.observations_schema()), _header(mt.OBS_FORMAT, cfg_hash))
    frags = result.fragments
    write_table(run / layout.MAP_FRAGMENTS, pa.Table.from_pydict({
        "fragment_id": [f.fragment_id for f in frags],
        "track_id": [f.track_id for f in frags],
        "num_obs": [f.num_obs for f in frags],
        "first_frame_index": [f.first_frame_index for f in frags],
        "last_frame_index": [f.last_frame_index for f in frags],
        "first_stamp_ns": [f.first_stamp_ns for f in frags],
        "last_stamp_ns": [f.last_stamp_ns for f in frags],
        "centroid_xyz": [f.centroid_xyz.tolist() for f in frags],
        "bbox_min_xyz": [f.bbox_min_xyz.tolist() for f in frags],
        "bbox_max_xyz": [f.bbox_max_xyz.tolist() for f in frags],
        "extent_xyz": [f.extent_xyz.tolist() for f in frags],
        "dynamic": [bool(f.is_dynamic) for f in frags],
        "displacement_m": [float(f.displacement_m) for f in frags],
        "trajectory_stamp_ns": [[] if f.trajectory_stamp_ns is None else f.trajectory_stamp_ns.tolist() for f in frags],
        "trajectory_xyz": [[] if f.trajectory_xyz is None else f.trajectory_xyz.ravel().tolist() for f in frags],
        "num_points": [len(f.points_xyz) for f in frags],
        "points_xyz_f32": [np.asarray(f.points_xyz, np.float32).tobytes() for f in frags],
        "points_rgb_u8": [np.asarray(f.points_rgb, np.uint8).tobytes() for f in frags],
        "gt_id": [result.fragment_gt_id(f) for f in frags],
        "absent_since_ns": [result.absent_since_ns.get(f.fragment_id) for f in frags],
        "sighting_stamps_ns": [result.sighting_stamps_ns.get(f.fragment_id, np.zeros(0, np.int64)).tolist()
                               for f in frags],
        "depthless": [bool(f.depthless) for f in frags],
    }, schema=mt.fragments_schema()), _header(mt.FRAG_FORMAT, cfg_hash))
    pr = result.places
    places_extra = {"up_world": np.asarray(pr.up_world).tolist(), "up_source": pr.up_source,
                    "floor_height_m": None if not pr.floor_found else float(pr.floor_height_m), "note": pr.note}
    write_table(run / layout.MAP_PLACES, pa.Table.from_pydict({
        "place_id": [p.place_id for p in pr.places],
        "centre_xyz": [np.asarray(p.centre_xyz).tolist() for p in pr.places],
        "floor_xyz": [np.asarray(p.floor_xyz).tolist() for p in pr.places],
        "corners_xyz": [np.asarray(p.corners_xyz).ravel().tolist() for p in pr.places],
        "size_m": [list(p.size_m) for p in pr.places],
        "side_labels": [list(p.side_labels) for p in pr.places],
        "first_seen_ns": [result.place_seen_ns.get(p.place_id, (-1, -1, 0))[0] for p in pr.places],
        "last_seen_ns": [result.place_seen_ns.get(p.place_id, (-1, -1, 0))[1] for p in pr.places],
        "num_frames_seen": [result.place_seen_ns.get(p.place_id, (-1, -1, 0))[2] for p in pr.places],
    }, schema=mt.places_schema()), _header(mt.PLACES_FORMAT, cfg_hash, places_extra))
    write_table(run / layout.MAP_PLACE_EDGES, pa.Table.from_pydict({
        "place_a": [e.place_a for e in pr.edges], "place_b": [e.place_b for e in pr.edges],
        "overlap_m": [float(e.overlap_m) for e in pr.edges],
        "via": [e.via for e in pr.edges], "length_m": [float(e.length_m) for e in pr.edges],
    }, schema=mt.edges_schema()), _header(mt.EDGES_FORMAT, cfg_hash))
    write_table(run / layout.MAP_TRAJECTORY, pa.Table.from_pydict({
        "frame_index": [p[0] for p in result.poses], "stamp_ns": [p[1] for p in result.poses],
        "T_world_cam": [np.asarray(p[2]).ravel().tolist() for p in result.poses],
    }, schema=mt.trajectory_schema()), _header(mt.TRAJ_FORMAT, cfg_hash))
    from daaam_cli.mapping.debug import write_traversability

    cam_xyz = np.asarray([np.asarray(p[2])[:3, 3] for p in result.poses]).reshape(-1, 3)
    write_traversability(run / layout.MAP_TRAVERSABILITY_PNG, run / layout.MAP_TRAVERSABILITY_NPZ, pr, cam_xyz)
    mesh = result.background.extract_mesh()
    if mesh.has_vertex_colors():  # TSDF colour averages can overshoot [0, 1] slightly
        mesh.vertex_colors = o3d.utility.Vector3dVector(np.clip(np.asarray(mesh.vertex_colors), 0.0, 1.0))
    with atomic_path(run / layout.MAP_BACKGROUND_MESH) as tmp:
        ply = tmp.with_suffix(".ply")
        if not o3d.io.write_triangle_mesh(str(ply), mesh):
            raise InputError(f"could not write the background mesh to '{run / layout.MAP_BACKGROUND_MESH}'")
        ply.replace(tmp)
    names = result.detector_classes
    extra = {"detector": result.detector_status, "classes": list(names)}
    votes = result.class_votes
    write_table(run / layout.MAP_CLASS_VOTES, pa.table({
        "fragment_id": pa.array([v[0] for v in votes], pa.int32()),
        "frame_index": pa.array([v[1] for v in votes], pa.int32()),
        "class_id": pa.array([v[2] for v in votes], pa.int32()),
        "class_name": pa.array([names[v[2]] for v in votes], pa.string()),
        "weight": pa.array([v[3] for v in votes], pa.float64()),
        "score": pa.array([v[4] for v in votes], pa.float64()),
        "overlap": pa.array([v[5] for v in votes], pa.float64()),
    }), _header(mt.CLASS_VOTES_FORMAT, cfg_hash, extra))
    groups = result.box_groups
    write_table(run / layout.MAP_BOX_GROUPS, pa.table({
        "frame_index": pa.array([g[0] for g in groups], pa.int32()),
        "class_id": pa.array([g[1] for g in groups], pa.int32()),
        "class_name": pa.array([names[g[1]] for g in groups], pa.string()),
        "fragment_ids": pa.array([g[2] for g in groups], pa.list_(pa.int32())),
    }), _header(mt.BOX_GROUPS_FORMAT, cfg_hash, extra))
    timings = {k: {"median_ms": round(float(np.median(v)), 3), "total_s": round(float(np.sum(v)) / 1e3, 3),
                   "count": len(v)}
               for k, v in result.timings_ms.items() if v}
    summary = {
        "frames": len(result.poses),
        "frames_without_depth": result.frames_without_depth,
        "observations": len(rows),
        "tracks": len({r.track_id for r in rows}),
        "fragments": len(frags),
        "revisit_joins": result.revisit_joins,
        "glimpses_taken_in": result.glimpses_taken_in,
        "gone_glimpses": result.gone_glimpses,
        "sightings": result.sightings,
        "sightings_assigned": int(sum(len(v) for v in result.sighting_stamps_ns.values())),
        "dynamic_fragments": sum(bool(f.is_dynamic) for f in frags),
        "depthless_fragments": result.depthless,
        "dynamic_rejected": sum(f.motion_votes is not None and not f.is_dynamic for f in frags),
        "floor_fragments_dropped": result.floor_fragments_dropped,
        "places": len(pr.places),
        "place_edges": len(pr.edges),
        "corridor_edges": sum(e.via == "corridor" for e in pr.edges),
        "platform": pr.platform,
        "footprint_radius_m": pr.footprint_radius_m,
        "traversable_cells": int(pr.grid.traversable.sum()) if pr.grid is not None else 0,
        "free_space_floor_cells": (int(pr.grid.floor_from_free_space.sum())
                                   if pr.grid is not None and pr.grid.floor_from_free_space is not None else 0),
        "floor_found": bool(pr.floor_found),
        "floor_height_m": places_extra["floor_height_m"],
        "up_world": places_extra["up_world"],
        "up_source": pr.up_source,
        "background_vertices": len(mesh.vertices),
        "background_triangles": len(mesh.triangles),
        "tracker": result.tracker_counts,
        "detector": {**result.detector_status, **result.guide_counts, "class_votes": len(votes),
                     "box_groups": len(groups)},
        "timings": timings,
        "note": pr.note,
    }
    summary.update(run_facts or {})  # what the caller knows of the run: debug images, workers
    write_json_atomic(run / layout.MAP_SUMMARY, summary)
    return summary


def map_fingerprint(cfg: Any, ingest_fingerprint: str | None, debug_images: int) -> str:
    return fingerprint_of("map", config_hash(cfg.map), ingest_fingerprint, debug_images)


def run_map(run_path: Path, cfg: Any, force: bool = False, debug_images: int | None = None,
            on_frames_done: Callable[[], Any] | None = None, feed: IngestFeed | None = None) -> StageOutcome:
    """The map stage. ``on_frames_done`` is called once every frame is mapped, before the
    fragments and places are made (on one core: ``daaam run`` starts loading describe's text
    embedder on the other then). With ``feed`` (an opened, streaming
    :class:`~daaam_cli.ingest.feed.IngestFeed`) the frames come from an ingest running alongside,
    as it writes them, and the artifacts are written once that ingest has completed."""
    from daaam_cli.core.workers import set_workers
    from daaam_cli.mapping.pipeline import MapStep
    from daaam_cli.mapping.prepare import FrameFile, map_workers, prepared_frames

    set_workers(cfg.runtime.workers)
    run = RunDir(run_path)
    frames_path = run / layout.FRAMES
    n_debug = cfg.map.debug_images if debug_images is None else debug_images
    if feed is None:
        ingest_fingerprint = run.require_stage("ingest", hint=f"daaam ingest SRC --out {run_path}").get("fingerprint")
        info = frames_artifact.frames_info(frames_path)
    else:
        if n_debug:
            raise ValueError("debug images need the number of frames: map them from the file")  # the caller's bug
        ingest_fingerprint = feed.fingerprint
        info = frames_artifact.FramesInfo(frames_path, 0, feed.extra, config_hash(cfg.ingest))
    section_hash = config_hash(cfg.map)
    fingerprint = map_fingerprint(cfg, ingest_fingerprint, n_debug)

    def body() -> dict[str, Any]:
        step = MapStep(cfg.map, info.up_world, info.platform, spill_dir=run / layout.MAP_SPILL_DIR)
        try:
            return _map_frames(step)
        finally:
            step.lifter.cleanup()

    def _map_frames(step: MapStep) -> dict[str, Any]:
        stride = max(1, cfg.map.frame_stride)
        debug_every = max(1, info.num_frames // max(1, n_debug)) if n_debug else 0
        debug_dir = run / layout.MAP_DEBUG_DIR
        written = 0
        frames = FrameFile(str(frames_path), stride) if feed is None else feed.frames(stride)
        workers = map_workers(cfg.map.workers)
        for prepared in prepared_frames(step.preparer, frames, workers):
            frame = prepared.frame
            out = step.consume(prepared)
            if n_debug and written < n_debug and frame.index % debug_every == 0:
                from daaam_cli.mapping.debug import write_overlay

                write_overlay(debug_dir / f"frame_{frame.index:06d}.png", frame, out.tracked)
                written += 1
        if step.frames_without_depth == len(step.poses):
            raise InputError(f"'{frames_path}': none of the {len(step.poses)} frames has valid depth; "
                             "check the depth topic / depth scale of the recording")
        if on_frames_done is not None:
            on_frames_done()
        result = step.finish()
        facts: dict[str, Any] = {"debug_images": written, "workers": workers}
        if feed is not None:
            feed.wait_done()  # artifacts of a map whose ingest failed would be trusted by the next stage
            facts["mapped_while_ingesting"] = True
        return write_map_artifacts(run, result, section_hash, info.up_world, run_facts=facts)

    return run.run_stage("map", fingerprint, OUTPUTS, body, force=force)
