"""``daaam run`` with one worker (``runtime.workers=1``: all the work in one thread of one process)
against the default (two workers on a two-core machine), in the same run, on the demo apartment
and the 7-Scenes kitchen: wall time per stage, frames per second over all stages, the speed-up,
and whether the artifacts are byte-identical. Two more rows: "map 1 worker" (``map.workers=1``:
the map in one process, but ingest's reader thread, the text embedder's process and describe's
threads still overlap on the second core) and "one core", the default configuration pinned to
one CPU (the process and its children: the workers come out as 1), which checks that one worker
is what one core gives.

    .venv/bin/python benchmarks/bench_workers.py [--recording REC ...] [--work DIR] [--repeat N] [--rows "1 worker,..."] [--ceiling]

Without ``--recording`` it simulates the demo apartment (``daaam sim --preset apartment --seed
1``, as ``make demo``) and adds ``../shared/data/7scenes_redkitchen_tsdf`` when that folder
exists. Each configuration runs the whole ``daaam run`` (ingest included) in a folder of its
own, one after the other (never at the same time). "all stages" runs from the first stage's
start to the last one's end (with two workers the map runs alongside ingest, so the stage
columns overlap there); "wall" is the command's wall time, process start and imports included.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
STAGES = ("ingest", "map", "describe", "optimize", "cluster", "export")
VOLATILE = {"run.json", "run.log", "config.yaml", "ingest/summary.json", "map/summary.json", "describe/summary.json",
            "optimize/summary.json", "cluster/summary.json", "export/summary.json"}


def daaam(*args: object, one_core: bool = False, wait: bool = True) -> subprocess.Popen:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1"}
    pin = (lambda: os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})) if one_core else None
    proc = subprocess.Popen([sys.executable, "-m", "daaam_cli", *map(str, args)], env=env, preexec_fn=pin,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    if wait and proc.wait() != 0:
        raise SystemExit(f"daaam {' '.join(map(str, args))} failed (exit {proc.returncode})")
    return proc


def ceiling(recording: Path, work: Path) -> None:
    """What two cores give this machine on this work at best: two independent one-worker runs
    at once against one alone (twice each, alternating). Their throughput ratio, 2 × alone ÷
    together, bounds any two-core speed-up of the same work (virtual cores that share a
    physical one, or a host that caps the second, give less than 2)."""
    import statistics

    alone, together = [], []
    for k in range(2):
        run = work / "ceiling" / f"alone{k}"
        shutil.rmtree(run, ignore_errors=True)
        daaam("run", recording, "--out", run, "--set", "runtime.workers=1")
        alone.append(stage_seconds(run)["all"])
        runs = [work / "ceiling" / f"pair{k}_{j}" for j in range(2)]
        for r in runs:
            shutil.rmtree(r, ignore_errors=True)
        procs = [daaam("run", recording, "--out", r, "--set", "runtime.workers=1", wait=False) for r in runs]
        if any(p.wait() != 0 for p in procs):
            raise SystemExit("a one-worker run of the pair failed")
        together.extend(stage_seconds(r)["all"] for r in runs)
    a, t = statistics.median(alone), statistics.median(together)
    print(f"machine ceiling: one one-worker run alone {a:.1f} s (tries {', '.join(f'{x:.1f}' for x in alone)}); "
          f"two at once {t:.1f} s each (tries {', '.join(f'{x:.1f}' for x in together)})")
    print(f"                 two cores give {2 * a / t:.2f}x one core's throughput on this work "
          "(the most any two-worker run could reach)")


def stage_seconds(run: Path) -> dict[str, float]:
    """Each stage's seconds, and under "all" the time from the first stage's start to the last
    one's end (stages that ran at once, as ingest and map with two workers, count once)."""
    stages = json.loads((run / "run.json").read_text())["stages"]
    seconds = {s: float(stages[s]["seconds"]) for s in stages}
    seconds["all"] = (max(float(r["started_unix"]) + float(r["seconds"]) for r in stages.values())
                      - min(float(r["started_unix"]) for r in stages.values()))
    return seconds


def differing(a: Path, b: Path) -> list[str]:
    def files(root: Path) -> set[str]:
        return {str(p.relative_to(root)) for p in root.rglob("*") if p.is_file()}

    out = sorted(files(a) ^ files(b))
    for name in sorted(files(a) & files(b)):
        if (a / name).read_bytes().replace(str(a).encode(), b"RUN") != (b / name).read_bytes().replace(
                str(b).encode(), b"RUN"):
            out.append(name)
    return [f for f in out if f not in VOLATILE]


CONFIGS = (("1 worker", "runtime.workers=1", False), ("map 1 worker", "map.workers=1", False),
           ("default", "runtime.workers=0", False), ("one core", "runtime.workers=0", True))
COMPARED = ("1 worker", "map 1 worker", "one core")


def bench(recording: Path, work: Path, repeat: int = 1, rows: tuple[str, ...] = ()) -> None:
    """Each configuration (those named in ``rows``, default all; "default" always) ``repeat``
    times, alternating (this machine's speed drifts by 10-20 % over minutes); the table shows each
    stage's median."""
    import statistics

    configs = [c for c in CONFIGS if not rows or c[0] in rows or c[0] == "default"]
    compared = [label for label in COMPARED if any(c[0] == label for c in configs)]
    tries: dict[str, list[tuple[dict[str, float], float]]] = {label: [] for label, _, _ in configs}
    folders = {}
    for k in range(max(1, repeat)):
        for label, setting, one_core in configs:
            run = work / label.replace(" ", "_") / f"try{k}"
            shutil.rmtree(run, ignore_errors=True)
            t0 = time.perf_counter()
            daaam("run", recording, "--out", run, "--set", setting, one_core=one_core)
            tries[label].append((stage_seconds(run), time.perf_counter() - t0))
            folders[label] = run
    runs = {label: (folders[label], {s: statistics.median(t[0][s] for t in ts) for s in STAGES},
                    statistics.median(t[1] for t in ts)) for label, ts in tries.items()}
    n_frames = json.loads((runs["default"][0] / "run.json").read_text())["stages"]["ingest"]["result"]["frames"]
    print(f"\n{recording} ({n_frames} frames; every configuration runs every stage, ingest included; "
          f"median of {max(1, repeat)}, alternating)")
    print(f"{'':>12} | " + " ".join(f"{s:>9}" for s in STAGES) + f" | {'all stages':>10} {'frames/s':>8} {'wall':>7}")
    totals = {}
    for label, (_, seconds, wall) in runs.items():
        total = statistics.median(t[0]["all"] for t in tries[label])
        totals[label] = total
        print(f"{label:>12} | " + " ".join(f"{seconds[s]:8.1f}s" for s in STAGES)
              + f" | {total:9.1f}s {n_frames / total:8.2f} {wall:6.1f}s")
    if repeat > 1:
        for label in compared:
            ratios = [a[0]["all"] / b[0]["all"] for a, b in zip(tries[label], tries["default"], strict=True)]
            print(f"{'':>12}   all-stage speed-up of default against {label}, per try: "
                  + ", ".join(f"{r:.2f}x" for r in ratios))
    default = runs["default"][1]
    for label in compared:
        one = runs[label][1]
        print(f"{'speed-up':>12} | " + " ".join(f"{one[s] / default[s]:8.2f}x" for s in STAGES)
              + f" | {totals[label] / totals['default']:9.2f}x  (default against {label})")
    for label in compared:
        diff = differing(runs[label][0], runs["default"][0])
        print(f"artifacts of {label} and default: "
              + ("byte-identical (timings and paths aside)" if not diff else f"DIFFER: {diff}"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--recording", type=Path, nargs="*", help="recordings to run (default: demo + 7-Scenes)")
    ap.add_argument("--work", type=Path, help="keep the runs here (default: a temporary folder)")
    ap.add_argument("--repeat", type=int, default=1, help="runs of each configuration, alternating (median shown)")
    ap.add_argument("--rows", default="", help="comma-separated configurations to run besides default "
                    f"(of: {', '.join(c[0] for c in CONFIGS)}; default all)")
    ap.add_argument("--ceiling", action="store_true",
                    help="also measure what two cores give on this work at best (two one-worker runs at once)")
    args = ap.parse_args()
    work = args.work or Path(tempfile.mkdtemp(prefix="bench_workers_"))
    recordings = list(args.recording or [])
    if not recordings:
        sim = work / "demo_sim"
        if not (sim / "recording.mcap").exists():
            daaam("sim", "--out", sim, "--preset", "apartment", "--seed", "1")
        recordings.append(sim / "recording.mcap")
        kitchen = SHARED / "data" / "7scenes_redkitchen_tsdf"
        if kitchen.exists():
            recordings.append(kitchen)
    print(f"cores usable: {len(os.sched_getaffinity(0))}; map workers by default: "
          f"{min(2, len(os.sched_getaffinity(0)))}")
    for k, rec in enumerate(recordings):
        bench(rec, work / f"rec{k}", args.repeat, tuple(r.strip() for r in args.rows.split(",") if r.strip()))
        if args.ceiling:
            ceiling(rec, work / f"rec{k}")
    if args.work is None:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
