"""Realtime mode: does the pipeline keep up with a 10 Hz sensor on this machine?

Simulates a recording (small preset, 640×480 by default), then replays it with `daaam realtime`
at speed 1 (the sensor rate) and reports frames dropped, the mapper's per-frame time, the
describe latency per window and the realtime factor, against the batch `daaam run` of the
same recording in the same process (the baseline): ratio of wall times.

    .venv/bin/python benchmarks/bench_realtime.py [--width 640 --height 480 --duration 20]
    .venv/bin/python benchmarks/bench_realtime.py --recording demo_out/sim/recording.mcap --workers 1 0

``--recording`` replays that recording instead (e.g. the demo apartment); ``--workers`` runs the
realtime replay once per ``map.workers`` value, in the same process, and prints each.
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


def run(*args: object) -> None:
    rc = daaam([str(a) for a in args])
    if rc:
        sys.exit(f"daaam {args[0]} failed (exit {rc})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--recording", type=Path, help="replay this recording instead of a simulated one")
    ap.add_argument("--workers", type=int, nargs="+", default=[0], help="map.workers values to replay with")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="daaam_rt_") as tmp:
        work = Path(tmp)
        if args.recording:
            rec, what = args.recording, str(args.recording)
        else:
            run("sim", "--out", work / "sim", "--seed", args.seed, "--preset", "small", "--duration", args.duration,
                "--width", args.width, "--height", args.height)
            rec, what = work / "sim" / "recording.mcap", f"sim small {args.width}×{args.height}, {args.duration:g} s"
        t0 = time.perf_counter()
        run("run", rec, "--out", work / "batch")
        batch_s = time.perf_counter() - t0
        for workers in args.workers:
            t0 = time.perf_counter()
            run("realtime", rec, "--out", work / f"rt{workers}", "--set", f"map.workers={workers}")
            rt_s = time.perf_counter() - t0
            report = json.loads((work / f"rt{workers}" / "realtime.json").read_text())["realtime"]
            show(report, f"{what}, map.workers={workers}", rt_s, batch_s)


def show(report: dict, what: str, rt_s: float, batch_s: float) -> None:
    print(f"\nrealtime vs batch · {what} at the sensor rate")
    print(f"  frames in / mapped / dropped : {report['frames_in']} / {report['frames_mapped']} / "
          f"{report['frames_dropped']} ({100 * report['frames_dropped'] / max(1, report['frames_in']):.1f} % dropped)")
    print(f"  map ms/frame median / p95    : {report['map_ms_per_frame_median']} / {report['map_ms_per_frame_p95']}"
          f" (budget at 10 Hz: 100 ms)")
    print(f"  describe latency median / max: {report['window_latency_s_median']} / {report['window_latency_s_max']} s"
          f" per {report['windows']} windows")
    print(f"  realtime: {rt_s:.1f} s wall for {report['recording_s']:.1f} s of recording "
          f"(realtime factor {report['realtime_factor']})")
    print(f"  batch `daaam run` of the same recording: {batch_s:.1f} s → realtime / batch wall = {rt_s / batch_s:.2f}")


if __name__ == "__main__":
    main()
