"""A 3D picture of the scene (``scene_graph_3d.png``), rendered on the CPU: no display, no GPU.

open3d's ``RaycastingScene`` casts one ray per pixel into the background mesh from a three-quarter
view above the scene; each hit takes its triangle's vertex colours (barycentric) under a soft
directional light. Object boxes, the camera's path and the places are drawn over it with the
mesh's depth as an occlusion test, and the most observed objects get labels that do not overlap.
It shows the same scene as the Rerun and Foxglove files, at the end of the recording.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from daaam_cli.artifacts.atomic import atomic_path
from daaam_cli.core.geometry import box_corners, horizontal_basis
from daaam_cli.errors import ArtifactError
from daaam_cli.export.scene import ObjectView, SceneView

_EDGES = [(0, 1), (0, 2), (1, 3), (2, 3), (4, 5), (4, 6), (5, 7), (6, 7), (0, 4), (1, 5), (2, 6), (3, 7)]


class Camera:
    """A pinhole looking from ``eye`` at ``target``; OpenCV axes (x right, y down, z forward)."""

    def __init__(self, eye: np.ndarray, target: np.ndarray, up: np.ndarray, width: int, height: int,
                 fov_deg: float = 55.0):
        f = target - eye
        f /= np.linalg.norm(f)
        right = np.cross(f, up)
        right /= np.linalg.norm(right)
        down = np.cross(f, right)
        self.R_cam_world = np.stack([right, down, f])
        self.eye = np.asarray(eye, np.float64)
        focal = width / (2 * np.tan(np.radians(fov_deg) / 2))
        self.K = np.array([[focal, 0, width / 2], [0, focal, height / 2], [0, 0, 1.0]])
        self.width, self.height = width, height

    @property
    def T_cam_world(self) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = self.R_cam_world
        T[:3, 3] = -self.R_cam_world @ self.eye
        return T

    def project(self, xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 2) pixel coordinates and (N,) depths along the optical axis."""
        cam = (np.asarray(xyz, np.float64).reshape(-1, 3) - self.eye) @ self.R_cam_world.T
        z = cam[:, 2]
        uv = (cam @ self.K.T)[:, :2] / np.maximum(z, 1e-9)[:, None]
        return uv, z


def view_camera(view: SceneView, width: int, height: int) -> Camera:
    """A three-quarter view from above that holds the mesh (else the objects and places)."""
    pts = view.mesh_xyz if view.mesh_xyz is not None and len(view.mesh_xyz) else np.concatenate(
        [np.asarray([o.center_xyz for o in view.objects]).reshape(-1, 3), view.place_xyz.reshape(-1, 3),
         view.T_world_cam[:, :3, 3].reshape(-1, 3)])
    if not len(pts):
        raise ArtifactError("nothing to render: the run has no background mesh, objects or places")
    lo, hi = np.percentile(pts, 1, axis=0), np.percentile(pts, 99, axis=0)
    center = (lo + hi) / 2
    radius = max(float(np.linalg.norm(hi - lo)) / 2, 0.5)
    up = np.asarray(view.up_world, np.float64) / np.linalg.norm(view.up_world)
    e1, e2 = horizontal_basis(up)
    away = -(0.8 * e1 + 0.6 * e2)
    if len(view.T_world_cam):
        # look from the side the recording's camera saw the scene from (its surfaces face that way)
        side = view.T_world_cam[:, :3, 3].mean(axis=0) - center
        side -= (side @ up) * up
        if np.linalg.norm(side) > 0.25 * radius:
            away = side / np.linalg.norm(side)
    eye = center + away * 1.45 * radius + up * 1.25 * radius
    return Camera(eye, center - up * 0.15 * radius, up, width, height)


def _shade_mesh(view: SceneView, cam: Camera) -> tuple[np.ndarray, np.ndarray]:
    """(H, W, 3) uint8 colours and (H, W) depth (inf where no mesh) of the background mesh."""
    import open3d as o3d

    h, w = cam.height, cam.width
    image = np.empty((h, w, 3), np.float64)
    image[:] = np.linspace(250, 228, h)[:, None, None]  # a light grey backdrop
    depth = np.full((h, w), np.inf)
    if view.mesh_xyz is None or not len(view.mesh_triangles):
        return image.astype(np.uint8), depth
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(view.mesh_xyz.astype(np.float32)),
                        o3d.core.Tensor(view.mesh_triangles.astype(np.uint32)))
    rays = o3d.t.geometry.RaycastingScene.create_rays_pinhole(
        o3d.core.Tensor(cam.K), o3d.core.Tensor(cam.T_cam_world), w, h)
    hit = scene.cast_rays(rays)
    t = hit["t_hit"].numpy()
    ok = np.isfinite(t)
    dirs = rays.numpy()[..., 3:]
    prim = hit["primitive_ids"].numpy()[ok].astype(np.int64)
    uv = hit["primitive_uvs"].numpy()[ok]
    normals = hit["primitive_normals"].numpy()[ok]
    tri = view.mesh_triangles[prim]
    rgb = view.mesh_rgb.astype(np.float64)
    colour = (rgb[tri[:, 0]] * (1 - uv[:, :1] - uv[:, 1:]) + rgb[tri[:, 1]] * uv[:, :1] + rgb[tri[:, 2]] * uv[:, 1:])
    light = np.asarray(view.up_world, np.float64) * 0.75 - cam.R_cam_world[2] * 0.65
    light /= np.linalg.norm(light)
    shade = 0.5 + 0.5 * np.abs(normals @ light)
    image[ok] = np.clip(colour * shade[:, None], 0, 255)
    depth[ok] = (t[ok][:, None] * dirs[ok]) @ cam.R_cam_world[2]
    return image.astype(np.uint8), depth


def _visible(uv: np.ndarray, z: np.ndarray, depth: np.ndarray, slack_m: float = 0.05) -> np.ndarray:
    h, w = depth.shape
    px = np.round(uv).astype(np.int64)
    inside = (z > 0.05) & (px[:, 0] >= 0) & (px[:, 0] < w) & (px[:, 1] >= 0) & (px[:, 1] < h)
    vis = np.zeros(len(z), bool)
    idx = np.flatnonzero(inside)
    vis[idx] = z[idx] <= depth[px[idx, 1], px[idx, 0]] + slack_m
    return vis


def _polyline(img: np.ndarray, cam: Camera, depth: np.ndarray, xyz: np.ndarray, colour: tuple[int, int, int],
              thickness: int, samples_per_m: float = 60.0) -> None:
    """A 3D polyline, drawn where the mesh does not hide it."""
    import cv2

    for a, b in zip(xyz[:-1], xyz[1:], strict=True):
        n = max(2, int(np.linalg.norm(b - a) * samples_per_m))
        pts = a + (b - a) * np.linspace(0, 1, n)[:, None]
        uv, z = cam.project(pts)
        vis = _visible(uv, z, depth)
        for k in range(n - 1):
            if vis[k] and vis[k + 1]:
                p0, p1 = np.round(uv[k]).astype(int), np.round(uv[k + 1]).astype(int)
                cv2.line(img, tuple(map(int, p0)), tuple(map(int, p1)), colour, thickness, cv2.LINE_AA)


def render_scene(view: SceneView, width: int = 1280, height: int = 800, max_labels: int = 25) -> np.ndarray:
    """The scene as an (H, W, 3) RGB image."""
    import cv2

    cam = view_camera(view, width, height)
    img, depth = _shade_mesh(view, cam)
    img = np.ascontiguousarray(img)
    if len(view.T_world_cam) > 1:
        _polyline(img, cam, depth, view.T_world_cam[:, :3, 3], (214, 39, 40), 2)
    for (a, b) in view.edges_xyz:
        _polyline(img, cam, depth, np.stack([a, b]), (120, 120, 120), 1)
    if len(view.place_xyz):
        uv, z = cam.project(view.place_xyz)
        for p, c, v in zip(uv, view.place_rgb, _visible(uv, z, depth), strict=True):
            if v:
                cv2.circle(img, tuple(int(x) for x in np.round(p)), 5, tuple(int(x) for x in c), -1, cv2.LINE_AA)
    ranked = sorted(view.objects, key=lambda o: (-o.num_observations, o.id))
    for rank, o in enumerate(ranked):
        corners = box_corners(o.center_xyz - o.half_size_xyz, o.center_xyz + o.half_size_xyz)
        colour = tuple(int(c) for c in o.color_rgb)
        for i, j in _EDGES:  # the most observed objects' boxes bold, the rest thin
            _polyline(img, cam, depth, corners[[i, j]], colour, 2 if rank < max_labels else 1, samples_per_m=120.0)
    _labels(img, cam, depth, ranked, view.up_world, max_labels)
    return img


def _labels(img: np.ndarray, cam: Camera, depth: np.ndarray, ranked: list[ObjectView], up_world: np.ndarray,
            max_labels: int) -> None:
    """The most observed visible objects' labels above their boxes, none over another."""
    import cv2

    up = np.asarray(up_world, np.float64) / np.linalg.norm(up_world)
    taken: list[tuple[int, int, int, int]] = []
    placed = 0
    for o in ranked:
        if placed >= max_labels:
            break
        top = o.center_xyz + up * float(np.abs(o.half_size_xyz) @ np.abs(up))
        uv, z = cam.project(np.stack([o.center_xyz, top]))
        if not _visible(uv[:1], z[:1], depth, slack_m=max(0.1, float(np.linalg.norm(o.half_size_xyz))))[0]:
            continue
        (tw, th), base = cv2.getTextSize(o.label, cv2.FONT_HERSHEY_SIMPLEX, 0.45, 1)
        x0, y1 = int(uv[1, 0] - tw / 2), int(uv[1, 1] - 6)
        box = (x0 - 3, y1 - th - 3, x0 + tw + 3, y1 + base + 1)
        if box[0] < 0 or box[1] < 0 or box[2] >= img.shape[1] or box[3] >= img.shape[0]:
            continue
        if any(box[0] < b[2] and b[0] < box[2] and box[1] < b[3] and b[1] < box[3] for b in taken):
            continue
        taken.append(box)
        placed += 1
        overlay = img.copy()
        cv2.rectangle(overlay, box[:2], box[2:], (255, 255, 255), -1)
        img[box[1]:box[3], box[0]:box[2]] = (0.25 * img[box[1]:box[3], box[0]:box[2]]
                                             + 0.75 * overlay[box[1]:box[3], box[0]:box[2]]).astype(np.uint8)
        cv2.putText(img, o.label, (x0, y1), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (20, 20, 20), 1, cv2.LINE_AA)


def write_render(view: SceneView, path: Path, width: int = 1280, height: int = 800) -> None:
    import cv2

    img = render_scene(view, width, height)
    ok, data = cv2.imencode(".png", cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
    if not ok:
        raise ArtifactError(f"could not encode the 3D picture for '{path}'")
    with atomic_path(path) as tmp:
        tmp.write_bytes(data.tobytes())
