"""What the object detector costs: per frame, in describe, and in map (ratios within one run).

On the first ``--frames`` frames of ../shared/data/7scenes_redkitchen_tsdf (640×480), in one process:

1. **detector**: ``YoloxDetector.detect`` (BGR conversion, letterbox, forward, decode, NMS) against a bare
   ``cv2.dnn`` forward pass of the same prepared blob — ms per frame and the ratio;
2. **map**: ``run_map`` frames/s with ``map.detector.every_n_frames`` at 0 (off), 3 and 1, against off;
3. **describe**: ``run_describe`` seconds with the detector (default) and without
   (``describe.detector.backend=none``), on the map of step 2's default run.

Needs the weights (``daaam models path yolox-nano``; the Makefile points DAAAM_MODEL_DIR at
../shared/models). Usage: ``python benchmarks/bench_detector.py [--frames 300]``; about 4 minutes.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault("HF_HUB_OFFLINE", "1")

import argparse  # noqa: E402
import contextlib  # noqa: E402
import io  # noqa: E402
import shutil  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
SEVEN_SCENES = REPO.parent / "shared" / "data" / "7scenes_redkitchen_tsdf"
os.environ.setdefault("DAAAM_MODEL_DIR", str(REPO.parent / "shared" / "models"))


def detector_ms(frames: int) -> tuple[float, float]:
    """(detect ms, bare forward ms) per frame, medians over ``frames`` real frames."""
    import cv2

    from daaam_cli.models.config import DetectorConfig
    from daaam_cli.models.registry import make_detector
    from daaam_cli.models.yolox_detector import letterbox

    cv2.setNumThreads(1)
    det = make_detector(DetectorConfig())
    images = [cv2.cvtColor(cv2.imread(str(SEVEN_SCENES / "frames" / f"frame-{i:06d}.color.jpg")), cv2.COLOR_BGR2RGB)
              for i in range(0, frames, max(1, frames // 30))]
    net = cv2.dnn.readNetFromONNX(str(det.path))
    blobs = [letterbox(cv2.cvtColor(im, cv2.COLOR_RGB2BGR), 416)[0] for im in images]
    for _ in range(2):  # warm both
        det.detect(images[0])
        net.setInput(blobs[0])
        net.forward()
    full, bare = [], []
    for im, blob in zip(images, blobs, strict=True):
        t = time.perf_counter()
        det.detect(im)
        full.append(time.perf_counter() - t)
        t = time.perf_counter()
        net.setInput(blob)
        net.forward()
        bare.append(time.perf_counter() - t)
    return 1e3 * float(np.median(full)), 1e3 * float(np.median(bare))


def quiet(fn, *args, **kwargs):  # type: ignore[no-untyped-def]
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        return fn(*args, **kwargs)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=300)
    args = ap.parse_args()
    if not SEVEN_SCENES.is_dir():
        sys.exit(f"the 7-Scenes kitchen is not at {SEVEN_SCENES}")
    from daaam_cli.configuration import load_config
    from daaam_cli.describe.stage import run_describe
    from daaam_cli.ingest.stage import run_ingest
    from daaam_cli.mapping.stage import run_map

    det, bare = detector_ms(args.frames)
    print(f"\ndetector on 640x480 frames: {det:.1f} ms/frame, bare cv2.dnn forward {bare:.1f} ms "
          f"(ratio {det / bare:.2f}; the rest is letterbox, decode and NMS)")

    with tempfile.TemporaryDirectory(prefix="daaam_bench_det_") as tmp:
        base = Path(tmp) / "ingested"
        quiet(run_ingest, SEVEN_SCENES, base, load_config(overrides=[f"ingest.max_frames={args.frames}"]))
        fps = {}
        runs = {}
        for n in (0, 3, 1):
            run = Path(tmp) / f"every{n}"
            shutil.copytree(base, run)
            cfg = load_config(overrides=[f"ingest.max_frames={args.frames}", f"map.detector.every_n_frames={n}"])
            t = time.perf_counter()
            quiet(run_map, run, cfg, force=True)
            fps[n] = args.frames / (time.perf_counter() - t)
            runs[n] = run
        print(f"map on {args.frames} frames: " + ", ".join(
            f"every_n_frames={n}: {fps[n]:.2f} frames/s ({fps[n] / fps[0]:.2f}x of off)" for n in (0, 3, 1)))
        times = {}
        # warm-up (untimed): the first describe in a process loads torch and the text model
        quiet(run_describe, runs[0], load_config(overrides=[f"ingest.max_frames={args.frames}"]), force=True)
        for name, sets in (("with detector", []), ("without", ["describe.detector.backend=none"])):
            cfg = load_config(overrides=[f"ingest.max_frames={args.frames}", *sets])
            t = time.perf_counter()
            quiet(run_describe, runs[0], cfg, force=True)
            times[name] = time.perf_counter() - t
        print(f"describe: {times['with detector']:.1f} s with the detector, {times['without']:.1f} s without "
              f"(ratio {times['with detector'] / times['without']:.2f})")


if __name__ == "__main__":
    main()
