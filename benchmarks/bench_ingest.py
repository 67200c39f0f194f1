"""Ingest throughput on an RGB-D bag against the time to merely decode the same images with cv2.

Builds (in a temporary folder) a plain ROS 2 MCAP file from N real 7-Scenes frames:
``sensor_msgs/CompressedImage`` JPEG colour, raw ``16UC1`` depth, CameraInfo, /tf + /tf_static.
Then times, in the same process:

- decode: ``cv2.imdecode`` of every JPEG plus turning every depth array into metres
  (what any consumer of the images must do at least);
- ingest: :func:`daaam_cli.ingest.stage.run_ingest` on the bag (read, pair, pose lookup,
  write ``frames.parquet``).

Target: ingest ≥ 0.5 × decode throughput. Usage: ``python benchmarks/bench_ingest.py [N] [--strict]``
(``--strict``: exit 1 below the target; the ratio depends on a free second core, see the CPU line).
"""

from __future__ import annotations

import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))  # the bag writers live with the tests
sys.path.insert(0, str(REPO))

TARGET_RATIO = 0.5


def main(n: int = 300, repeats: int = 3, strict: bool = False) -> int:
    import bagfactory as bf
    import cv2

    from daaam_cli.configuration import load_config
    from daaam_cli.ingest.stage import run_ingest

    cv2.setNumThreads(1)
    if not (bf.SEVEN_SCENES / "frames").is_dir():
        print(f"skipped: 7-Scenes frames not found at {bf.SEVEN_SCENES} (expected ../shared/data)")
        return 0
    available = len(list((bf.SEVEN_SCENES / "frames").glob("frame-*.color.jpg")))
    n = min(n, available)
    frames = bf.load_7scenes(n)
    with tempfile.TemporaryDirectory(prefix="daaam-bench-") as tmp:
        bag = Path(tmp) / "bench.mcap"
        t0 = time.perf_counter()
        bf.write_bag(bag, frames, bf.BagSpec(storage="mcap_file", rgb="jpeg", depth="16UC1", pose="tf"))
        t_write = time.perf_counter() - t0
        size_mb = bag.stat().st_size / 1e6

        # Warm the page cache and the lazy imports once, so neither side pays for them.
        _decode(frames, 0, min(n, 10))
        _warm_imports()
        cfg = load_config()
        # Alternate the two measurements and keep the best of each: the machine is shared,
        # and the best time is the least disturbed estimate of the work itself.
        t_decode = t_ingest = cpu_decode = cpu_ingest = float("inf")
        for rep in range(repeats):
            t0, c0 = time.perf_counter(), time.process_time()
            _decode(frames, 0, n)
            t_decode = min(t_decode, time.perf_counter() - t0)
            cpu_decode = min(cpu_decode, time.process_time() - c0)
            t0, c0 = time.perf_counter(), time.process_time()
            outcome = run_ingest(bag, Path(tmp) / f"run{rep}", cfg)
            t_ingest = min(t_ingest, time.perf_counter() - t0)
            cpu_ingest = min(cpu_ingest, time.process_time() - c0)
            shutil.rmtree(Path(tmp) / f"run{rep}")
            got = outcome.result["frames"]
            if got != n:
                print(f"FAIL: ingest wrote {got} frames, expected {n}")
                return 1

    fps_decode = n / t_decode
    fps_ingest = n / t_ingest
    ratio = fps_ingest / fps_decode
    print(f"bag: {n} frames 640x480, JPEG colour + raw 16UC1 depth, {size_mb:.0f} MB MCAP (written in {t_write:.1f} s)")
    print(f"decode (cv2.imdecode JPEG + depth to metres): {fps_decode:7.1f} frames/s  ({t_decode * 1e3 / n:.2f} ms/frame)")
    print(f"ingest (run_ingest → frames.parquet):         {fps_ingest:7.1f} frames/s  ({t_ingest * 1e3 / n:.2f} ms/frame)")
    print(f"CPU time (all threads): decode {cpu_decode * 1e3 / n:.2f} ms/frame, ingest {cpu_ingest * 1e3 / n:.2f} "
          f"ms/frame (reading runs in a second thread, so ingest wall time needs a free core to beat its CPU time)")
    verdict = "ok" if ratio >= TARGET_RATIO else "BELOW TARGET"
    print(f"ratio ingest/decode: {ratio:.2f} (target ≥ {TARGET_RATIO}) {verdict}  [best of {repeats}]")
    return 1 if strict and ratio < TARGET_RATIO else 0


def _warm_imports() -> None:
    """Import what ingest imports lazily (pyarrow, rosbags), as the decode side has cv2 loaded."""
    import pyarrow.parquet  # noqa: F401
    import rosbags.highlevel  # noqa: F401


def _decode(frames: object, start: int, stop: int) -> None:
    import cv2
    import numpy as np

    for i in range(start, stop):
        bgr = cv2.imdecode(np.frombuffer(frames.color_jpeg[i], np.uint8), cv2.IMREAD_COLOR)  # type: ignore[attr-defined]
        assert bgr is not None
        depth_m = frames.depth_mm[i].astype(np.float32) * np.float32(1e-3)  # type: ignore[attr-defined]
        assert depth_m.shape == bgr.shape[:2]


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("frames", nargs="?", type=int, default=300)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--strict", action="store_true", help="exit 1 when the ratio is below the target")
    args = parser.parse_args()
    sys.exit(main(args.frames, args.repeats, args.strict))
