"""Remembering across revisits: nodes per object, timelines and events over long recordings.

For each recording (the small preset stretched to ``--duration`` seconds for every seed of
``--seeds``, and with ``--long`` the 30-minute long preset, seed 7): `daaam sim` → `daaam run` →
`daaam eval memory`, then one row of its ``longterm`` block (``daaam_cli/evaluate/longterm.py``):
graph objects / considered ground-truth objects, recall and precision, the share of static
objects with two or more nodes and nodes per found object (each three ways: the issue's count of
every node within reach, the count of nodes nearest to the object, and what a perfect memory
scores under the first), first/last-seen error (median / p90 of
the nearest node), removals and moves known at the end (three ways too), and moved objects
remembered at each of their places. Recordings run ``--jobs`` at a time (one process each).

    .venv/bin/python benchmarks/eval_longterm.py --seeds 1,2,3 --duration 600 [--long] [--work DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault("HF_HUB_OFFLINE", "1")

HERE = Path(__file__).resolve().parent


def daaam(*args: object, log: Path) -> None:
    """``daaam ARGS`` with this script's copy of the code: run from its folder, since ``python -m``
    puts the current folder first on sys.path (before PYTHONPATH), so paths go absolute."""
    cmd = [sys.executable, "-m", "daaam_cli", *(str(a.resolve()) if isinstance(a, Path) else str(a) for a in args)]
    with open(log, "a") as f:
        rc = subprocess.call(cmd, stdout=f, stderr=subprocess.STDOUT, cwd=HERE.parent,
                             env={**os.environ, "PYTHONPATH": str(HERE.parent)})
    if rc:
        sys.exit(f"{' '.join(cmd[2:5])} failed (exit {rc}); see {log}")


def run_one(name: str, sim_args: list[str], work: Path, sets: list[str]) -> dict:
    sim, run, log = work / f"sim_{name}", work / f"run_{name}", work / f"{name}.log"
    t0 = time.perf_counter()
    if not (sim / "recording.mcap").is_file():
        daaam("sim", "--out", sim, *sim_args, log=log)
    t_sim = time.perf_counter() - t0
    daaam("run", sim / "recording.mcap", "--out", run, *[a for kv in sets for a in ("--set", kv)], log=log)
    daaam("eval", "memory", run, "--ground-truth", sim / "ground_truth.json", "--out", run / "memory.json", log=log)
    doc = json.loads((run / "memory.json").read_text())
    doc["seconds"] = {"sim": t_sim, "run_and_eval": time.perf_counter() - t0 - t_sim}
    return doc


def row(name: str, doc: dict) -> str:
    m, lt = doc["metrics"], doc["longterm"]

    def sec(key: str) -> str:
        return "-" if lt.get(key) is None else f"{lt[key]:.1f}"

    events = [e for e in lt["event_rows"] if e["known"] is not None]
    assigned = [e for e in lt["event_rows"] if e["known_assigned"] is not None]
    known_assigned = sum(e["known_assigned"] for e in assigned)
    moved = [p.get("found", False) for mv in doc.get("moved_objects", []) for p in mv["placements"]]
    def pct(key: str) -> str:
        return "-" if lt.get(key) is None else f"{100 * lt[key]:.0f} %"

    def num(key: str) -> str:
        return "-" if lt.get(key) is None else f"{lt[key]:.2f}"

    # the count (neighbours within reach included) · each node for its nearest object · a perfect memory
    dup = " · ".join(pct(k) for k in ("duplicated_share", "duplicated_share_assigned", "ground_truth_duplicated_share"))
    nodes = " · ".join(num(k) for k in ("nodes_per_found_object", "nodes_per_found_object_assigned",
                                          "ground_truth_nodes_per_found_object"))
    return (f"| {name} | {m['num_graph_objects']} / {m['num_gt_considered']} | {100 * (m['recall'] or 0):.1f} % | "
            f"{100 * (m['precision'] or 0):.1f} % | {dup} | {nodes} | "
            f"{sec('first_seen_error_median_s')} / {sec('first_seen_error_p90_s')} s | "
            f"{sec('last_seen_error_median_s')} / {sec('last_seen_error_p90_s')} s | "
            f"{sum(e['known'] for e in events)} of {len(events)} ({lt['events_never_remembered']} never seen) · "
            f"{known_assigned} of {len(assigned)} ({lt['events_never_remembered_assigned']} never seen) · "
            f"{lt['events_known_by_ground_truth']} of {lt['events']} | "
            f"{sum(moved)} of {len(moved)} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1,2,3", help="seeds of the small preset")
    ap.add_argument("--duration", type=float, default=600.0, help="length of the small-preset recordings, s")
    ap.add_argument("--long", action="store_true", help="also the 30-minute long preset (seed 7)")
    ap.add_argument("--jobs", type=int, default=2, help="recordings processed at once")
    ap.add_argument("--work", type=Path, default=None, help="keep the recordings and runs here (reused when there)")
    ap.add_argument("--out", type=Path, default=None, help="write every metric as JSON here")
    ap.add_argument("--set", action="append", default=[], help="config override for `daaam run` (repeatable)")
    args = ap.parse_args()
    jobs = [(f"small_{int(args.duration)}s_seed{s}", ["--preset", "small", "--seed", s, "--duration", args.duration])
            for s in (int(x) for x in args.seeds.split(",") if x)]
    if args.long:
        jobs.append(("long_seed7", ["--preset", "long", "--seed", 7]))

    def go(work: Path) -> dict[str, dict]:
        with ThreadPoolExecutor(max(1, args.jobs)) as pool:
            futures = {name: pool.submit(run_one, name, [str(a) for a in sim_args], work, args.set) for name, sim_args in jobs}
            return {name: f.result() for name, f in futures.items()}

    if args.work is not None:
        args.work.mkdir(parents=True, exist_ok=True)
        docs = go(args.work)
    else:
        with tempfile.TemporaryDirectory(prefix="daaam_longterm_") as tmp:
            docs = go(Path(tmp))
    print("\nDuplicates and nodes per found object, three ways: every node within the object's reach (neighbours "
          "included) · each node for its nearest ground-truth object only · a perfect memory under the first count")
    print("\n| recording | graph objects / GT | recall | precision | static objects with ≥ 2 nodes | "
          "nodes per found object | first-seen error median / p90 | last-seen error median / p90 | "
          "removals and moves known at the end | moved objects' places remembered |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name, doc in docs.items():
        print(row(name, doc))
    for name, doc in docs.items():
        s = doc["seconds"]
        print(f"{name}: sim {s['sim']:.0f} s, run + eval {s['run_and_eval']:.0f} s")
    if args.out:
        args.out.write_text(json.dumps(docs, indent=1))
        print(f"written {args.out}")


if __name__ == "__main__":
    main()
