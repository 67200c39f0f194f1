"""Benchmark of eq. (2) frame selection: ``select_frames`` against the plain cvxpy model.

Windows of 90 frames × 50 / 150 / 400 fragments with realistic visibility: every fragment is
visible in one contiguous run of 5–40 frames while it drifts across the image (centre moving
on a straight line, area growing or shrinking, a little detection noise), and the quality
comes from :func:`daaam_cli.describe.quality.view_quality`. Both solvers run in the same
process on the same instances, single-threaded; the cvxpy model (the authors' formulation,
HiGHS through cvxpy) gets its own time limit so that the run ends in a few minutes.

Gap of a result = ``(best known optimum − objective) / best known optimum`` where the best
known optimum is the larger of the two objectives; the certified gap each solver reports is
printed too.

    .venv/bin/python benchmarks/bench_frame_selection.py [--instances 10] [--cvxpy-limit 20]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from daaam_cli.describe.frame_selection import select_frames  # noqa: E402
from daaam_cli.describe.quality import view_quality  # noqa: E402

N_FRAMES = 90
IMAGE_W, IMAGE_H = 640, 480


def drifting_window(n_frames: int, n_fragments: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(visible, quality), frames × fragments, of objects drifting through the image."""
    rng = np.random.default_rng(seed)
    visible = np.zeros((n_frames, n_fragments), dtype=bool)
    quality = np.zeros((n_frames, n_fragments))
    for j in range(n_fragments):
        run = int(min(rng.integers(5, 41), n_frames))
        start = int(rng.integers(0, n_frames - run + 1))
        t = np.arange(run) / max(run - 1, 1)
        u0, u1 = rng.uniform(0.0, 1.0, 2)
        v0, v1 = rng.uniform(0.1, 0.9, 2)
        a0, a1 = np.exp(rng.uniform(np.log(80.0), np.log(30000.0), 2))
        cx = np.clip((u0 + (u1 - u0) * t) * IMAGE_W + rng.normal(0.0, 3.0, run), 0, IMAGE_W)
        cy = np.clip((v0 + (v1 - v0) * t) * IMAGE_H + rng.normal(0.0, 3.0, run), 0, IMAGE_H)
        area = np.exp(np.log(a0) + (np.log(a1) - np.log(a0)) * t + rng.normal(0.0, 0.05, run))
        visible[start : start + run, j] = True
        quality[start : start + run, j] = view_quality(cx, cy, area, IMAGE_W, IMAGE_H)
    return visible, quality


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--instances", type=int, default=10, help="seeded windows per size")
    parser.add_argument("--sizes", type=int, nargs="+", default=[50, 150, 400], help="fragments per window")
    parser.add_argument("--cvxpy-limit", type=float, default=20.0, help="time limit of the cvxpy baseline, s")
    parser.add_argument("--limit", type=float, default=10.0, help="time limit of select_frames, s")
    parser.add_argument("--no-cvxpy", action="store_true", help="only time select_frames")
    args = parser.parse_args()

    warm = drifting_window(N_FRAMES, 20, 0)  # import and first-call costs out of the timings
    select_frames(*warm)
    if not args.no_cvxpy:
        select_frames(*warm, solver="cvxpy")
    print(f"{N_FRAMES} frames per window, {args.instances} windows per size, one thread; times in ms")
    header = (
        f"{'frags':>5} | {'ours med':>8} {'max':>7} {'cert gap':>8} {'limit':>5} | "
        f"{'cvxpy med':>9} {'max':>8} {'cert gap':>8} {'limit':>5} | {'gap ours':>8} {'cvxpy':>7} | "
        f"{'speed-up med':>12} {'min':>6}"
    )
    print(header)
    print("-" * len(header))
    notes = []
    for m in args.sizes:
        ours_t, ours_cert, ours_obj, cvx_t, cvx_cert, cvx_obj = [], [], [], [], [], []
        methods: dict[str, int] = {}
        ours_hits = cvx_hits = 0
        for seed in range(args.instances):
            visible, quality = drifting_window(N_FRAMES, m, 1000 * m + seed)
            t0 = time.perf_counter()
            ours = select_frames(visible, quality, time_limit_s=args.limit)
            ours_t.append(time.perf_counter() - t0)
            ours_cert.append(ours.gap)
            ours_obj.append(ours.objective)
            ours_hits += ours.status == "time_limit"
            methods[ours.method] = methods.get(ours.method, 0) + 1
            if not args.no_cvxpy:
                t0 = time.perf_counter()
                base = select_frames(visible, quality, solver="cvxpy", time_limit_s=args.cvxpy_limit)
                cvx_t.append(time.perf_counter() - t0)
                cvx_cert.append(base.gap)
                cvx_obj.append(base.objective)
                cvx_hits += base.status == "time_limit"
        line = (
            f"{m:>5} | {np.median(ours_t) * 1e3:8.1f} {np.max(ours_t) * 1e3:7.1f} {np.max(ours_cert):8.1e} "
            f"{ours_hits:>5} | "
        )
        if cvx_t:
            best = np.maximum(ours_obj, cvx_obj)
            gap_ours = np.max((best - np.asarray(ours_obj)) / best)
            gap_cvx = np.max((best - np.asarray(cvx_obj)) / best)
            ratio = np.asarray(cvx_t) / np.asarray(ours_t)
            line += (
                f"{np.median(cvx_t) * 1e3:9.1f} {np.max(cvx_t) * 1e3:8.1f} {np.max(cvx_cert):8.1e} {cvx_hits:>5} | "
                f"{gap_ours:8.1e} {gap_cvx:7.1e} | {np.median(ratio):11.1f}x {np.min(ratio):5.1f}x"
            )
        print(line, flush=True)
        notes.append(f"{m} fragments settled by: " + ", ".join(f"{k} {v}" for k, v in sorted(methods.items())))
    print(
        "cert gap: largest certified gap a solver reported; limit: runs that hit their time limit;\n"
        "gap ours / cvxpy: largest shortfall against the better of the two objectives;\n"
        "speed-up: cvxpy time / select_frames time per window (median, minimum)."
    )
    for note in notes:
        print(note)


if __name__ == "__main__":
    main()
