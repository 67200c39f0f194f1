"""Object names on a real recording: the 7-Scenes kitchen against a hand-labelled object list.

For every object of ``benchmarks/data/7scenes_kitchen_labels.json`` (clicked pixels back-projected
with the recorded depth and pose, a COCO class, a plain-language query) and every run given:

- **found**: a graph object's centre lies within max(0.3 m, size_m / 2) of the labelled position;
- **class ok**: one of those objects has the label's COCO class as its ``class_name``;
- **top-1 / top-5**: ``daaam search`` with the label's query returns one of those objects first /
  among the first five;
- **detector sees it**: in how many of the frames (every ``--stride``-th) where the labelled point
  is in view and not hidden, the detector reports the label's class in a box around it. The
  target of the issue is counted over the objects the detector sees at least once.

It also prints the objects exported and how many graph objects lie at each labelled object.

    .venv/bin/python benchmarks/eval_real.py RUN [RUN ...] [--names before,after]
    .venv/bin/python benchmarks/eval_real.py --pipeline OUT   # runs daaam on the kitchen with the detector
                                                              # off and on, then scores both
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault("HF_HUB_OFFLINE", "1")

import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
LABELS = HERE / "data" / "7scenes_kitchen_labels.json"
DATA = HERE.parent.parent / "shared" / "data" / "7scenes_redkitchen_tsdf"
MODELS = HERE.parent.parent / "shared" / "models"


def _depth_at(depth_mm: np.ndarray, u: int, v: int) -> float | None:
    for r in (3, 6, 12):
        patch = depth_mm[max(v - r, 0):v + r + 1, max(u - r, 0):u + r + 1].ravel()
        patch = patch[(patch > 0) & (patch < 65535)]
        if patch.size:
            return float(np.median(patch)) / 1000.0
    return None


def _frame(i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(RGB, depth in mm, T_world_cam) of 7-Scenes frame ``i``."""
    import cv2

    base = DATA / "frames" / f"frame-{i:06d}"
    bgr = cv2.imread(f"{base}.color.jpg")
    depth = cv2.imread(f"{base}.depth.png", cv2.IMREAD_UNCHANGED)
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), depth, np.loadtxt(f"{base}.pose.txt")


def labelled_objects() -> list[dict]:
    """The labels with their world positions (mean of the clicks' back-projections)."""
    K = np.loadtxt(DATA / "camera-intrinsics.txt")
    objects = json.loads(LABELS.read_text())["objects"]
    for obj in objects:
        points = []
        for i, u, v in obj["clicks"]:
            _, depth, T = _frame(i)
            z = _depth_at(depth, u, v)
            if z is None:
                sys.exit(f"{LABELS}: '{obj['name']}': no depth near pixel ({u}, {v}) of frame {i}")
            p_cam = np.array([(u - K[0, 2]) * z / K[0, 0], (v - K[1, 2]) * z / K[1, 1], z, 1.0])
            points.append((T @ p_cam)[:3])
        obj["position_xyz"] = np.mean(points, axis=0)
        obj["reach_m"] = max(0.3, obj["size_m"] / 2)
    return objects


def detector_views(objects: list[dict], stride: int) -> None:
    """obj["views"], obj["detected"]: frames where the point is in view and where the detector
    reports the object's class in a box around it."""
    from daaam_cli.models.config import DetectorConfig
    from daaam_cli.models.registry import make_detector

    os.environ.setdefault("DAAAM_MODEL_DIR", str(MODELS))
    detector = make_detector(DetectorConfig())
    K = np.loadtxt(DATA / "camera-intrinsics.txt")
    n = len(list((DATA / "frames").glob("frame-*.pose.txt")))
    for obj in objects:
        obj["views"], obj["detected"] = 0, 0
    for i in range(0, n, stride):
        rgb, depth, T = _frame(i)
        dets = None
        T_cam_world = np.linalg.inv(T)
        for obj in objects:
            p = T_cam_world[:3, :3] @ obj["position_xyz"] + T_cam_world[:3, 3]
            if p[2] <= 0.1:
                continue
            u, v = K[0, 0] * p[0] / p[2] + K[0, 2], K[1, 1] * p[1] / p[2] + K[1, 2]
            if not (0 <= u < rgb.shape[1] and 0 <= v < rgb.shape[0]):
                continue
            z = _depth_at(depth, int(u), int(v))
            if z is not None and z < p[2] - 0.25:  # something nearer hides it
                continue
            obj["views"] += 1
            if obj["coco"] is None:
                continue
            if dets is None:
                dets = detector.detect(rgb)
            m = 8
            for box, name in zip(dets.boxes_xyxy, dets.names(), strict=True):
                if name == obj["coco"] and box[0] - m <= u <= box[2] + m and box[1] - m <= v <= box[3] + m:
                    obj["detected"] += 1
                    break


def score_run(run: Path, objects: list[dict]) -> dict:
    from daaam_cli.artifacts.scene_graph_io import load_scene_graph
    from daaam_cli.query import tools
    from daaam_cli.query.embedding import query_embedder

    graph_path = run / "cluster" / "scene_graph.json"
    graph = load_scene_graph(graph_path)
    embed = query_embedder(graph)
    index = tools.FeatureIndex(graph.objects)
    centres = np.array([o.position_xyz for o in graph.objects], dtype=np.float64).reshape(-1, 3)
    rows = []
    for obj in objects:
        d = np.linalg.norm(centres - obj["position_xyz"], axis=1)
        near = {graph.objects[k].id for k in np.flatnonzero(d <= obj["reach_m"])}
        classes = sorted({graph.objects[k].class_name or "-" for k in np.flatnonzero(d <= obj["reach_m"])})
        hits = [h["id"] for h in tools.semantic_search(graph, obj["query"], embed, top_k=5, index=index)]
        nearest = graph.objects[int(np.argmin(d))] if len(d) else None
        rows.append({
            "name": obj["name"], "coco": obj["coco"], "found": bool(near),
            "class_ok": obj["coco"] is not None and any(
                graph.objects[k].class_name == obj["coco"] for k in np.flatnonzero(d <= obj["reach_m"])),
            "top1": bool(hits) and hits[0] in near, "top5": any(h in near for h in hits),
            "nodes": len(near), "classes": classes,
            "nearest": None if nearest is None else f"{nearest.id}: {nearest.description[:70]}",
            "top1_text": next((o.description[:60] for o in graph.objects if hits and o.id == hits[0]), ""),
        })
    return {"run": str(run), "objects_exported": len(graph.objects),
            "objects_with_class": sum(1 for o in graph.objects if o.class_name), "rows": rows}


def run_pipeline(out: Path) -> list[Path]:
    from daaam_cli.cli.main import main as daaam

    os.environ.setdefault("DAAAM_MODEL_DIR", str(MODELS))
    runs = []
    for name, extra in (("no_detector", ["--set", "describe.detector.backend=none"]), ("detector", [])):
        run = out / name
        rc = daaam(["run", str(DATA), "--out", str(run), *extra])
        if rc:
            sys.exit(f"daaam run ({name}) failed (exit {rc})")
        runs.append(run)
    return runs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="*", type=Path, help="run folders of `daaam run` on the 7-Scenes kitchen")
    ap.add_argument("--names", default=None, help="comma-separated names of the runs for the table")
    ap.add_argument("--pipeline", type=Path, default=None, help="run daaam (detector off, on) into this folder first")
    ap.add_argument("--stride", type=int, default=10, help="check the detector on every N-th frame")
    ap.add_argument("--out", type=Path, default=None, help="write every number as JSON here")
    args = ap.parse_args()
    if not DATA.is_dir():
        sys.exit(f"the 7-Scenes kitchen is not at {DATA} (see ../shared/data/INDEX.md)")
    runs = list(args.runs) + (run_pipeline(args.pipeline) if args.pipeline else [])
    if not runs:
        ap.error("give run folders or --pipeline OUT")
    names = args.names.split(",") if args.names else [r.name for r in runs]
    objects = labelled_objects()
    detector_views(objects, args.stride)
    results = [score_run(r, objects) for r in runs]

    print(f"\n{len(objects)} hand-labelled objects in the 7-Scenes kitchen · detector checked on every "
          f"{args.stride}th frame")
    print(f"{'object':36s} {'class':>12s} {'views':>5s} {'det':>4s}  " + "  ".join(f"{n[:18]:>18s}" for n in names))
    for k, obj in enumerate(objects):
        cells = []
        for res in results:
            r = res["rows"][k]
            flags = ("F" if r["found"] else "-") + ("C" if r["class_ok"] else "-") + (
                "1" if r["top1"] else "-") + ("5" if r["top5"] else "-")
            cells.append(f"{flags} n={r['nodes']}".rjust(18))
        print(f"{obj['name'][:36]:36s} {str(obj['coco']):>12s} {obj['views']:5d} {obj['detected']:4d}  "
              + "  ".join(cells))
    print("  (F found · C class correct · 1 top-1 · 5 top-5 · n graph objects at the object)")
    seen = [k for k, o in enumerate(objects) if o["coco"] and o["detected"] > 0]
    never = [o["name"] for o in objects if o["coco"] and o["detected"] == 0]
    print(f"\n{'run':18s} {'objects':>8s} {'w/ class':>8s} {'found':>7s} {'class ok':>9s} {'top1':>6s} {'top5':>6s}"
          f" {'nodes/obj':>9s} | seen by detector ({len(seen)}): {'found':>6s} {'class':>6s} {'top5':>6s}")
    summary = []
    for name, res in zip(names, results, strict=True):
        rows = res["rows"]
        n = len(rows)
        found = [r for r in rows if r["found"]]

        def share(sel: list[int], key: str, rows: list = rows) -> float:
            return sum(rows[k][key] for k in sel) / len(sel) if sel else float("nan")
        line = {"run": name, "objects": res["objects_exported"], "with_class": res["objects_with_class"],
                "found": len(found) / n, "class_ok": sum(r["class_ok"] for r in rows) / n,
                "top1": sum(r["top1"] for r in rows) / n, "top5": sum(r["top5"] for r in rows) / n,
                "nodes_per_found": float(np.mean([r["nodes"] for r in found])) if found else float("nan"),
                "seen_found": share(seen, "found"), "seen_class_ok": share(seen, "class_ok"),
                "seen_top5": share(seen, "top5")}
        summary.append(line)
        print(f"{name[:18]:18s} {line['objects']:8d} {line['with_class']:8d} {line['found']:7.0%} {line['class_ok']:9.0%}"
              f" {line['top1']:6.0%} {line['top5']:6.0%} {line['nodes_per_found']:9.2f} |"
              f" {'':>22s}{line['seen_found']:6.0%} {line['seen_class_ok']:6.0%} {line['seen_top5']:6.0%}")
    print(f"\nnever reported by the detector in its views: {', '.join(never) or 'none'}")
    if args.out:
        args.out.write_text(json.dumps({"objects": [{k: (v.tolist() if isinstance(v, np.ndarray) else v)
                                                     for k, v in o.items()} for o in objects],
                                        "runs": results, "summary": summary}, indent=1))


if __name__ == "__main__":
    main()
