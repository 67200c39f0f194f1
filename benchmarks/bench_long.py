"""Long recordings: the long preset (one seed) for a short and a long duration through ``daaam run``;
wall time and peak resident memory per stage (from ``run.json``, which resets the peak at every
stage), and the long / short ratios against the frame ratio.

    .venv/bin/python benchmarks/bench_long.py [--seed 7] [--minutes 5 30] [--work DIR] [--standalone]

Targets (issue "Half-hour recordings in bounded memory"): peak RSS below 2 GB for the 30-minute
run, growth per frame ≤ 25 kB, stage times linear in the frames (ratio within 1.2× of the frame
ratio). The peak is the ``daaam`` process's; its child processes (with ``map.workers`` 2 the
map's prepare process, the segmenter and a few frames in flight; describe's text embedder) come on
top and are printed apart.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

STAGES = ("ingest", "map", "describe", "optimize", "cluster", "export")


def daaam(*args: object) -> None:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1"}
    subprocess.run([sys.executable, "-m", "daaam_cli", *map(str, args)], check=True, env=env,
                   stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def child_peaks_mb(stop: threading.Event, out: dict[int, float]) -> None:
    """Largest RSS of each child process (multiprocessing spawn: the map's prepare process, then
    describe's text embedder) seen while ``stop`` is unset (sampled), by pid in start order."""
    while not stop.wait(0.5):
        for pid in os.listdir("/proc"):
            if not pid.isdigit():
                continue
            try:
                cmd = Path(f"/proc/{pid}/cmdline").read_bytes()
                if b"multiprocessing" not in cmd or b"spawn_main" not in cmd:
                    continue
                for line in Path(f"/proc/{pid}/status").read_text().splitlines():
                    if line.startswith("VmRSS:"):
                        out[int(pid)] = max(out.get(int(pid), 0.0), int(line.split()[1]) / 1024)
            except OSError:
                continue


def standalone_peaks_mb(run: Path) -> dict[str, float]:
    """Each stage after map rerun on its own (``daaam STAGE RUN --force``, one process each): the
    peak RSS of the largest process it ran in (``getrusage`` of the children), without what
    earlier stages of a ``daaam run`` leave loaded (their libraries, models and heap)."""
    peaks = {}
    for stage in STAGES[2:]:
        env = {**os.environ, "OMP_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1"}
        code = ("import resource, subprocess, sys; "
                "subprocess.run(sys.argv[1:], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE); "
                "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)")
        out = subprocess.run([sys.executable, "-c", code, sys.executable, "-m", "daaam_cli", stage, str(run), "--force"],
                             check=True, env=env, capture_output=True, text=True).stdout
        peaks[stage] = int(out.split()[-1]) / 1024
    return peaks


def one(seed: int, minutes: float, work: Path, standalone: bool = False) -> dict:
    sim = work / f"sim_{minutes:g}min"
    if not (sim / "recording.mcap").exists():
        t0 = time.perf_counter()
        daaam("sim", "--out", sim, "--preset", "long", "--seed", seed, "--duration", minutes * 60)
        print(f"  sim {minutes:g} min: {time.perf_counter() - t0:.0f} s", flush=True)
    run = work / f"run_{minutes:g}min"
    stop, child = threading.Event(), {}
    sampler = threading.Thread(target=child_peaks_mb, args=(stop, child), daemon=True)
    sampler.start()
    t0 = time.perf_counter()
    daaam("run", sim / "recording.mcap", "--out", run, "--force")
    wall = time.perf_counter() - t0
    stop.set()
    sampler.join()
    stages = json.loads((run / "run.json").read_text())["stages"]
    frames = stages["ingest"]["result"]["frames"]
    print(f"  run {minutes:g} min: {wall:.0f} s, {frames} frames", flush=True)
    return {"frames": frames, "wall_s": wall, "child_peaks_mb": list(child.values()),
            "seconds": {s: stages[s]["seconds"] for s in STAGES},
            "peak_mb": {s: stages[s].get("peak_rss_mb") or 0.0 for s in STAGES},
            "standalone_mb": standalone_peaks_mb(run) if standalone else {}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--minutes", type=float, nargs=2, default=[5.0, 30.0], metavar=("SHORT", "LONG"))
    ap.add_argument("--work", type=Path, help="keep recordings and runs here (default: a temporary folder)")
    ap.add_argument("--standalone", action="store_true",
                    help="also rerun each stage after map in a process of its own and report its peak")
    args = ap.parse_args()
    work = args.work or Path(tempfile.mkdtemp(prefix="bench_long_"))
    res = {m: one(args.seed, m, work, args.standalone) for m in args.minutes}
    short, long_ = (res[m] for m in args.minutes)
    frame_ratio = long_["frames"] / short["frames"]
    print(f"\nlong preset, seed {args.seed}: {short['frames']} and {long_['frames']} frames "
          f"(ratio {frame_ratio:.2f})")
    print(f"{'stage':>9} | {'time short':>10} {'long':>8} {'ratio':>6} {'/frames':>7} | "
          f"{'peak MB short':>13} {'long':>7} {'kB/frame':>8}")
    for s in STAGES:
        ts, tl = short["seconds"][s], long_["seconds"][s]
        ms, ml = short["peak_mb"][s], long_["peak_mb"][s]
        growth = (ml - ms) * 1024 / max(long_["frames"] - short["frames"], 1)
        print(f"{s:>9} | {ts:9.1f}s {tl:7.1f}s {tl / max(ts, 1e-9):6.2f} {tl / max(ts, 1e-9) / frame_ratio:7.2f} | "
              f"{ms:13.0f} {ml:7.0f} {growth:8.1f}")
    if args.standalone:
        print("each stage after map on its own (`daaam STAGE RUN --force`), peak MB short → long, kB/frame:")
        for s in STAGES[2:]:
            ms, ml = short["standalone_mb"][s], long_["standalone_mb"][s]
            print(f"{s:>9} | {ms:7.0f} {ml:7.0f} {(ml - ms) * 1024 / max(long_['frames'] - short['frames'], 1):8.1f}")
    peak = max(long_["peak_mb"].values())
    def children(r: dict) -> str:
        return " + ".join(f"{mb:.0f}" for mb in r["child_peaks_mb"]) or "none"

    print(f"largest stage peak of the long run: {peak:.0f} MB (target < 2048); child processes' peaks "
          f"(map's prepare process, describe's text embedder), short run: {children(short)} MB, "
          f"long run: {children(long_)} MB")


if __name__ == "__main__":
    main()
