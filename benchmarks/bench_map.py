"""Map-stage throughput at 640×480: per-sub-stage milliseconds per frame and frames/s overall.

Two inputs, each ingested into a temporary run directory first (not timed):

- ``sim``: a ``daaam sim`` recording (preset small, 640×480, ``--sim-duration`` seconds at 10 Hz);
- ``7scenes``: the first ``--frames`` frames of ../shared/data/7scenes_redkitchen_tsdf
  (skipped with a message when absent).

For each, in the same process and on the same frames:

- decode (the baseline): iterating ``artifacts.frames.iter_frames`` over ``frames.parquet``,
  i.e. decoding every colour and depth image — what any consumer of the frames pays;
- map: ``mapping.stage.run_map`` with the default configuration (geometric segmenter):
  decode, segment, track, lift, integrate, then places and writing ``RUN/map/``. The
  sub-stage times are ``MapStep.timings_ms`` as the stage records them in
  ``map/summary.json`` (median and mean ms per frame; ``places`` runs once at the end and is
  also shown spread over the frames).

Prints map frames/s, decode frames/s and their ratio. Target for the default configuration:
≥ 10 frames/s on this 2-core machine. Usage: ``python benchmarks/bench_map.py [--frames 150]
[--sim-duration 10] [--segmenter geometric]``; about 2 minutes.
"""

from __future__ import annotations

import os

# One thread per library, before numpy / open3d / cv2 are imported (threaded BLAS and OpenMP
# were several times slower under load on 2 cores).
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import contextlib  # noqa: E402
import io  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
SEVEN_SCENES = REPO.parent / "shared" / "data" / "7scenes_redkitchen_tsdf"
TARGET_FPS = 10.0
from daaam_cli.mapping.pipeline import SUBSTAGES  # noqa: E402


def cli(*args: object) -> None:
    """Run a daaam command quietly; raise with its message when it fails."""
    from daaam_cli.cli.main import main

    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in args])
    if rc != 0:
        raise SystemExit(f"daaam {' '.join(map(str, args))} failed: {err.getvalue().strip()}")


def decode_seconds(frames_path: Path) -> tuple[int, float, str]:
    """(frames, seconds, "W×H") of decoding every frame of ``frames.parquet``."""
    from daaam_cli.artifacts.frames import iter_frames

    t0 = time.perf_counter()
    n, size = 0, ""
    for frame in iter_frames(frames_path):
        n += 1
        size = f"{frame.depth_m.shape[1]}×{frame.depth_m.shape[0]}"
    return n, time.perf_counter() - t0, size


def bench_input(name: str, run: Path, segmenter: str) -> dict:
    from daaam_cli.artifacts import layout
    from daaam_cli.configuration import load_config
    from daaam_cli.mapping.stage import run_map

    cfg = load_config()
    cfg.map.segmenter.name = segmenter
    decode_seconds(run / layout.FRAMES)  # warm the page cache and the decoders
    n, t_decode, size = decode_seconds(run / layout.FRAMES)
    t0 = time.perf_counter()
    run_map(run, cfg, force=True)
    t_map = time.perf_counter() - t0
    summary = json.loads((run / layout.MAP_SUMMARY).read_text())
    frames = int(summary["frames"])
    sub = {}
    for stage in SUBSTAGES:
        t = summary["timings"].get(stage, {"median_ms": 0.0, "total_s": 0.0})
        sub[stage] = {"median_ms": t["median_ms"], "mean_ms": 1e3 * t["total_s"] / max(frames, 1),
                      "total_s": t["total_s"]}
    accounted = sum(v["total_s"] for v in sub.values())
    return {"input": name, "frames": frames, "decode_fps": n / t_decode, "map_s": t_map, "map_fps": frames / t_map,
            "substages": sub, "other_s": t_map - accounted, "fragments": summary["fragments"],
            "places": summary["places"], "image": size}


def print_result(r: dict) -> None:
    print(f"\n{r['input']}: {r['frames']} frames {r['image']}, {r['fragments']} fragments, {r['places']} places")
    print(f"  {'sub-stage':<12}{'median ms/frame':>17}{'mean ms/frame':>15}{'total s':>10}")
    for stage, v in r["substages"].items():
        note = "  (once, at the end; mean = spread over the frames)" if stage in ("finalize", "places") else ""
        print(f"  {stage:<12}{v['median_ms']:>17.1f}{v['mean_ms']:>15.1f}{v['total_s']:>10.2f}{note}")
    print(f"  {'other':<12}{'':>17}{1e3 * r['other_s'] / r['frames']:>15.1f}{r['other_s']:>10.2f}"
          "  (decode, mesh extraction, writing map/)")
    verdict = "meets" if r["map_fps"] >= TARGET_FPS else "BELOW"
    print(f"  map {r['map_fps']:.2f} frames/s ({r['map_s']:.1f} s) | decode {r['decode_fps']:.1f} frames/s | "
          f"map / decode = {r['map_fps'] / r['decode_fps']:.3f} | target >= {TARGET_FPS:g} frames/s: {verdict}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--frames", type=int, default=150, help="7-Scenes frames to map.")
    parser.add_argument("--sim-duration", type=float, default=10.0, help="Length of the sim recording, seconds.")
    parser.add_argument("--segmenter", default="geometric", help="Map segmenter (default: the default, geometric).")
    parser.add_argument("--json", type=Path, default=None, help="Also write the numbers as JSON here.")
    args = parser.parse_args()

    import numpy as np
    import open3d as o3d

    print(f"numpy {np.__version__}, open3d {o3d.__version__}, {os.cpu_count()} CPUs, "
          f"OMP_NUM_THREADS={os.environ['OMP_NUM_THREADS']}, segmenter {args.segmenter}; "
          f"load average {os.getloadavg()[0]:.2f}")
    results = []
    with tempfile.TemporaryDirectory(prefix="daaam-bench-map-") as tmp:
        tmp_path = Path(tmp)
        t0 = time.perf_counter()
        cli("sim", "--out", tmp_path / "sim", "--seed", 1, "--preset", "small", "--duration", args.sim_duration,
            "--width", 640, "--height", 480)
        cli("ingest", tmp_path / "sim" / "recording.mcap", "--out", tmp_path / "sim_run")
        print(f"sim recording: {args.sim_duration:g} s at 10 Hz, 640×480, simulated + ingested in "
              f"{time.perf_counter() - t0:.1f} s (not timed)")
        r = bench_input("sim (small preset, seed 1)", tmp_path / "sim_run", args.segmenter)
        results.append(r)
        print_result(r)
        if (SEVEN_SCENES / "frames").is_dir():
            cli("ingest", SEVEN_SCENES, "--out", tmp_path / "7s_run", "--max-frames", args.frames)
            r = bench_input(f"7-Scenes redkitchen, first {args.frames} frames", tmp_path / "7s_run", args.segmenter)
            results.append(r)
            print_result(r)
        else:
            print(f"\n7-Scenes skipped: frames not found at {SEVEN_SCENES} (expected ../shared/data)")
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
