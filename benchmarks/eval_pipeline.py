"""The whole pipeline against the simulator's ground truth, over several seeds.

For each seed: `daaam sim` (preset small by default) → `daaam run` → `daaam eval memory`;
prints one row per seed and the mean: object recall / precision after reconciliation,
position error, first/last-seen error, colour named, counting, retrieval top-1/5/10,
region purity against the rooms, and whether the moved object's positions are remembered.

    .venv/bin/python benchmarks/eval_pipeline.py --seeds 1,2,3 [--segmenter oracle] --out metrics.json
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault("HF_HUB_OFFLINE", "1")

from daaam_cli.cli.main import main as daaam  # noqa: E402

COLUMNS = [("recall", "recall", True), ("precision", "precision", True), ("pos err m", "position_error_median_m", False),
           ("first s", "first_seen_error_median_s", False), ("last s", "last_seen_error_median_s", False),
           ("colour", "colour_accuracy", True), ("count", "counting_accuracy", True),
           ("top1", "retrieval_top1", True), ("top5", "retrieval_top5", True), ("top10", "retrieval_top10", True),
           ("size m", "size_error_median_m", False), ("w/ class", "objects_with_class_share", True),
           ("class ok", "class_accuracy", True)]


def run_seed(seed: int, preset: str, segmenter: str, work: Path, sets: list[str] | None = None) -> dict:
    sim, run = work / f"sim{seed}", work / f"run{seed}"
    t0 = time.perf_counter()
    for args in (["sim", "--out", sim, "--seed", seed, "--preset", preset],
                 ["run", sim / "recording.mcap", "--out", run, "--segmenter", segmenter,
                  *[a for kv in sets or [] for a in ("--set", kv)]],
                 ["eval", "memory", run, "--ground-truth", sim / "ground_truth.json", "--out", run / "memory.json"]):
        rc = daaam([str(a) for a in args])
        if rc:
            sys.exit(f"daaam {' '.join(map(str, args[:2]))} failed (exit {rc})")
    doc = json.loads((run / "memory.json").read_text())
    doc["seconds"] = time.perf_counter() - t0
    return doc


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--preset", default="small")
    ap.add_argument("--segmenter", default="geometric")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--set", action="append", default=[], help="config override for `daaam run` (repeatable)")
    ap.add_argument("--work", type=Path, default=None, help="keep the recordings and runs in this folder")
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    if args.work is not None:
        args.work.mkdir(parents=True, exist_ok=True)
        docs = {s: run_seed(s, args.preset, args.segmenter, args.work, args.set) for s in seeds}
    else:
        with tempfile.TemporaryDirectory(prefix="daaam_eval_") as tmp:
            docs = {s: run_seed(s, args.preset, args.segmenter, Path(tmp), args.set) for s in seeds}
    header = f"{'seed':>5} " + " ".join(f"{c[0]:>9}" for c in COLUMNS) + f" {'purity':>8} {'regions':>8} {'moved':>6}"
    print(f"\npipeline vs ground truth · preset {args.preset} · segmenter {args.segmenter}"
          + (f" · {' '.join(args.set)}" if args.set else ""))
    print(header)
    means: dict[str, list[float]] = {}
    for s, doc in docs.items():
        m = doc["metrics"]
        cells = []
        for _, key, pct in COLUMNS:
            v = m.get(key)
            if v is not None:
                means.setdefault(key, []).append(v)
            cells.append("-" if v is None else (f"{100 * v:8.1f}%" if pct else f"{v:9.3f}"))
        reg = doc.get("regions") or {}
        if reg.get("purity") is not None:
            means.setdefault("purity", []).append(reg["purity"])
        moved = [p.get("found", False) for mv in doc.get("moved_objects", []) for p in mv["placements"]]
        print(f"{s:>5} " + " ".join(cells) + f" {100 * (reg.get('purity') or 0):7.1f}% "
              f"{reg.get('regions', 0):>4}/{reg.get('rooms', 0):<3} {sum(moved)}/{len(moved)}")
    print(f"{'mean':>5} " + " ".join(
        (f"{100 * sum(means[k]) / len(means[k]):8.1f}%" if pct else f"{sum(means[k]) / len(means[k]):9.3f}")
        if means.get(k) else f"{'-':>9}" for _, k, pct in COLUMNS)
        + (f" {100 * sum(means['purity']) / len(means['purity']):7.1f}%" if means.get("purity") else ""))
    if args.out:
        args.out.write_text(json.dumps({str(s): d for s, d in docs.items()}, indent=2))
        print(f"written {args.out}")


if __name__ == "__main__":
    main()
