"""Wiring of the describe stage: map/ artifacts → DescribeStep per window → describe/ artifacts."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from daaam_cli.artifacts import frames as frames_artifact
from daaam_cli.artifacts import layout
from daaam_cli.artifacts import map_tables as mt
from daaam_cli.artifacts.atomic import write_json_atomic
from daaam_cli.artifacts.parquet_io import TableHeader, read_header, read_table, write_table
from daaam_cli.artifacts.run_dir import RunDir, StageOutcome, fingerprint_of
from daaam_cli.core.config_fields import config_hash
from daaam_cli.describe.text_batches import TextBatches

SEL_FORMAT, DESC_FORMAT, PLACE_DESC_FORMAT, CLASS_FORMAT = (
    "daaam.describe.selections", "daaam.describe.descriptions", "daaam.describe.place_descriptions",
    "daaam.describe.class_votes")
SCHEMA_VERSION = "1.2"  # 1.1: descriptions.class_name, class_votes.parquet; 1.2: match_feature
MAJOR = 1
OUTPUTS = [layout.DESCRIBE_SELECTIONS, layout.DESCRIBE_DESCRIPTIONS, layout.DESCRIBE_PLACES, layout.DESCRIBE_CLASSES,
           layout.DESCRIBE_SUMMARY]


def _col(table: Any, name: str) -> np.ndarray:
    return np.asarray(table.column(name).to_pylist())


def load_map(run: RunDir) -> dict[str, Any]:
    obs = read_table(run / layout.MAP_OBSERVATIONS, mt.OBS_FORMAT, mt.MAJOR)
    frags = read_table(run / layout.MAP_FRAGMENTS, mt.FRAG_FORMAT, mt.MAJOR)
    places = read_table(run / layout.MAP_PLACES, mt.PLACES_FORMAT, mt.MAJOR)
    traj = read_table(run / layout.MAP_TRAJECTORY, mt.TRAJ_FORMAT, mt.MAJOR)
    return {"obs": obs, "frags": frags, "places": places, "traj": traj,
            "places_extra": read_header(run / layout.MAP_PLACES).extra}


def fragment_points(frags: Any, k: int) -> np.ndarray:
    blob = frags.column("points_xyz_f32")[k].as_py()
    return np.frombuffer(blob, dtype=np.float32).reshape(-1, 3)


def fragment_geometries(frags: Any, up: np.ndarray, floor_h: float | None) -> dict[int, Any]:
    """Gravity-aligned geometry of every fragment of the map's fragments table."""
    from daaam_cli.describe.context import align_to_up, fragment_geometry

    R = align_to_up(up)
    frag_ids = _col(frags, "fragment_id")
    centroids = np.asarray(frags.column("centroid_xyz").to_pylist(), dtype=np.float64).reshape(-1, 3)
    if floor_h is None:  # no floor seen: measure heights from the lowest fragment point
        lows = [float((fragment_points(frags, k) @ up).min()) for k in range(len(frag_ids))
                if frags.column("num_points")[k].as_py()]
        floor_h = min(lows) if lows else 0.0
    return {int(fid): fragment_geometry(fragment_points(frags, k), centroids[k], R, float(floor_h))
            for k, fid in enumerate(frag_ids)}


def _embed_descriptions(cfg: Any, descriptions: list[Any], seen: list[str], match: list[str], reader: Any,
                        get_mask_of: Any, batches: TextBatches) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """(features, class-free features, feature record) of the descriptions: each distinct text is
    embedded once (by ``batches``, most of them while the windows were described), the one search
    compares (``seen``, with the class) and the one reconciliation compares (``match``, without),
    with the image embedder's part when there is one."""
    from daaam_cli.models.embedder import feature_record, fragment_feature, make_image_embedder

    image_emb = make_image_embedder(cfg.describe.embedder)
    batches.add(seen)
    batches.add(match)
    text_vecs, match_vecs = batches.vectors(seen), batches.vectors(match)
    if int(image_emb.dim) and descriptions:
        image_vecs = image_emb.embed([(reader.get(d.frame_index).rgb, get_mask_of(d)) for d in descriptions])
        feats = fragment_feature(text_vecs, image_vecs)
        match_feats = fragment_feature(match_vecs, image_vecs)
    else:
        feats = fragment_feature(text_vecs) if descriptions else text_vecs
        match_feats = fragment_feature(match_vecs) if descriptions else match_vecs
    return feats, match_feats, feature_record(batches.embedder(), image_emb).to_dict()


def describe_and_write(run: RunDir, cfg: Any, section_hash: str, step: Any, descriptions: list[Any],
                       get_mask_of: Any, t0: float, m: dict[str, Any] | None = None,
                       text_embedder: Any = None, batches: TextBatches | None = None) -> dict[str, Any]:
    """Place descriptions, embeddings and every describe/ artifact, from finished window
    descriptions (shared by the batch stage and the realtime runner).

    ``get_mask_of(description) -> (H, W) bool`` gives the mask a description was made from;
    ``m``: the map's tables as :func:`load_map` reads them (read here when not given);
    ``text_embedder``: a callable giving the text embedder (default: loaded here, see
    :func:`daaam_cli.models.embedder_process.text_embedder_ahead`); ``batches``: the
    :class:`TextBatches` that embedded texts while the windows were described (default: one made
    here with ``text_embedder``, working in this thread). The places are described in a second
    thread while the descriptions are embedded.
    """
    import pyarrow as pa

    from daaam_cli.core.classes import embedding_text
    from daaam_cli.core.workers import background_executor
    from daaam_cli.describe.places import describe_places
    from daaam_cli.models.registry import make_describer

    t_desc = time.perf_counter()
    m = load_map(run) if m is None else m
    reader = frames_artifact.FrameReader(run / layout.FRAMES)
    intrinsics = reader.intrinsics()
    size_wh = (intrinsics.width, intrinsics.height)
    up = np.asarray(m["places_extra"].get("up_world") or [0, 0, 1], dtype=np.float64)
    traj_frames = _col(m["traj"], "frame_index")
    traj_T = np.asarray(m["traj"].column("T_world_cam").to_pylist(), dtype=np.float64).reshape(-1, 4, 4)
    place_ids = _col(m["places"], "place_id").astype(int).tolist()
    floor_xyz = np.asarray(m["places"].column("floor_xyz").to_pylist(), dtype=np.float64).reshape(-1, 3)
    place_size = np.asarray(m["places"].column("size_m").to_pylist(), dtype=np.float64).reshape(-1, 2)
    place_s = [0.0]

    def places() -> list[Any]:  # its own frame reader: the image embedder may read frames meanwhile
        t = time.perf_counter()
        found = describe_places(place_ids, floor_xyz, place_size, traj_frames, traj_T, intrinsics.K, size_wh,
                                frames_artifact.FrameReader(run / layout.FRAMES).get,
                                make_describer(cfg.describe.describer), up, cfg.describe.place_views,
                                cfg.describe.place_patch_radius_m, cfg.describe.place_max_depth_m,
                                cfg.describe.describer.max_batch)
        place_s[0] = time.perf_counter() - t
        return found

    texts = [d.text for d in descriptions]
    seen = [embedding_text(d.text, d.class_name) for d in descriptions]  # what search compares
    match = [d.match_text or d.text for d in descriptions]  # what reconciliation compares: no class
    if batches is None:
        from daaam_cli.core.workers import InlineExecutor
        from daaam_cli.models.embedder import make_text_embedder

        batches = TextBatches(text_embedder or (lambda: make_text_embedder(cfg.describe.embedder)), InlineExecutor())
    with background_executor("daaam-describe-places") as pool:
        placing = pool.submit(places)
        feats, match_feats, record = _embed_descriptions(cfg, descriptions, seen, match, reader, get_mask_of, batches)
        place_desc = placing.result()
    place_texts = [p.text for p in place_desc]
    place_feats = batches.vectors(place_texts)
    text_emb = batches.embedder()
    embed_s, n_embedded = batches.embed_s, batches.distinct
    embedding = {"texts": len(seen) + len(match) + len(place_texts), "distinct_texts": n_embedded,
                 "groups": batches.groups, "ms_per_text": round(1e3 * embed_s / n_embedded, 3) if n_embedded else 0.0,
                 "waited_for_model_s": round(batches.waited_for_model_s, 3)}
    if callable(getattr(text_emb, "peak_rss_mb", None)):  # it runs in a child process: its memory
        embedding["process_peak_rss_mb"] = text_emb.peak_rss_mb()

    def header(fmt: str) -> TableHeader:
        return TableHeader(fmt, SCHEMA_VERSION, config_hash=section_hash,
                           extra={"feature_models": record, "describer": step.describer.name})

    write_table(run / layout.DESCRIBE_SELECTIONS, pa.table({
        "window_index": pa.array([s.window_index for s in step.selections], pa.int32()),
        "frame_index": pa.array([s.frame_index for s in step.selections], pa.int32()),
        "fragment_id": pa.array([s.fragment_id for s in step.selections], pa.int32()),
        "quality": pa.array([s.quality for s in step.selections], pa.float64()),
    }), header(SEL_FORMAT))
    write_table(run / layout.DESCRIBE_DESCRIPTIONS, pa.table({
        "fragment_id": pa.array([d.fragment_id for d in descriptions], pa.int32()),
        "window_index": pa.array([d.window_index for d in descriptions], pa.int32()),
        "window_start_ns": pa.array([d.window_start_ns for d in descriptions], pa.int64()),
        "window_end_ns": pa.array([d.window_end_ns for d in descriptions], pa.int64()),
        "frame_index": pa.array([d.frame_index for d in descriptions], pa.int32()),
        "quality": pa.array([d.quality for d in descriptions], pa.float64()),
        "text": pa.array(texts, pa.string()),
        "class_name": pa.array([d.class_name for d in descriptions], pa.string()),
        "backend": pa.array([step.describer.name] * len(descriptions), pa.string()),
        "feature": pa.array([np.asarray(f, np.float32).tolist() for f in feats], pa.list_(pa.float32())),
        "match_feature": pa.array([None if m == t else np.asarray(f, np.float32).tolist()
                                   for f, m, t in zip(match_feats, match, seen, strict=True)],
                                  pa.list_(pa.float32())),
    }), header(DESC_FORMAT))
    votes = step.class_votes
    write_table(run / layout.DESCRIBE_CLASSES, pa.table({
        "fragment_id": pa.array([v.fragment_id for v in votes], pa.int32()),
        "frame_index": pa.array([v.frame_index for v in votes], pa.int32()),
        "class_id": pa.array([v.class_id for v in votes], pa.int32()),
        "class_name": pa.array([v.class_name for v in votes], pa.string()),
        "weight": pa.array([v.weight for v in votes], pa.float64()),
        "score": pa.array([v.score for v in votes], pa.float64()),
        "overlap": pa.array([v.overlap for v in votes], pa.float64()),
    }), TableHeader(CLASS_FORMAT, SCHEMA_VERSION, config_hash=section_hash,
                    extra={"detector": step.detector_status,
                           "classes": list(step.detector.classes) if step.detector is not None else []}))
    write_table(run / layout.DESCRIBE_PLACES, pa.table({
        "place_id": pa.array([p.place_id for p in place_desc], pa.int32()),
        "text": pa.array(place_texts, pa.string()),
        "votes": pa.array([p.votes for p in place_desc], pa.int32()),
        "views": pa.array([p.views for p in place_desc], pa.list_(pa.int32())),
        "feature": pa.array([np.asarray(f, np.float32).tolist() for f in place_feats], pa.list_(pa.float32())),
    }), header(PLACE_DESC_FORMAT))
    described = {d.fragment_id for d in descriptions}
    obs_frame = _col(m["obs"], "frame_index")
    summary = {
        "windows": len(step.windows),
        "fragments": int(m["frags"].num_rows),
        "fragments_described": len(described),
        "descriptions": len(descriptions),
        "selected_frames": int(sum(w.selected for w in step.windows)),
        "frames_with_observations": int(len(np.unique(obs_frame))),
        "places_described": sum(p.votes > 0 for p in place_desc),
        "places": len(place_desc),
        "describer": step.describer.name,
        "describer_batches": step.queue.stats.batch_sizes,
        "detector": step.detector_status,
        "detected_frames": step.detected_frames,
        "class_votes": len(step.class_votes),
        "fragments_with_class": len({d.fragment_id for d in descriptions if d.class_name}),
        "feature_models": record,
        "embedding": embedding,
        "selection": {
            "median_time_ms": round(1e3 * float(np.median([w.time_s for w in step.windows])), 2)
            if step.windows else 0.0,
            "max_gap": float(max((w.gap for w in step.windows), default=0.0)),
            "statuses": sorted({w.status for w in step.windows}),
        },
        "timings_s": {"select_and_describe": round(t_desc - t0, 3), "detect": round(step.detect_s, 3),
                      "places": round(place_s[0], 3), "embed": round(embed_s, 3),
                      "places_and_embed": round(time.perf_counter() - t_desc, 3)},
        "window_stats": [vars(w) for w in step.windows],
    }
    write_json_atomic(run / layout.DESCRIBE_SUMMARY, summary)
    return {k: v for k, v in summary.items() if k != "window_stats"}


def describe_fingerprint(cfg: Any, map_fingerprint: str | None) -> str:
    return fingerprint_of("describe", config_hash(cfg.describe), map_fingerprint)


def run_describe(run_path: Path, cfg: Any, force: bool = False) -> StageOutcome:
    from daaam_cli.core.workers import set_workers
    from daaam_cli.describe.pipeline import DescribeStep
    from daaam_cli.describe.windows import build_window, window_bounds

    set_workers(cfg.runtime.workers)
    run = RunDir(run_path)
    map_record = run.require_stage("map")
    section_hash = config_hash(cfg.describe)
    fingerprint = describe_fingerprint(cfg, map_record.get("fingerprint"))

    def body() -> dict[str, Any]:
        from daaam_cli.core.workers import background_executor

        embedding = background_executor("daaam-describe-embed")
        try:
            return described(embedding)
        finally:  # groups not started yet are dropped when describing failed
            embedding.shutdown(wait=True, cancel_futures=True)

    def described(embedding: Any) -> dict[str, Any]:
        from daaam_cli.models.embedder_process import text_embedder_ahead

        t0 = time.perf_counter()
        text_embedder, _ = text_embedder_ahead(cfg.describe.embedder)  # loads while the windows are described
        batches = TextBatches(text_embedder, embedding)  # embeds each window's texts as it is described
        m = load_map(run)
        obs, frags = m["obs"], m["frags"]
        reader = frames_artifact.FrameReader(run / layout.FRAMES)
        intrinsics = reader.intrinsics()
        size_wh = (intrinsics.width, intrinsics.height)
        up = np.asarray(m["places_extra"].get("up_world") or [0, 0, 1], dtype=np.float64)
        obs_frame = _col(obs, "frame_index")
        obs_frag = _col(obs, "fragment_id")
        obs_box = np.asarray(obs.column("box_xyxy").to_pylist(), dtype=np.float64).reshape(-1, 4)
        obs_area = _col(obs, "area_px")
        mask_box = obs.column("mask_box")
        mask_png = obs.column("mask_png")

        def get_mask(row: int) -> np.ndarray:
            return mt.decode_mask(mask_box[row].as_py(), mask_png[row].as_py(), size_wh[1], size_wh[0])

        traj_frames = _col(m["traj"], "frame_index")
        traj_stamps = _col(m["traj"], "stamp_ns")
        prior: list[tuple[int, int, float, int]] = []
        if (run / layout.MAP_CLASS_VOTES).exists():  # the map's detector voted already
            mv = read_table(run / layout.MAP_CLASS_VOTES, mt.CLASS_VOTES_FORMAT, mt.MAJOR)
            prior = list(zip(mv.column("fragment_id").to_pylist(), mv.column("class_id").to_pylist(),
                             mv.column("weight").to_pylist(), mv.column("frame_index").to_pylist(), strict=True))
        step = DescribeStep(cfg.describe, reader.get, get_mask, {}, prior_votes=prior, on_texts=batches.add)
        num_frames = int(traj_frames.max()) + 1 if len(traj_frames) else 0

        def windows() -> Iterator[tuple[Any, int, int]]:
            for w, (start, stop) in enumerate(window_bounds(num_frames, cfg.describe.window_frames)):
                problem = build_window(w, start, stop, obs_frame, obs_frag, obs_box, obs_area, size_wh,
                                       cfg.describe.alpha, cfg.describe.min_area_px, cfg.describe.min_obs_in_window)
                if problem.visible.size:
                    in_win = (traj_frames >= start) & (traj_frames < stop)
                    yield problem, int(traj_stamps[in_win].min()), int(traj_stamps[in_win].max())

        # the next windows' frames load and are detected while one is described; the fragments'
        # geometry is made while the first ones load
        step.windows_overlapped(windows(), geometry=lambda: fragment_geometries(
            frags, up, m["places_extra"].get("floor_height_m")))
        descriptions = step.finish()

        def mask_of(d: Any) -> np.ndarray:
            return get_mask(int(np.flatnonzero((obs_frame == d.frame_index) & (obs_frag == d.fragment_id))[0]))

        return describe_and_write(run, cfg, section_hash, step, descriptions, mask_of, t0, m, batches=batches)

    return run.run_stage("describe", fingerprint, OUTPUTS, body, force=force)
