"""A run's cameras and poses as a COLMAP model (``--format colmap``), for the 3D Gaussian
splatting / NeRF tools that start from one, written through pycolmap:

``RUN/export/colmap/`` holds ``sparse/0/{cameras,images,points3D,rigs,frames}.txt``, and unless
``export.colmap_images`` is off, ``images/`` (the colour frames, JPEG bytes as recorded) and
``depth/`` (16-bit PNG, millimetres). points3D are the background mesh's vertices (colour, no
tracks), enough to initialise a splatting run. Principal points follow COLMAP's convention (the
top-left pixel's centre is at 0.5, 0.5). Frames whose estimated pose failed are left out.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from daaam_cli.artifacts import frames as frames_artifact
from daaam_cli.artifacts.atomic import atomic_dir
from daaam_cli.artifacts.parquet_io import iter_batches
from daaam_cli.core.types import CameraIntrinsics

_EXT = {"jpeg": "jpg", "png": "png", "raw_rgb8": "png"}


def camera_params(intr: CameraIntrinsics) -> tuple[str, list[float]]:
    """COLMAP camera model and parameters for OpenCV-convention intrinsics."""
    cx, cy = intr.cx + 0.5, intr.cy + 0.5
    d = [float(x) for x in intr.distortion]
    if not any(d):
        return "PINHOLE", [intr.fx, intr.fy, cx, cy]
    if len(d) <= 4 or not any(d[4:]):
        return "OPENCV", [intr.fx, intr.fy, cx, cy, *(d + [0.0] * 4)[:4]]
    return "FULL_OPENCV", [intr.fx, intr.fy, cx, cy, *(d + [0.0] * 8)[:8]]


def _image_bytes(encoding: str, data: bytes, w: int, h: int) -> bytes:
    import cv2

    if encoding in ("jpeg", "png"):
        return data
    rgb = frames_artifact.decode_rgb(encoding, data, w, h)
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(rgb[:, :, ::-1]))
    return bytes(buf) if ok else b""


def _depth_png(encoding: str, data: bytes, unit_m: float, w: int, h: int) -> bytes:
    import cv2

    if encoding == "png16" and abs(unit_m - 1e-3) < 1e-12:
        return data
    depth = frames_artifact.decode_depth(encoding, data, unit_m, w, h)
    mm = np.clip(np.rint(depth * 1000.0), 0, 65534).astype(np.uint16)
    ok, buf = cv2.imencode(".png", mm)
    return bytes(buf) if ok else b""


def write_colmap(run_path: Path, dest: Path, every: int = 1, images: bool = True,
                 points: np.ndarray | None = None, colours: np.ndarray | None = None) -> dict[str, Any]:
    """Write the model (atomically, the whole folder); returns counts for the summary."""
    import pycolmap

    from daaam_cli.artifacts import layout

    frames_path = Path(run_path) / layout.FRAMES
    cols = ["frame_index", "T_world_cam", "fx", "fy", "cx", "cy", "width", "height", "distortion",
            "rgb_encoding", *(["rgb_bytes", "depth_encoding", "depth_unit_m", "depth_bytes"] if images else []),
            *frames_artifact._pose_columns(frames_path)]
    rec = pycolmap.Reconstruction()
    cameras: dict[tuple[Any, ...], int] = {}
    count = 0
    with atomic_dir(dest) as tmp:
        sparse = tmp / "sparse" / "0"
        sparse.mkdir(parents=True)
        if images:
            (tmp / "images").mkdir()
            (tmp / "depth").mkdir()
        for batch in iter_batches(frames_path, frames_artifact.FORMAT, frames_artifact.MAJOR, columns=cols):
            rows = batch.to_pydict()
            for i in range(batch.num_rows):
                idx = rows["frame_index"][i]
                if (rows.get("pose_ok") or [None] * batch.num_rows)[i] is False or idx % max(1, every):
                    continue
                w, h = rows["width"][i], rows["height"][i]
                intr = CameraIntrinsics(rows["fx"][i], rows["fy"][i], rows["cx"][i], rows["cy"][i], w, h,
                                        tuple(rows["distortion"][i] or ()))
                key = (intr.fx, intr.fy, intr.cx, intr.cy, w, h, intr.distortion)
                if key not in cameras:
                    model, params = camera_params(intr)
                    cameras[key] = len(cameras) + 1
                    rec.add_camera_with_trivial_rig(pycolmap.Camera(
                        model=model, width=w, height=h, params=params, camera_id=cameras[key]))
                T = np.asarray(rows["T_world_cam"][i], dtype=np.float64).reshape(4, 4)
                T_cam_world = np.linalg.inv(T)
                U, _, Vt = np.linalg.svd(T_cam_world[:3, :3])  # the nearest rotation (COLMAP keeps quaternions)
                pose = pycolmap.Rigid3d(pycolmap.Rotation3d(U @ Vt), T_cam_world[:3, 3])
                name = f"frame-{idx:06d}.{_EXT.get(rows['rgb_encoding'][i], 'png')}"
                rec.add_image_with_trivial_frame(
                    pycolmap.Image(name=name, camera_id=cameras[key], image_id=count + 1), pose)
                if images:
                    (tmp / "images" / name).write_bytes(
                        _image_bytes(rows["rgb_encoding"][i], rows["rgb_bytes"][i], w, h))
                    (tmp / "depth" / f"frame-{idx:06d}.png").write_bytes(
                        _depth_png(rows["depth_encoding"][i], rows["depth_bytes"][i], rows["depth_unit_m"][i], w, h))
                count += 1
        if points is not None:
            rgb = (np.full((len(points), 3), 128, np.uint8) if colours is None
                   else np.clip(np.asarray(colours) * 255.0, 0, 255).astype(np.uint8))
            for p, c in zip(np.asarray(points, np.float64), rgb, strict=True):
                rec.add_point3D(p, pycolmap.Track(), c)
        rec.write_text(str(sparse))
    return {"images": count, "cameras": len(cameras), "points3D": 0 if points is None else len(points),
            "with_images": images}
