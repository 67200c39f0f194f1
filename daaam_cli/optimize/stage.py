"""Wiring of the optimize stage: map + describe artifacts → factor graph → reconciliation.

Output ``optimize/objects.json`` (format ``daaam.optimize.objects``): the reconciled
objects with positions corrected by the factor graph, description histories, timelines
and trajectories, plus the optimised agent poses.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from daaam_cli.artifacts import layout
from daaam_cli.artifacts import map_tables as mt
from daaam_cli.artifacts.atomic import write_json_atomic
from daaam_cli.artifacts.parquet_io import read_header, read_table
from daaam_cli.artifacts.run_dir import RunDir, StageOutcome, fingerprint_of
from daaam_cli.core.config_fields import config_hash
from daaam_cli.core.geometry import invert_T

FORMAT = "daaam.optimize.objects"
SCHEMA_VERSION = "1.3"  # 1.1: class_name, class_score, class_votes; 1.2: absent_since_s; 1.3: depthless



def intervals_from_stamps(t_s: np.ndarray, gap_s: float) -> list[tuple[float, float]]:
    """Join sorted observation times into [start, end] intervals (gaps > ``gap_s`` split)."""
    t = np.sort(np.asarray(t_s, dtype=np.float64))
    if t.size == 0:
        return []
    cuts = np.flatnonzero(np.diff(t) > gap_s)
    starts = np.r_[0, cuts + 1]
    ends = np.r_[cuts, t.size - 1]
    return [(float(t[s]), float(t[e])) for s, e in zip(starts, ends, strict=True)]


def _mean_feature(rows: list[Any]) -> np.ndarray | None:
    """The L2-normalised mean of a fragment's description features, or None without any."""
    if not rows:
        return None
    mean = np.mean([np.asarray(r, dtype=np.float64) for r in rows], axis=0)
    return mean / max(float(np.linalg.norm(mean)), 1e-12)


def _box_pairs(run: RunDir, frag_ids: np.ndarray, obs_frame: np.ndarray, obs_frag: np.ndarray,
               detected_frames: set[int], min_frames: int, min_share: float) -> list[tuple[int, int]]:
    """Index pairs of fragments the map's detector saw inside one box in at least ``min_frames``
    frames and in at least ``min_share`` of the detector's frames where both were observed."""
    path = run / layout.MAP_BOX_GROUPS
    if not path.exists():
        return []
    groups = read_table(path, mt.BOX_GROUPS_FORMAT, mt.MAJOR)
    together: dict[tuple[int, int], set[int]] = {}
    for frame, fids in zip(groups.column("frame_index").to_pylist(), groups.column("fragment_ids").to_pylist(),
                           strict=True):
        detected_frames.add(int(frame))
        for i, a in enumerate(fids):
            for b in fids[i + 1:]:
                together.setdefault((min(a, b), max(a, b)), set()).add(int(frame))
    index = {int(f): k for k, f in enumerate(frag_ids)}
    detected = np.asarray(sorted(detected_frames))
    pairs = []
    for (a, b), frames in sorted(together.items()):
        if a not in index or b not in index or len(frames) < min_frames:
            continue
        both = np.intersect1d(np.intersect1d(obs_frame[obs_frag == a], obs_frame[obs_frag == b]), detected)
        if len(frames) >= min_share * max(len(both), 1):
            pairs.append((index[a], index[b]))
    return pairs


def run_optimize(run_path: Path, cfg: Any, force: bool = False) -> StageOutcome:
    from daaam_cli.core.classes import ClassTally, name_the_class, plausible_classes
    from daaam_cli.describe import stage as ds
    from daaam_cli.optimize.factor_graph import Observation, optimize
    from daaam_cli.optimize.reconcile import FragmentRecord, moving_class_trajectory, reconcile

    run = RunDir(run_path)
    rec = run.require_stage("describe")
    section_hash = config_hash(cfg.optimize)
    fingerprint = fingerprint_of("optimize", section_hash, rec.get("fingerprint"))
    oc = cfg.optimize

    def body() -> dict[str, Any]:
        t0 = time.perf_counter()
        m = ds.load_map(run)
        obs, frags, traj = m["obs"], m["frags"], m["traj"]
        desc = read_table(run / layout.DESCRIBE_DESCRIPTIONS, ds.DESC_FORMAT, ds.MAJOR)
        feature_models = read_header(run / layout.DESCRIBE_DESCRIPTIONS).extra.get("feature_models", {})
        traj_frames = np.asarray(traj.column("frame_index").to_pylist())
        traj_stamps = np.asarray(traj.column("stamp_ns").to_pylist(), dtype=np.int64)
        traj_T = np.asarray(traj.column("T_world_cam").to_pylist(), dtype=np.float64).reshape(-1, 4, 4)
        origin_ns = int(traj_stamps.min()) if len(traj_stamps) else 0

        def sec(ns: Any) -> np.ndarray:
            return (np.asarray(ns, dtype=np.int64) - origin_ns) / 1e9

        frag_ids = np.asarray(frags.column("fragment_id").to_pylist())
        dynamic = np.asarray(frags.column("dynamic").to_pylist(), dtype=bool)
        absent_ns = (frags.column("absent_since_ns").to_pylist() if "absent_since_ns" in frags.column_names
                     else [None] * len(frag_ids))  # map artifacts before 1.3 have no absences
        sighted_ns = (frags.column("sighting_stamps_ns").to_pylist() if "sighting_stamps_ns" in frags.column_names
                      else [None] * len(frag_ids))  # ... and before 1.4 no sightings
        depthless = {int(f): bool(d) for f, d in zip(frag_ids, frags.column("depthless").to_pylist()
                                                     if "depthless" in frags.column_names else [False] * len(frag_ids),
                                                     strict=True)}  # ... and before 1.5 none placed without depth
        centroids = np.asarray(frags.column("centroid_xyz").to_pylist(), dtype=np.float64).reshape(-1, 3)
        bmin = np.asarray(frags.column("bbox_min_xyz").to_pylist(), dtype=np.float64).reshape(-1, 3)
        bmax = np.asarray(frags.column("bbox_max_xyz").to_pylist(), dtype=np.float64).reshape(-1, 3)
        obs_frame = np.asarray(obs.column("frame_index").to_pylist())
        obs_frag = np.asarray(obs.column("fragment_id").to_pylist())
        obs_stamp = np.asarray(obs.column("stamp_ns").to_pylist(), dtype=np.int64)
        obs_c = np.asarray(obs.column("centroid_xyz").to_pylist(), dtype=np.float64).reshape(-1, 3)

        # -- factor graph: static fragments as landmarks at their mean observation centroid --
        stride = max(1, oc.pose_stride)
        keep = np.arange(0, len(traj_frames), stride)
        pose_of_frame = {int(traj_frames[k]): n for n, k in enumerate(keep)}
        static_idx = [k for k in range(len(frag_ids)) if not dynamic[k]]
        lm_of = {k: n for n, k in enumerate(static_idx)}
        init = np.zeros((len(static_idx), 3))
        observations: list[Observation] = []
        for n, k in enumerate(static_idx):
            rows = np.flatnonzero((obs_frag == frag_ids[k]) & np.isfinite(obs_c).all(axis=1))
            init[n] = obs_c[rows].mean(axis=0) if rows.size else centroids[k]
            for r in rows:
                pose = pose_of_frame.get(int(obs_frame[r]))
                if pose is None:
                    continue
                T_cam_world = invert_T(traj_T[keep[pose]])
                p_cam = T_cam_world[:3, :3] @ obs_c[r] + T_cam_world[:3, 3]
                observations.append(Observation(pose, lm_of[k], p_cam))
        delta = np.zeros((len(frag_ids), 3))
        fg_info: dict[str, Any] = {"enabled": bool(oc.enabled)}
        poses_opt = traj_T[keep]
        if oc.enabled and len(keep):
            res = optimize(traj_T[keep], init, observations, oc.factor_graph)
            poses_opt = res.T_world_cam
            for n, k in enumerate(static_idx):
                delta[k] = res.landmarks_xyz[n] - init[n]
            fg_info.update(poses=int(len(keep)), landmarks=len(static_idx), factors=res.num_factors,
                           observations=len(observations), initial_error=res.initial_error,
                           final_error=res.final_error, iterations=res.iterations,
                           median_shift_m=float(np.median(np.linalg.norm(delta[static_idx], axis=1)))
                           if static_idx else 0.0)
        t_fg = time.perf_counter()

        # -- reconciliation --------------------------------------------------------------------
        d_frag = np.asarray(desc.column("fragment_id").to_pylist())
        d_text = desc.column("text").to_pylist()
        d_s = sec(desc.column("window_start_ns").to_pylist())
        d_e = sec(desc.column("window_end_ns").to_pylist())
        d_feat = desc.column("feature").to_pylist()
        # reconciliation compares class-free features (descriptions 1.2); older runs have only one
        d_match = desc.column("match_feature").to_pylist() if "match_feature" in desc.column_names else d_feat
        votes_by_fragment = ClassTally()
        detected_frames: set[int] = set()
        for votes_path, fmt, major in ((run / layout.MAP_CLASS_VOTES, mt.CLASS_VOTES_FORMAT, mt.MAJOR),
                                       (run / layout.DESCRIBE_CLASSES, ds.CLASS_FORMAT, ds.MAJOR)):
            if not votes_path.exists():  # runs made before classes existed have none
                continue
            votes = read_table(votes_path, fmt, major)
            frames_col = votes.column("frame_index").to_pylist()
            if votes_path.parent.name == "map":
                detected_frames.update(int(f) for f in frames_col)
            for fid, name, w, frame in zip(votes.column("fragment_id").to_pylist(),
                                           votes.column("class_name").to_pylist(), votes.column("weight").to_pylist(),
                                           frames_col, strict=True):
                votes_by_fragment.add(fid, name, w, frame)
        class_params = cfg.describe.classes
        class_weights = {fid: votes_by_fragment.weights(fid, class_params.min_frames)
                         for fid in votes_by_fragment.fragments()}
        largest = dict(zip((int(f) for f in frag_ids), np.max(bmax - bmin, axis=1), strict=True)) if len(frag_ids) else {}
        for fid, cw in class_weights.items():  # a fragment far larger than a class's objects is not one
            side = largest.get(fid)
            if side is not None:
                class_weights[fid] = plausible_classes(cw, float(side))
        box_pairs = _box_pairs(run, frag_ids, obs_frame, obs_frag, detected_frames, oc.box_group_min_frames,
                               oc.box_group_min_share)
        records = []
        for k, fid in enumerate(frag_ids):
            rows = np.flatnonzero(d_frag == fid)
            feature = _mean_feature([d_feat[r] for r in rows])
            match_feature = _mean_feature([d_feat[r] if d_match[r] is None else d_match[r] for r in rows])
            orow = np.flatnonzero(obs_frag == fid)
            t_obs = sec(obs_stamp[orow])
            t_seen = np.union1d(t_obs, sec(sighted_ns[k] or []))  # observed, or sighted (mapping.sightings)
            traj_rows = []
            moving = moving_class_trajectory(class_weights.get(int(fid), {}), class_params, t_obs, obs_c[orow])
            if moving is not None and not dynamic[k]:  # a person moves: dynamic, its observed centroids
                dynamic[k] = True
                traj_rows = moving
            elif dynamic[k]:
                ts = frags.column("trajectory_stamp_ns")[k].as_py() or []
                xyz = np.asarray(frags.column("trajectory_xyz")[k].as_py() or [], dtype=np.float64).reshape(-1, 3)
                traj_rows = [(float(t), *map(float, p)) for t, p in zip(sec(ts), xyz, strict=True)]
            records.append(FragmentRecord(
                fragment_id=int(fid), centroid_xyz=centroids[k] + delta[k], bbox_min_xyz=bmin[k] + delta[k],
                bbox_max_xyz=bmax[k] + delta[k], frames=np.unique(obs_frame[orow]), feature=feature,
                match_feature=match_feature,
                descriptions=[(d_text[r], float(d_s[r]), float(d_e[r])) for r in rows],
                timeline=intervals_from_stamps(t_seen, oc.timeline_gap_s),
                first_seen_s=float(t_seen.min()) if t_seen.size else 0.0,
                last_seen_s=float(t_seen.max()) if t_seen.size else 0.0,
                num_observations=int(orow.size), dynamic=bool(dynamic[k]), trajectory=traj_rows,
                points_xyz=ds.fragment_points(frags, k),
                points_rgb=np.frombuffer(frags.column("points_rgb_u8")[k].as_py(), dtype=np.uint8).reshape(-1, 3),
                class_weights=class_weights.get(int(fid), {}),
                absent_since_s=None if absent_ns[k] is None else float(sec(absent_ns[k]))))
        places_extra = read_header(run / layout.MAP_PLACES).extra
        up = places_extra.get("up_world")
        floor_h = places_extra.get("floor_height_m")
        merged = reconcile(records, oc.reconcile, None if up is None else np.asarray(up, dtype=np.float64),
                           None if floor_h is None else float(floor_h), class_params, box_pairs)
        gt_ids = {int(f): int(g) for f, g in zip(frag_ids, frags.column("gt_id").to_pylist(), strict=True)}
        t_rec = time.perf_counter()
        objects = [{
            "id": n,
            "fragment_ids": o.fragment_ids,
            "position_xyz": o.centroid_xyz.tolist(),
            "bbox_min_xyz": o.bbox_min_xyz.tolist(),
            "bbox_max_xyz": o.bbox_max_xyz.tolist(),
            "description": name_the_class(o.description, o.class_name),
            "class_name": o.class_name,
            "class_score": round(o.class_score, 4),
            "class_votes": {k: round(v, 4) for k, v in sorted(o.class_weights.items())},
            "history": [{"description": t, "start_s": s, "end_s": e} for t, s, e in o.history],
            "observation_timeline": [[s, e] for s, e in o.timeline],
            "first_seen_s": o.first_seen_s,
            "last_seen_s": o.last_seen_s,
            "absent_since_s": o.absent_since_s,
            "num_observations": o.num_observations,
            "dynamic": o.dynamic,
            "depthless": all(depthless.get(int(f), False) for f in o.fragment_ids),
            "trajectory": [list(r) for r in o.trajectory],
            "feature": None if o.feature is None else np.asarray(o.feature).tolist(),
            "gt_ids": sorted({gt_ids[f] for f in o.fragment_ids if gt_ids.get(f, -1) >= 0}),
        } for n, o in enumerate(merged)]
        t_s = sec(traj_stamps[keep])
        out = {"format": FORMAT, "schema_version": SCHEMA_VERSION, "time_origin_ns": origin_ns,
               "feature_models": feature_models, "objects": objects,
               "agent": [{"t_s": float(t), "T_world_cam": T.ravel().tolist()} for t, T in zip(t_s, poses_opt,
                                                                                            strict=True)]}
        write_json_atomic(run / layout.OPTIMIZE_OBJECTS, out)
        summary = {"fragments": int(len(frag_ids)), "objects": len(objects),
                   "merged_fragments": int(len(frag_ids) - len(objects)),
                   "dynamic_objects": sum(o["dynamic"] for o in objects),
                   "objects_with_class": sum(o["class_name"] is not None for o in objects),
                   "box_group_pairs": len(box_pairs), "factor_graph": fg_info,
                   "timings_s": {"factor_graph": round(t_fg - t0, 3), "reconcile": round(t_rec - t_fg, 3)}}
        write_json_atomic(run / layout.OPTIMIZE_SUMMARY, summary)
        return summary

    return run.run_stage("optimize", fingerprint, [layout.OPTIMIZE_OBJECTS, layout.OPTIMIZE_SUMMARY], body,
                         force=force)
