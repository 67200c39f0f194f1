"""Pose estimation on the real 7-Scenes kitchen, its pose files hidden from the estimator.

For each variant (tracking only; with loop closure; the speed and accuracy presets) it prints ms
per frame of the estimator (decoding excluded), the ATE after SE(3) alignment (RMSE and max),
the relative pose error per metre of path (translation drift, %) and the loop closures. The
baseline in the same invocation is ingest with the recorded poses (ms per frame, and the ratio).

With ``--pipeline OUT`` it also runs ``daaam run`` on the kitchen twice, with the recorded poses
and on a pose-less copy, prints the stage times of both, and checks the hand-labelled objects
(``benchmarks/data/7scenes_kitchen_labels.json``, see ``eval_real.py``): found when a graph object
lies within max(0.3 m, size/2), the estimated run's graph brought into the recorded world by the
trajectory alignment.

    .venv/bin/python benchmarks/bench_poses.py [--frames 1000] [--pipeline OUT] [--out JSON]

Bundle adjustment over keyframe features is not built (the issue names it optional); there is no
row for it.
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

import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
DATA = HERE.parent.parent / "shared" / "data" / "7scenes_redkitchen_tsdf"
os.environ.setdefault("DAAAM_MODEL_DIR", str(HERE.parent.parent / "shared" / "models"))  # as `make` sets it
PRESETS = HERE.parent / "daaam_cli" / "configs"


def align(P: np.ndarray, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) minimising |R P + t − Q| (Umeyama without scale) over camera positions."""
    mp, mq = P.mean(0), Q.mean(0)
    U, _, Vt = np.linalg.svd((P - mp).T @ (Q - mq))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    return R, mq - R @ mp


def ate(est: np.ndarray, gt: np.ndarray) -> tuple[float, float]:
    R, t = align(est[:, :3, 3], gt[:, :3, 3])
    err = np.linalg.norm((R @ est[:, :3, 3].T).T + t - gt[:, :3, 3], axis=1)
    return float(np.sqrt(np.mean(err ** 2))), float(err.max())


def rpe_per_metre(est: np.ndarray, gt: np.ndarray, metres: float = 1.0) -> float:
    """Mean translation error of relative poses over ~1 m of path, as % of the path."""
    step = np.linalg.norm(np.diff(gt[:, :3, 3], axis=0), axis=1)
    path = np.concatenate([[0.0], np.cumsum(step)])
    errs = []
    for i in range(0, len(gt), 5):
        j = int(np.searchsorted(path, path[i] + metres))
        if j >= len(gt):
            break
        rel_e = np.linalg.inv(est[i]) @ est[j]
        rel_g = np.linalg.inv(gt[i]) @ gt[j]
        errs.append(np.linalg.norm(rel_e[:3, 3] - rel_g[:3, 3]) / (path[j] - path[i]))
    return 100.0 * float(np.mean(errs)) if errs else float("nan")


def load(i: int) -> tuple[np.ndarray, np.ndarray]:
    import cv2

    base = DATA / "frames" / f"frame-{i:06d}"
    rgb = cv2.cvtColor(cv2.imread(f"{base}.color.jpg"), cv2.COLOR_BGR2RGB)
    d = cv2.imread(f"{base}.depth.png", cv2.IMREAD_UNCHANGED)
    return rgb, np.where(d == 65535, 0, d).astype(np.float32) / 1000.0


def estimate(n: int, cfg: object, loop_closure: bool) -> dict:
    from daaam_cli.ingest.poses.estimator import PoseEstimator

    est = PoseEstimator(cfg, np.loadtxt(DATA / "camera-intrinsics.txt"), 640, 480,  # type: ignore[arg-type]
                        loop_closure=loop_closure)
    spent = 0.0
    for i in range(n):
        rgb, depth = load(i)
        t0 = time.perf_counter()
        est.add(rgb, depth)
        spent += time.perf_counter() - t0
    t0 = time.perf_counter()
    result = est.finish()
    spent += time.perf_counter() - t0
    gt = np.asarray([np.loadtxt(DATA / "frames" / f"frame-{i:06d}.pose.txt") for i in range(n)])
    ok = result.ok
    rmse, worst = ate(result.T_world_cam[ok], gt[ok])
    return {"ms_per_frame": 1000 * spent / n, "ate_rmse_m": rmse, "ate_max_m": worst,
            "rpe_pct_per_m": rpe_per_metre(result.T_world_cam[ok], gt[ok]),
            "loop_closures": result.loop_closures, "keyframes": result.keyframes,
            "flagged": int((~ok).sum()), "up_from": result.up_from}


def preset(name: str) -> object:
    import yaml

    from daaam_cli.ingest.poses.config import PoseEstimateConfig

    cfg = PoseEstimateConfig()
    for k, v in (yaml.safe_load((PRESETS / name).read_text())["ingest"]["estimate"] or {}).items():
        setattr(cfg, k, v)
    return cfg


def pose_less_copy(dst: Path, n: int) -> Path:
    (dst / "frames").mkdir(parents=True, exist_ok=True)
    (dst / "camera-intrinsics.txt").write_bytes((DATA / "camera-intrinsics.txt").read_bytes())
    for i in range(n):
        for ext in ("color.jpg", "depth.png"):
            link = dst / "frames" / f"frame-{i:06d}.{ext}"
            if not link.exists():
                os.symlink(DATA / "frames" / f"frame-{i:06d}.{ext}", link)
    return dst


def ingest_given_ms(n: int) -> float:
    from daaam_cli.configuration import load_config
    from daaam_cli.ingest.stage import run_ingest

    cfg = load_config()
    cfg.ingest.max_frames = n
    with tempfile.TemporaryDirectory() as tmp:
        outcome = run_ingest(DATA, Path(tmp) / "run", cfg)
    return 1000 * outcome.seconds / n


def pipeline(out: Path, n: int) -> dict:
    from eval_real import labelled_objects

    from daaam_cli.artifacts.frames import read_poses
    from daaam_cli.artifacts.scene_graph_io import load_scene_graph
    from daaam_cli.cli.main import main as daaam

    objects = labelled_objects()
    rows = {}
    for name, src in (("recorded poses", DATA), ("estimated poses", pose_less_copy(out / "kitchen_without_poses", n))):
        run = out / name.replace(" ", "_")
        t0 = time.perf_counter()
        rc = daaam(["run", str(src), "--out", str(run), "--set", f"ingest.max_frames={n}"])
        if rc:
            sys.exit(f"daaam run ({name}) failed (exit {rc})")
        wall = time.perf_counter() - t0
        stages = {k: v["seconds"] for k, v in json.loads((run / "run.json").read_text())["stages"].items()}
        graph = load_scene_graph(run / "cluster" / "scene_graph.json")
        centres = np.array([o.position_xyz for o in graph.objects], dtype=np.float64).reshape(-1, 3)
        _, T = read_poses(run / "ingest" / "frames.parquet")
        gt = np.asarray([np.loadtxt(DATA / "frames" / f"frame-{i:06d}.pose.txt") for i in range(len(T))])
        R, t = align(T[:, :3, 3], gt[:, :3, 3])
        centres = (R @ centres.T).T + t
        found = [o["name"] for o in objects
                 if len(centres) and np.linalg.norm(centres - o["position_xyz"], axis=1).min() <= o["reach_m"]]
        rows[name] = {"wall_s": wall, "stages_s": stages, "objects": len(graph.objects),
                      "labelled_found": len(found), "labelled": len(objects),
                      "missed": sorted({o["name"] for o in objects} - set(found))}
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=1000)
    ap.add_argument("--pipeline", type=Path, default=None, help="also run daaam on the kitchen, both ways, here")
    ap.add_argument("--skip-presets", action="store_true", help="only the default configuration")
    ap.add_argument("--out", type=Path, default=None, help="write every number as JSON here")
    args = ap.parse_args()
    if not DATA.is_dir():
        sys.exit(f"the 7-Scenes kitchen is not at {DATA} (see ../shared/data/INDEX.md)")
    from daaam_cli.ingest.poses.config import PoseEstimateConfig

    n = args.frames
    results: dict = {"frames": n, "ingest_given_ms_per_frame": ingest_given_ms(n)}
    variants = [("tracking only", PoseEstimateConfig(), False), ("+ loop closure (default)", PoseEstimateConfig(), True)]
    if not args.skip_presets:
        variants += [("default, all cores (threads 0)", PoseEstimateConfig(threads=0), True)]
        variants += [("speed preset", preset("poses_fast.yaml"), True),
                     ("accuracy preset", preset("poses_accurate.yaml"), True)]
    print(f"7-Scenes kitchen, {n} frames, one thread; ingest with the recorded poses: "
          f"{results['ingest_given_ms_per_frame']:.1f} ms per frame")
    print(f"{'variant':28s} {'ms/frame':>9s} {'ATE rmse':>9s} {'ATE max':>8s} {'RPE %/m':>8s} {'loops':>6s} "
          f"{'keyfr.':>6s} {'flagged':>7s}")
    for name, cfg, lc in variants:
        r = estimate(n, cfg, lc)
        results[name] = r
        print(f"{name:28s} {r['ms_per_frame']:9.1f} {100 * r['ate_rmse_m']:7.2f}cm {100 * r['ate_max_m']:6.2f}cm "
              f"{r['rpe_pct_per_m']:8.2f} {r['loop_closures']:6d} {r['keyframes']:6d} {r['flagged']:7d}")
    if args.pipeline:
        rows = pipeline(args.pipeline, n)
        results["pipeline"] = rows
        print(f"\n{'daaam run':18s} {'wall s':>7s}  stages (s)")
        for name, r in rows.items():
            st = ", ".join(f"{k} {v:.1f}" for k, v in r["stages_s"].items())
            print(f"{name:18s} {r['wall_s']:7.1f}  {st}")
            print(f"{'':18s} {r['objects']} objects; hand-labelled objects found within 0.3 m: "
                  f"{r['labelled_found']} / {r['labelled']} (missed: {', '.join(r['missed']) or 'none'})")
        given, est = rows["recorded poses"]["stages_s"], rows["estimated poses"]["stages_s"]
        slowest_other = max(v for k, v in est.items() if k != "ingest")
        print(f"ingest with estimation / slowest other stage: {est['ingest'] / slowest_other:.2f}× "
              f"(ingest with recorded poses: {given['ingest']:.1f} s)")
    if args.out:
        args.out.write_text(json.dumps(results, indent=2, default=float))


if __name__ == "__main__":
    main()
