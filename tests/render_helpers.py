"""Test helper: a tiny open3d RaycastingScene renderer with instance ids.

``TinyScene`` renders flat-shaded RGB, metric z-depth and per-pixel instance ids (0 = floor,
walls and sky) for a world that is z-up. Reusable by any test that needs exact RGB-D frames;
``three_box_scene`` / ``table_scene`` with ``moving_camera_poses`` are ready-made inputs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from daaam_cli.core.types import CameraIntrinsics, RGBDFrame

LIGHT_DIR = np.array([0.35, 0.55, 1.0]) / np.linalg.norm([0.35, 0.55, 1.0])


@dataclass
class Box:
    """Axis-aligned box object: centre (x, y, z) and size (sx, sy, sz) in metres, RGB colour."""

    center_xyz: tuple[float, float, float]
    size_xyz: tuple[float, float, float]
    color_rgb: tuple[int, int, int]
    instance_id: int


@dataclass
class Cylinder:
    """Upright cylinder object: centre of its base (x, y, z), radius and height in metres."""

    base_xyz: tuple[float, float, float]
    radius_m: float
    height_m: float
    color_rgb: tuple[int, int, int]
    instance_id: int


def default_intrinsics(width: int = 640, height: int = 480) -> CameraIntrinsics:
    f = 525.0 * width / 640.0
    return CameraIntrinsics(fx=f, fy=f, cx=(width - 1) / 2, cy=(height - 1) / 2, width=width, height=height)


def look_at(eye_xyz: np.ndarray, target_xyz: np.ndarray, up_xyz: np.ndarray = np.array([0.0, 0.0, 1.0])) -> np.ndarray:
    """T_world_cam (OpenCV axes: x right, y down, z forward) of a camera at eye looking at target."""
    eye = np.asarray(eye_xyz, float)
    z = np.asarray(target_xyz, float) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up_xyz, float))
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, y, z])
    T[:3, 3] = eye
    return T


def yaw_about_z(T_world_cam: np.ndarray, yaw_deg: float) -> np.ndarray:
    """Rotate the camera about the world z axis through its own centre (a pure turn)."""
    a = math.radians(yaw_deg)
    Rz = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    T = T_world_cam.copy()
    T[:3, :3] = Rz @ T[:3, :3]
    return T


class TinyScene:
    """Floor (z = 0, checkered grey), optional walls, and coloured objects with instance ids.

    Several parts may share an instance id (a table top and its legs).
    """

    def __init__(self, boxes: list[Box | Cylinder], walls: bool = True, floor_half_m: float = 6.0) -> None:
        import open3d as o3d

        self.boxes = boxes
        self._o3d = o3d
        self.scene = o3d.t.geometry.RaycastingScene()
        self.geom_ids: dict[int, int] = {}
        self.geom_color: dict[int, np.ndarray] = {}
        self.floor_ids: set[int] = set()

        def add(mesh: object, color: tuple[int, int, int], instance_id: int) -> int:
            gid = self.scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
            self.geom_ids[gid] = instance_id
            self.geom_color[gid] = np.asarray(color, np.float32)
            return gid

        L = floor_half_m
        floor = o3d.geometry.TriangleMesh.create_box(2 * L, 2 * L, 0.02).translate((-L, -L, -0.02))
        self.floor_ids.add(add(floor, (150, 150, 150), 0))
        if walls:
            for (sx, sy, tx, ty) in ((0.05, 2 * L, L, -L), (2 * L, 0.05, -L, L), (2 * L, 0.05, -L, -L - 0.05)):
                wall = o3d.geometry.TriangleMesh.create_box(sx, sy, 2.6).translate((tx, ty, 0.0))
                add(wall, (205, 200, 185), 0)
        for b in boxes:
            if isinstance(b, Cylinder):
                mesh = o3d.geometry.TriangleMesh.create_cylinder(b.radius_m, b.height_m, resolution=24)
                mesh.translate((b.base_xyz[0], b.base_xyz[1], b.base_xyz[2] + b.height_m / 2))
            else:
                sx, sy, sz = b.size_xyz
                cx, cy, cz = b.center_xyz
                mesh = o3d.geometry.TriangleMesh.create_box(sx, sy, sz).translate((cx - sx / 2, cy - sy / 2, cz - sz / 2))
            mesh.compute_triangle_normals()
            add(mesh, b.color_rgb, b.instance_id)

    def render(self, T_world_cam: np.ndarray, intrinsics: CameraIntrinsics | None = None,
               index: int = 0, stamp_ns: int = 0) -> RGBDFrame:
        """Flat-shaded RGB, z-depth (0 where nothing is hit) and instance ids for one camera pose."""
        o3d = self._o3d
        intr = intrinsics or default_intrinsics()
        K = o3d.core.Tensor(intr.K)
        rays = self.scene.create_rays_pinhole(K, o3d.core.Tensor(np.linalg.inv(T_world_cam)),
                                              intr.width, intr.height)
        ans = self.scene.cast_rays(rays)
        t_hit = ans["t_hit"].numpy()  # z-depth: pinhole ray directions have unit z in the camera
        gid = ans["geometry_ids"].numpy().astype(np.int64)
        normals = ans["primitive_normals"].numpy()
        hit = np.isfinite(t_hit)
        depth = np.where(hit, t_hit, 0.0).astype(np.float32)
        n_geom = max(self.geom_ids) + 1
        gid = np.where(hit, gid, n_geom)  # misses index the last (empty) row of the tables
        id_lut = np.zeros(n_geom + 1, np.int64)
        color_lut = np.zeros((n_geom + 1, 3), np.float32)
        for g, iid in self.geom_ids.items():
            id_lut[g] = iid
            color_lut[g] = self.geom_color[g]
        inst = id_lut[gid]
        base = color_lut[gid]
        # checker floor texture from the hit point (a real floor is never uniform)
        gain = 0.45 + 0.55 * np.clip(normals @ LIGHT_DIR.astype(np.float32), 0.0, 1.0)
        floor = np.isin(gid, list(self.floor_ids))
        if floor.any():
            r = rays.numpy()
            px = r[..., 0] + r[..., 3] * depth
            py = r[..., 1] + r[..., 4] * depth
            chk = (np.floor(px / 0.5) + np.floor(py / 0.5)) % 2
            gain *= np.where(floor, np.where(chk > 0, 1.1, 0.9), 1.0).astype(np.float32)
        rgb = np.clip(base * gain[..., None], 0, 255).astype(np.uint8)
        return RGBDFrame(index=index, stamp_ns=stamp_ns, T_world_cam=np.asarray(T_world_cam, float),
                         intrinsics=intr, rgb=rgb, depth_m=depth, extras={"instance_ids": inst})


def three_box_scene() -> TinyScene:
    """Floor, three walls and three boxes of different colours and sizes (ids 1, 2, 3)."""
    return TinyScene([
        Box((2.0, -0.75, 0.225), (0.5, 0.4, 0.45), (200, 40, 40), 1),
        Box((2.5, 0.0, 0.35), (0.35, 0.35, 0.7), (40, 170, 60), 2),
        Box((1.9, 0.8, 0.15), (0.6, 0.3, 0.3), (40, 70, 200), 3),
    ])


def table_scene() -> TinyScene:
    """A 1.2 × 0.8 m table (id 1, top and legs) with a mug (id 2) and a box (id 3) on it, a chair (id 4)."""
    top_z = 0.75
    parts: list[Box | Cylinder] = [Box((2.0, 0.0, top_z - 0.02), (0.8, 1.2, 0.04), (170, 120, 70), 1)]
    for dx in (-0.35, 0.35):
        for dy in (-0.55, 0.55):
            parts.append(Box((2.0 + dx, dy, (top_z - 0.04) / 2), (0.05, 0.05, top_z - 0.04), (150, 105, 60), 1))
    parts.append(Cylinder((1.85, -0.2, top_z), 0.045, 0.11, (235, 235, 230), 2))
    parts.append(Box((2.1, 0.25, top_z + 0.075), (0.25, 0.2, 0.15), (60, 90, 200), 3))
    parts.append(Box((1.3, -0.8, 0.225), (0.45, 0.45, 0.05), (90, 60, 40), 4))  # chair seat
    parts.append(Box((1.1, -0.8, 0.5), (0.05, 0.45, 0.5), (90, 60, 40), 4))  # chair back
    for dx in (-0.2, 0.2):
        for dy in (-0.2, 0.2):
            parts.append(Box((1.3 + dx, -0.8 + dy, 0.1), (0.04, 0.04, 0.2), (90, 60, 40), 4))
    return TinyScene(parts)


def moving_camera_poses(n_frames: int = 30, turn_at: int = 12) -> list[np.ndarray]:
    """A camera 1 m high sliding sideways past the boxes, with a fast ±10° turn around ``turn_at``."""
    poses = []
    turn = {turn_at: 10.0, turn_at + 1: -10.0, turn_at + 2: 8.0, turn_at + 3: 0.0}
    for i in range(n_frames):
        s = i / max(1, n_frames - 1)
        eye = np.array([-0.2 + 0.4 * s, -0.5 + 1.0 * s, 1.0])
        T = look_at(eye, np.array([2.2, 0.0, 0.25]))
        poses.append(yaw_about_z(T, turn.get(i, 0.0)))
    return poses
