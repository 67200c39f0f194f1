"""Map quality against the simulator's ground truth: object recall / precision, centroid error, ID switches.

For each seed (default 1, 2, 3) of the ``small`` sim preset this script simulates a recording,
ingests it once and maps it twice, with the default (geometric) segmenter and with the
ground-truth oracle (``--segmenter oracle``), then compares ``map/fragments.parquet`` with
``ground_truth.json``:

- **match**: a fragment matches a ground-truth object when (a) its centroid lies within
  ``--radius`` (0.5 m) of one of the object's placements (the walking person: of a point of its
  trajectory) and (b) it overlaps the object's visible pixels. (b) uses the fragment's
  ``gt_id`` (majority of its observation rows) when the segmenter provides one (the oracle);
  otherwise the fragment's observation masks are compared with the instance images of
  ``frames.parquet``, and the fragment overlaps the object holding the largest share of its
  mask pixels when that share is at least ``--min-overlap`` (0.3).
- **recall**: matched ground-truth objects / ground-truth objects, for four sets: all objects
  seen at all (``visible_frames`` ≥ 1, "R seen"), objects seen for ≥ 1 s in total
  (``visible_frames / rate_hz``, "R ≥1s"), objects seen for ≥ 1 s without a break (their
  longest ``visible_intervals_s`` entry, "R ≥1s c"; short glimpses that add up to 1 s can stay
  below ``min_obs_per_track``), and objects larger than 15 cm (largest side of ``size_xyz``)
  seen for ≥ 1 s in total ("R >15cm").
- **precision**: matched fragments / fragments.
- **median centroid error**: over matched fragments, the distance from the fragment centroid
  to the nearest placement of its object (a ground-truth position is the centre of the
  object's full bounding box; a fragment's is the centre of the box of the surface it saw).
- **ID switches**: ground-truth objects matched by more than one fragment (and the surplus
  fragments), and the surplus tracks: Σ over objects of (tracks whose observations are mostly
  that object − 1), all tracks counted, including those too short to become fragments.

Targets (issue 4): the oracle's recall on objects seen ≥ 1 s ≥ 0.95; the default segmenter's
recall on objects larger than 15 cm (seen ≥ 1 s) ≥ 0.7. Prints a table per seed and the mean
and writes everything as JSON to ``--out``. Usage:
``python benchmarks/eval_map_quality.py --out map_quality.json [--seeds 1,2,3] [--keep DIR]``;
about 2–3 minutes.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import contextlib  # noqa: E402
import io  # noqa: E402
import json  # noqa: E402
import shutil  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from collections import Counter, defaultdict  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

SEGMENTERS = ("geometric", "oracle")
LARGE_M = 0.15
SEEN_S = 1.0
TARGETS = {"oracle": ("recall_seen_1s", 0.95), "geometric": ("recall_large_seen_1s", 0.7)}


def cli(*args: object) -> None:
    from daaam_cli.cli.main import main

    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in args])
    if rc != 0:
        raise SystemExit(f"daaam {' '.join(map(str, args))} failed: {err.getvalue().strip()}")


def gt_positions(obj: dict) -> np.ndarray:
    """(K, 3) positions an object occupied: its placements, or the person's trajectory."""
    pts = [p["position_xyz"] for p in obj.get("placements") or []]
    pts += [row[1:4] for row in obj.get("trajectory") or []]
    return np.asarray(pts, dtype=np.float64).reshape(-1, 3)


def pixel_overlaps(run: Path) -> tuple[dict[int, Counter], dict[int, Counter]]:
    """Per fragment and per track: instance id → mask pixels over all its observations."""
    from daaam_cli.artifacts import layout
    from daaam_cli.artifacts import map_tables as mt
    from daaam_cli.artifacts.frames import iter_frames
    from daaam_cli.artifacts.parquet_io import read_table

    obs = read_table(run / layout.MAP_OBSERVATIONS, mt.OBS_FORMAT, mt.MAJOR,
                     columns=["frame_index", "track_id", "fragment_id", "mask_box", "mask_png"]).to_pydict()
    by_frame: dict[int, list[int]] = defaultdict(list)
    for row, f in enumerate(obs["frame_index"]):
        by_frame[int(f)].append(row)
    frag_px: dict[int, Counter] = defaultdict(Counter)
    track_px: dict[int, Counter] = defaultdict(Counter)
    for frame in iter_frames(run / layout.FRAMES):
        rows = by_frame.get(frame.index)
        if not rows:
            continue
        inst = frame.extras.get("instance_ids")
        if inst is None:
            raise SystemExit(f"'{run / layout.FRAMES}' has no instance images: not a daaam sim recording?")
        h, w = inst.shape
        for row in rows:
            mask = mt.decode_mask(obs["mask_box"][row], obs["mask_png"][row], h, w)
            ids, counts = np.unique(inst[mask], return_counts=True)
            px = Counter({int(i): int(c) for i, c in zip(ids, counts, strict=True)})
            track_px[int(obs["track_id"][row])].update(px)
            if obs["fragment_id"][row] >= 0:
                frag_px[int(obs["fragment_id"][row])].update(px)
    return frag_px, track_px


def evaluate(run: Path, gt: dict, radius_m: float, min_overlap: float) -> dict:
    from daaam_cli.artifacts import layout
    from daaam_cli.artifacts import map_tables as mt
    from daaam_cli.artifacts.parquet_io import read_table

    frags = read_table(run / layout.MAP_FRAGMENTS, mt.FRAG_FORMAT, mt.MAJOR,
                       columns=["fragment_id", "track_id", "centroid_xyz", "gt_id"]).to_pydict()
    obs = read_table(run / layout.MAP_OBSERVATIONS, mt.OBS_FORMAT, mt.MAJOR,
                     columns=["track_id", "gt_id"]).to_pydict()
    objects = {int(o["id"]): o for o in gt["objects"]}
    positions = {oid: gt_positions(o) for oid, o in objects.items()}
    has_gt_ids = any(g >= 0 for g in obs["gt_id"])
    if has_gt_ids:  # the oracle: the fragment's (and track's) majority gt_id
        method = "gt_id"
        frag_owner = {int(f): (int(g), 1.0) for f, g in zip(frags["fragment_id"], frags["gt_id"], strict=True)}
        track_votes: dict[int, Counter] = defaultdict(Counter)
        for t, g in zip(obs["track_id"], obs["gt_id"], strict=True):
            if g >= 0:
                track_votes[int(t)][int(g)] += 1
        track_owner = {t: c.most_common(1)[0][0] for t, c in track_votes.items()}
    else:
        method = "mask pixels vs instance images"
        frag_px, track_px = pixel_overlaps(run)
        frag_owner = {}
        for f in frags["fragment_id"]:
            px = frag_px.get(int(f), Counter())
            total = sum(px.values())
            objs = [(c, i) for i, c in px.items() if i > 0]
            best_c, best_i = max(objs) if objs else (0, -1)
            frag_owner[int(f)] = (best_i, best_c / total if total else 0.0)
        track_owner = {}
        for t, px in track_px.items():
            total = sum(px.values())
            objs = [(c, i) for i, c in px.items() if i > 0]
            if objs and max(objs)[0] / total >= min_overlap:
                track_owner[t] = max(objs)[1]

    matched: dict[int, list[int]] = defaultdict(list)  # gt id → fragments
    errors = []
    unmatched = Counter()
    for f, c in zip(frags["fragment_id"], frags["centroid_xyz"], strict=True):
        oid, share = frag_owner[int(f)]
        if oid not in objects or share < min_overlap:
            unmatched["no object pixels" if oid not in objects else "low overlap"] += 1
            continue
        pos = positions[oid]
        d = float(np.min(np.linalg.norm(pos - np.asarray(c), axis=1))) if len(pos) else np.inf
        if d > radius_m:
            unmatched["centroid too far"] += 1
            continue
        matched[oid].append(int(f))
        errors.append(d)

    rate = float(gt["rate_hz"])

    def recall(ids: list[int]) -> float | None:
        return round(sum(i in matched for i in ids) / len(ids), 3) if ids else None

    seen = [i for i, o in objects.items() if o["visible_frames"] >= 1]
    seen_1s = [i for i in seen if objects[i]["visible_frames"] / rate >= SEEN_S]
    large_1s = [i for i in seen_1s if max(objects[i]["size_xyz"]) > LARGE_M]
    # seen ≥ 1 s without a break: what a tracker that needs min_obs_per_track consecutive-ish
    # observations can turn into a fragment (several short glimpses may add up to 1 s above)
    cont_1s = [i for i in seen if max((e - s + 1.0 / rate for s, e in objects[i]["visible_intervals_s"]),
                                      default=0.0) >= SEEN_S - 1e-9]
    tracks_per_obj = Counter(track_owner.values())
    n_frag = len(frags["fragment_id"])
    return {
        "overlap_method": method,
        "gt_objects": len(objects), "gt_seen": len(seen), "gt_seen_1s": len(seen_1s), "gt_large_seen_1s": len(large_1s),
        "fragments": n_frag,
        "matched_fragments": sum(len(v) for v in matched.values()),
        "unmatched_fragments": dict(unmatched),
        "gt_seen_1s_continuous": len(cont_1s),
        "recall_seen": recall(seen), "recall_seen_1s": recall(seen_1s), "recall_large_seen_1s": recall(large_1s),
        "recall_seen_1s_continuous": recall(cont_1s),
        "precision": round(sum(len(v) for v in matched.values()) / n_frag, 3) if n_frag else None,
        "median_centroid_error_m": round(float(np.median(errors)), 3) if errors else None,
        "id_switch_objects": sum(len(v) > 1 for v in matched.values()),
        "id_switch_surplus_fragments": sum(len(v) - 1 for v in matched.values() if len(v) > 1),
        "surplus_tracks": sum(n - 1 for n in tracks_per_obj.values()),
        "missed_seen_1s": sorted(f"{i}:{objects[i]['class']}" for i in seen_1s if i not in matched),
    }


COLUMNS = [("fragments", "frags", "{:.4g}"), ("recall_seen", "R seen", "{:.3f}"),
           ("recall_seen_1s", "R ≥1s", "{:.3f}"), ("recall_seen_1s_continuous", "R ≥1s c", "{:.3f}"),
           ("recall_large_seen_1s", "R >15cm", "{:.3f}"), ("precision", "P", "{:.3f}"),
           ("median_centroid_error_m", "med err m", "{:.3f}"), ("id_switch_objects", "ID sw obj", "{:.4g}"),
           ("id_switch_surplus_fragments", "+frags", "{:.4g}"), ("surplus_tracks", "+tracks", "{:.4g}")]


def fmt(v: object, spec: str) -> str:
    return "-" if v is None else spec.format(v)


def print_table(title: str, rows: list[tuple[str, dict]]) -> None:
    print(f"\n{title}")
    head = f"  {'segmenter':<10}" + "".join(f"{label:>10}" for _, label, _ in COLUMNS)
    print(head)
    print("  " + "-" * (len(head) - 2))
    for name, m in rows:
        print(f"  {name:<10}" + "".join(f"{fmt(m.get(key), spec):>10}" for key, _, spec in COLUMNS))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, required=True, help="Where to write the metrics JSON.")
    parser.add_argument("--seeds", default="1,2,3", help="Sim seeds, comma-separated.")
    parser.add_argument("--preset", default="small", help="Sim preset.")
    parser.add_argument("--radius", type=float, default=0.5, help="Largest centroid-to-object distance, metres.")
    parser.add_argument("--min-overlap", type=float, default=0.3,
                        help="Smallest share of a fragment's mask pixels on its object (geometric segmenter).")
    parser.add_argument("--keep", type=Path, default=None, help="Keep the recordings and runs in this folder.")
    args = parser.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]

    doc: dict = {"preset": args.preset, "radius_m": args.radius, "min_overlap": args.min_overlap,
                 "large_m": LARGE_M, "seen_s": SEEN_S, "targets": {k: {"metric": m, "min": v} for k, (m, v)
                                                                   in TARGETS.items()}, "seeds": {}}
    with tempfile.TemporaryDirectory(prefix="daaam-eval-map-") as tmp:
        base = args.keep or Path(tmp)
        base.mkdir(parents=True, exist_ok=True)
        for seed in seeds:
            t0 = time.perf_counter()
            sim = base / f"sim_{seed}"
            cli("sim", "--out", sim, "--seed", seed, "--preset", args.preset)
            gt = json.loads((sim / "ground_truth.json").read_text())
            runs = {name: base / f"run_{seed}_{name}" for name in SEGMENTERS}
            for run in runs.values():
                shutil.rmtree(run, ignore_errors=True)
            cli("ingest", sim / "recording.mcap", "--out", runs["geometric"])
            shutil.copytree(runs["geometric"], runs["oracle"])
            result = {}
            for name, run in runs.items():
                t1 = time.perf_counter()
                cli("map", run, "--segmenter", name)
                result[name] = evaluate(run, gt, args.radius, args.min_overlap)
                result[name]["map_s"] = round(time.perf_counter() - t1, 1)
            doc["seeds"][str(seed)] = result
            o = result["oracle"]
            print_table(f"seed {seed}: {gt['num_frames']} frames, {len(gt['objects'])} GT objects ({o['gt_seen']} seen, "
                        f"{o['gt_seen_1s']} ≥ 1 s ({o['gt_seen_1s_continuous']} without a break), "
                        f"{o['gt_large_seen_1s']} of them > 15 cm); {time.perf_counter() - t0:.0f} s",
                        [(n, result[n]) for n in SEGMENTERS])
            for n in SEGMENTERS:
                if result[n]["missed_seen_1s"]:
                    print(f"  {n} missed (seen ≥ 1 s): {', '.join(result[n]['missed_seen_1s'])}")
                print(f"  {n} unmatched fragments: {result[n]['unmatched_fragments'] or 'none'}")
    mean = {}
    for n in SEGMENTERS:
        per_seed = [doc["seeds"][str(s)][n] for s in seeds]
        mean[n] = {key: (round(float(np.mean([m[key] for m in per_seed if m[key] is not None])), 3)
                         if any(m[key] is not None for m in per_seed) else None)
                   for key, _, _ in COLUMNS}
    doc["mean"] = mean
    print_table(f"mean over seeds {', '.join(map(str, seeds))}", [(n, mean[n]) for n in SEGMENTERS])
    verdicts = {}
    for n, (metric, target) in TARGETS.items():
        value = mean[n][metric]
        ok = value is not None and value >= target
        verdicts[n] = {"metric": metric, "mean": value, "target": target, "met": ok}
        print(f"  target {n}: mean {metric} = {fmt(value, '{:.3f}')} (target ≥ {target}): "
              f"{'met' if ok else 'NOT met'}")
    cont = mean["oracle"]["recall_seen_1s_continuous"]
    print(f"  (oracle, objects seen ≥ 1 s without a break: mean recall {fmt(cont, '{:.3f}')})")
    doc["verdicts"] = verdicts
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=2) + "\n")
    print(f"\nwritten to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
