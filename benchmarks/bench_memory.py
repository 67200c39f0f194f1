"""Memory of a growing recording: peak RSS per stage for a short and a long recording of the same
simulated scene, and the growth per frame, with retired tracks spilled to disk (the default)
against kept in memory (the baseline, ``map.lift.spill_retired_tracks=false``), in one invocation.

Each run is its own ``daaam run`` process; the peaks come from ``run.json`` (each stage's peak
resident memory, reset at its start). Growth per frame = (long peak − short peak) / (long frames −
short frames) of the map stage.

    .venv/bin/python benchmarks/bench_memory.py [--short 30 --long 120 --width 320 --height 240]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault("HF_HUB_OFFLINE", "1")

DAAAM = [sys.executable, "-m", "daaam_cli"]
STAGES = ("ingest", "map", "describe", "optimize", "cluster", "export")


def daaam(*args: object) -> float:
    t0 = time.perf_counter()
    proc = subprocess.run([*DAAAM, *map(str, args)], capture_output=True, text=True)
    if proc.returncode:
        sys.exit(f"daaam {args[0]} failed (exit {proc.returncode}): {proc.stderr.strip()[-500:]}")
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--short", type=float, default=30.0, help="seconds of the short recording")
    ap.add_argument("--long", type=float, default=120.0, help="seconds of the long recording")
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=240)
    ap.add_argument("--seed", type=int, default=7)
    args = ap.parse_args()
    rows = {}
    with tempfile.TemporaryDirectory(prefix="daaam_mem_") as tmp:
        work = Path(tmp)
        for name, seconds in (("short", args.short), ("long", args.long)):
            daaam("sim", "--out", work / name, "--seed", args.seed, "--preset", "small", "--duration", seconds,
                  "--width", args.width, "--height", args.height)
            for spill in (True, False):
                run = work / f"{name}_{'spill' if spill else 'memory'}"
                wall = daaam("run", work / name / "recording.mcap", "--out", run,
                             "--set", f"map.lift.spill_retired_tracks={str(spill).lower()}")
                ledger = json.loads((run / "run.json").read_text())["stages"]
                frames = ledger["ingest"]["result"]["frames"]
                rows[(name, spill)] = (frames, wall, {s: ledger[s].get("peak_rss_mb") for s in STAGES},
                                       {s: ledger[s].get("seconds") for s in STAGES})
    print(f"\nmemory · sim small {args.width}×{args.height}, {args.short:g} s and {args.long:g} s (seed {args.seed})")
    print(f"{'run':<14} {'frames':>6} " + " ".join(f"{s:>9}" for s in STAGES) + "   (peak RSS, MB)")
    for (name, spill), (frames, _, peaks, _) in rows.items():
        print(f"{name + (' spill' if spill else ' memory'):<14} {frames:>6} "
              + " ".join(f"{peaks[s] or 0:9.0f}" for s in STAGES))
    for spill in (True, False):
        (f0, _, p0, s0), (f1, _, p1, s1) = rows[("short", spill)], rows[("long", spill)]
        growth = (p1["map"] - p0["map"]) * 1024 / max(1, f1 - f0)
        print(f"  {'spilled ' if spill else 'in memory'}: map peak grows {growth:.0f} kB per frame; "
              f"map time ratio long/short {s1['map'] / s0['map']:.2f} for a frame ratio of {f1 / f0:.2f}")
    g = {sp: (rows[("long", sp)][2]["map"] - rows[("short", sp)][2]["map"]) for sp in (True, False)}
    print(f"  growth, spilled / in memory: {g[True] / g[False]:.2f}" if g[False] else "")


if __name__ == "__main__":
    main()
