"""Benchmark of eq. (2) frame selection: the anytime and exact modes of ``select_frames``
against the plain cvxpy model.

Two families of 90-frame windows, every fragment visible in one contiguous run of 5–40 frames:

* ``drifting`` (× 50 / 150 / 400 fragments): the fragment drifts across the image (centre on a
  straight line, area growing or shrinking, a little detection noise), quality from
  :func:`daaam_cli.describe.quality.view_quality`; today's windows.
* ``noisy`` (× 150): quality = 0.3 × uniform noise per frame and fragment + a smooth
  (Gaussian) per-fragment profile over the window, which the time-order bounds cannot settle.

Per window: the anytime mode at ``--budget`` (time, the true gap against the exact optimum,
the certified gap it reports), the exact mode (time to the proof), and optionally the cvxpy
baseline (the authors' formulation, HiGHS through cvxpy, with its own time limit). All run in
the same process on the same instances, single-threaded.

True gap = ``(best known optimum − objective) / best known optimum``, the best known optimum
being the largest objective any solver found (the exact mode's unless it hit ``--limit``).

    .venv/bin/python benchmarks/bench_frame_selection.py [--instances 10] [--budget 0.05] [--no-cvxpy]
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


def noisy_window(n_frames: int, n_fragments: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(visible, quality): 0.3 × per-entry uniform noise + a smooth per-fragment profile."""
    rng = np.random.default_rng(seed)
    visible = np.zeros((n_frames, n_fragments), dtype=bool)
    quality = np.zeros((n_frames, n_fragments))
    t = np.arange(n_frames)
    for j in range(n_fragments):
        run = int(min(rng.integers(5, 41), n_frames))
        start = int(rng.integers(0, n_frames - run + 1))
        centre, width = rng.uniform(start, start + run), rng.uniform(3.0, 20.0)
        profile = 0.7 * np.exp(-0.5 * ((t - centre) / width) ** 2)
        visible[start : start + run, j] = True
        quality[start : start + run, j] = (profile + 0.3 * rng.uniform(0.0, 1.0, n_frames))[start : start + run]
    return visible, quality


FAMILIES = {"drifting": drifting_window, "noisy": noisy_window}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--instances", type=int, default=10, help="seeded windows per family and size")
    parser.add_argument("--sizes", type=int, nargs="+", default=[50, 150, 400], help="fragments per drifting window")
    parser.add_argument("--noisy-sizes", type=int, nargs="+", default=[150], help="fragments per noisy window")
    parser.add_argument("--budget", type=float, default=0.05, help="anytime budget per window, s")
    parser.add_argument("--limit", type=float, default=120.0, help="time limit of the exact mode, s")
    parser.add_argument("--cvxpy-limit", type=float, default=20.0, help="time limit of the cvxpy baseline, s")
    parser.add_argument("--no-cvxpy", action="store_true", help="leave the cvxpy baseline out")
    args = parser.parse_args()

    warm = drifting_window(N_FRAMES, 20, 0)  # import and first-call costs out of the timings
    select_frames(*warm)
    select_frames(*noisy_window(N_FRAMES, 40, 0), mode="anytime")
    if not args.no_cvxpy:
        select_frames(*warm, solver="cvxpy")
    print(f"{N_FRAMES} frames per window, {args.instances} windows per family and size, one thread; times in ms")
    print(f"anytime budget {args.budget * 1e3:.0f} ms; exact limit {args.limit:.0f} s; cvxpy limit {args.cvxpy_limit:.0f} s")
    header = (
        f"{'family':>8} {'frags':>5} | {'any med':>7} {'max':>6} {'true gap':>8} {'cert gap':>8} | "
        f"{'exact med':>9} {'max':>7} {'limit':>5} | {'cvxpy med':>9} {'max':>8} {'limit':>5} {'true gap':>8} | "
        f"{'exact/any':>9}"
    )
    print(header)
    print("-" * len(header))
    notes = []
    runs = [("drifting", m) for m in args.sizes] + [("noisy", m) for m in args.noisy_sizes]
    for family, m in runs:
        rows: dict[str, list[float]] = {k: [] for k in ("any_t", "any_obj", "any_cert", "ex_t", "ex_obj", "cvx_t", "cvx_obj")}
        hits = {"exact": 0, "cvxpy": 0}
        methods: dict[str, int] = {}
        for seed in range(args.instances):
            visible, quality = FAMILIES[family](N_FRAMES, m, 1000 * m + seed)
            t0 = time.perf_counter()
            fast = select_frames(visible, quality, mode="anytime", time_limit_s=args.budget)
            rows["any_t"].append(time.perf_counter() - t0)
            rows["any_obj"].append(fast.objective)
            rows["any_cert"].append(fast.gap)
            methods[fast.method] = methods.get(fast.method, 0) + 1
            t0 = time.perf_counter()
            exact = select_frames(visible, quality, mode="exact", time_limit_s=args.limit)
            rows["ex_t"].append(time.perf_counter() - t0)
            rows["ex_obj"].append(exact.objective)
            hits["exact"] += exact.status == "time_limit"
            if not args.no_cvxpy:
                t0 = time.perf_counter()
                base = select_frames(visible, quality, solver="cvxpy", time_limit_s=args.cvxpy_limit)
                rows["cvx_t"].append(time.perf_counter() - t0)
                rows["cvx_obj"].append(base.objective)
                hits["cvxpy"] += base.status == "time_limit"
        r = {k: np.asarray(v) for k, v in rows.items()}
        best = np.maximum(np.maximum(r["any_obj"], r["ex_obj"]), r["cvx_obj"] if r["cvx_obj"].size else -np.inf)

        def gap(obj: np.ndarray, best: np.ndarray = best) -> float:
            return float(np.max((best - obj) / best))

        line = (
            f"{family:>8} {m:>5} | {np.median(r['any_t']) * 1e3:7.1f} {np.max(r['any_t']) * 1e3:6.1f} "
            f"{gap(r['any_obj']):8.3%} {np.max(r['any_cert']):8.3%} | "
            f"{np.median(r['ex_t']) * 1e3:9.1f} {np.max(r['ex_t']) * 1e3:7.1f} {hits['exact']:>5} | "
        )
        if r["cvx_t"].size:
            line += (
                f"{np.median(r['cvx_t']) * 1e3:9.1f} {np.max(r['cvx_t']) * 1e3:8.1f} {hits['cvxpy']:>5} "
                f"{gap(r['cvx_obj']):8.3%} | "
            )
        else:
            line += f"{'-':>9} {'-':>8} {'-':>5} {'-':>8} | "
        line += f"{np.median(r['ex_t'] / r['any_t']):8.1f}x"
        print(line, flush=True)
        notes.append(f"{family} {m}: anytime settled by " + ", ".join(f"{k} {v}" for k, v in sorted(methods.items())))
    print(
        "any: anytime mode; true gap: largest shortfall against the best known optimum; cert gap: largest gap\n"
        "the anytime mode certified; limit: runs that hit their time limit; exact/any: median time ratio."
    )
    for note in notes:
        print(note)


if __name__ == "__main__":
    main()
