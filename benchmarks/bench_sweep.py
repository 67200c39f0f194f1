"""Sweep throughput: the 6-run sweep (sim small seeds 1–3 × default / oracle segmenter) with make
``-j1`` against ``-j2`` (wall time ratio; target ≥ 1.6× on 2 cores), and Ray's local overhead per
run against make's.

The recordings are rendered once beforehand (not timed). Each engine then runs the same 6 runs
from scratch into its own folder; the Ray figure includes starting the local Ray instance.

    .venv/bin/python benchmarks/bench_sweep.py [--max-frames 40] [--no-ray]
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault("HF_HUB_OFFLINE", "1")

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def sweep_text(max_frames: int) -> str:
    return (f"recordings:\n  - sim: {{preset: small, seeds: 1-3, max_frames: {max_frames}}}\n"
            "variants:\n  default: {}\n  oracle: {set: [map.segmenter.name=oracle]}\n"
            "stages: [ingest, map, describe, optimize, cluster]\nevaluations: [memory]\n")


def timed(argv: list[str]) -> float:
    from daaam_cli.cli.main import main

    t0 = time.perf_counter()
    rc = main(argv)
    if rc:
        sys.exit(f"daaam {' '.join(argv[:3])} failed (exit {rc})")
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-frames", type=int, default=40)
    ap.add_argument("--no-ray", action="store_true")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="daaam_bench_sweep_") as tmp:
        work = Path(tmp)
        spec = work / "sweep.yaml"
        spec.write_text(sweep_text(args.max_frames))
        base = work / "base"
        from daaam_cli.sweep.plan import write_makefile
        from daaam_cli.sweep.spec import load_sweep

        plan = load_sweep(spec)
        base.mkdir()
        write_makefile(plan, base)
        import subprocess

        subprocess.run(["make", "-C", str(base), "-j2", "-s"] + [f"recordings/{r.name}/ground_truth.json"
                                                                 for r in plan.recordings], check=True)

        def fresh(name: str) -> Path:
            out = work / name
            out.mkdir()
            shutil.copytree(base / "recordings", out / "recordings")  # copy2: times kept, not rendered again
            return out

        results = {}
        for jobs in (1, 2):
            results[f"make -j{jobs}"] = timed(["sweep", str(spec), "--out", str(fresh(f"j{jobs}")), "-j", str(jobs)])
        if not args.no_ray:
            results["ray (local, 2 CPUs)"] = timed(["sweep", str(spec), "--out", str(fresh("ray")), "--engine", "ray"])
    runs = len(plan.runs)
    print(f"\nsweep of {runs} runs (sim small seeds 1-3 × 2 variants, {args.max_frames} frames each), wall time:")
    for name, seconds in results.items():
        print(f"  {name:<22} {seconds:7.1f} s  ({seconds / runs:5.1f} s per run)")
    print(f"  make -j1 / make -j2:   {results['make -j1'] / results['make -j2']:.2f}× (target ≥ 1.6× on 2 cores)")
    if "ray (local, 2 CPUs)" in results:
        extra = (results["ray (local, 2 CPUs)"] - results["make -j2"]) / runs
        print(f"  ray / make -j2:        {results['ray (local, 2 CPUs)'] / results['make -j2']:.2f}× "
              f"({extra:+.1f} s per run of Ray overhead)")


if __name__ == "__main__":
    main()
