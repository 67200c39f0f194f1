"""Test helper: an exactly known room rendered with open3d's RaycastingScene.

The room is modelled z-up ("scene" frame: floor at z = 0) and placed in the world by
``T_world_scene``, so tests can check that nothing assumes z-up (e.g. a y-down world like
7-Scenes). Frames carry z-depth, flat-shaded RGB and an instance-id image (0 = room).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from daaam_cli.core.types import CameraIntrinsics, RGBDFrame

ROOM_HALF_XY = (3.0, 2.5)  # interior half sizes, metres
WALL_THICKNESS = 0.1
WALL_HEIGHT = 2.5


@dataclass
class SceneBox:
    name: str
    instance_id: int
    centre_xyz: tuple[float, float, float]  # scene frame
    size_xyz: tuple[float, float, float]
    color_rgb: tuple[int, int, int]
    path_end_xyz: tuple[float, float, float] | None = None  # moves linearly over the sequence

    def centre_at(self, alpha: float) -> np.ndarray:
        c = np.asarray(self.centre_xyz, float)
        if self.path_end_xyz is None:
            return c
        return (1 - alpha) * c + alpha * np.asarray(self.path_end_xyz, float)


def default_boxes(moving: bool = True) -> list[SceneBox]:
    boxes = [
        SceneBox("table", 1, (0.8, 0.4, 0.375), (1.2, 0.8, 0.75), (140, 90, 50)),
        SceneBox("box_floor", 2, (-1.6, 1.2, 0.15), (0.3, 0.3, 0.3), (200, 40, 40)),
        SceneBox("box_on_table", 3, (0.8, 0.4, 0.85), (0.2, 0.2, 0.2), (40, 60, 200)),
        SceneBox("crate", 4, (-1.5, -1.4, 0.25), (0.4, 0.25, 0.5), (40, 160, 60)),
    ]
    if moving:
        boxes.append(SceneBox("mover", 5, (-0.9, 1.1, 0.125), (0.25, 0.25, 0.25), (220, 200, 30),
                              path_end_xyz=(-0.2, -1.3, 0.125)))
    return boxes


def look_at_z_up(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """T_scene_cam (OpenCV axes) looking from eye to target, scene z up."""
    z = np.asarray(target, float) - np.asarray(eye, float)
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, y, z])
    T[:3, 3] = eye
    return T


def camera_path(n: int = 48, height_m: float = 1.4) -> list[np.ndarray]:
    """T_scene_cam poses: half looking at the room centre from a circle, half looking outwards
    at the floor near the walls."""
    poses = []
    half = n // 2
    for k in range(n):
        a = 2 * math.pi * (k % half) / half
        eye = np.array([2.2 * math.cos(a), 1.8 * math.sin(a), height_m])
        if k < half:
            target = np.array([0.4 * math.cos(a), 0.4 * math.sin(a), 0.2])
        else:
            target = np.array([2.9 * math.cos(a), 2.4 * math.sin(a), 0.0])
        poses.append(look_at_z_up(eye, target))
    return poses


def make_T_world_scene(kind: str) -> np.ndarray:
    """'z_up': identity. 'y_down': world y points down (like 7-Scenes), yawed 20° and shifted."""
    if kind == "z_up":
        return np.eye(4)
    if kind == "y_down":
        yaw = math.radians(20.0)
        Rz = np.array([[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]])
        Rx = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])  # scene +z → world −y
        T = np.eye(4)
        T[:3, :3] = Rx @ Rz
        T[:3, 3] = [0.5, 1.2, -0.7]
        return T
    raise ValueError(kind)


@dataclass
class RenderedSequence:
    frames: list[RGBDFrame]
    instance_ids: list[np.ndarray]  # (H, W) int32 per frame
    boxes: list[SceneBox]
    T_world_scene: np.ndarray
    box_centres_world: dict[int, np.ndarray] = field(default_factory=dict)  # per instance (F, 3)

    @property
    def up_world(self) -> np.ndarray:
        return self.T_world_scene[:3, 2].copy()

    @property
    def floor_height_m(self) -> float:
        """Signed floor height along up_world (floor at scene z = 0)."""
        return float(self.T_world_scene[:3, 3] @ self.up_world)

    def to_scene(self, points_world: np.ndarray) -> np.ndarray:
        T = np.linalg.inv(self.T_world_scene)
        return np.asarray(points_world) @ T[:3, :3].T + T[:3, 3]


_BOX_CORNERS = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=np.float64)
# outward-facing (counter-clockwise seen from outside) triangles of the unit cube above
_BOX_TRIANGLES = np.array([
    [0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5],  # x = 0, x = 1
    [0, 4, 5], [0, 5, 1], [2, 3, 7], [2, 7, 6],  # y = 0, y = 1
    [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3],  # z = 0, z = 1
], dtype=np.uint32)


def _add_box(o3d, scene, centre: np.ndarray, size: tuple[float, float, float]) -> int:
    s = np.asarray(size, float)
    verts = (_BOX_CORNERS * s + (np.asarray(centre, float) - s / 2)).astype(np.float32)
    return scene.add_triangles(o3d.core.Tensor(verts), o3d.core.Tensor(_BOX_TRIANGLES))


def render_sequence(kind: str = "z_up", n_frames: int = 48, width: int = 320, height: int = 240,
                    boxes: list[SceneBox] | None = None) -> RenderedSequence:
    import open3d as o3d

    boxes = default_boxes() if boxes is None else boxes
    T_ws = make_T_world_scene(kind)
    f = 0.82 * width
    K = CameraIntrinsics(fx=f, fy=f, cx=(width - 1) / 2, cy=(height - 1) / 2, width=width, height=height)
    hx, hy = ROOM_HALF_XY
    t = WALL_THICKNESS
    room = [
        ((0, 0, -0.025), (2 * hx + 2 * t, 2 * hy + 2 * t, 0.05), (150, 150, 150)),  # floor
        ((hx + t / 2, 0, WALL_HEIGHT / 2), (t, 2 * hy + 2 * t, WALL_HEIGHT), (220, 220, 210)),
        ((-hx - t / 2, 0, WALL_HEIGHT / 2), (t, 2 * hy + 2 * t, WALL_HEIGHT), (210, 220, 220)),
        ((0, hy + t / 2, WALL_HEIGHT / 2), (2 * hx, t, WALL_HEIGHT), (220, 210, 220)),
        ((0, -hy - t / 2, WALL_HEIGHT / 2), (2 * hx, t, WALL_HEIGHT), (200, 200, 230)),
    ]
    us, vs = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    dirs_cam = np.stack([(us - K.cx) / K.fx, (vs - K.cy) / K.fy, np.ones_like(us)], -1).reshape(-1, 3)
    light = np.array([0.3, 0.5, 1.0]) / np.linalg.norm([0.3, 0.5, 1.0])
    seq = RenderedSequence([], [], boxes, T_ws)
    poses = camera_path(n_frames)
    static_scene = None
    for k, T_sc in enumerate(poses):
        alpha = min(1.0, k / max(1, n_frames // 2 - 1))  # movers move during the first (inward) loop
        moving = any(b.path_end_xyz is not None for b in boxes)
        if static_scene is None or moving:
            scene = o3d.t.geometry.RaycastingScene()
            gid_inst, gid_col = {}, {}
            for centre, size, col in room:
                gid = _add_box(o3d, scene, np.array(centre), size)
                gid_inst[gid], gid_col[gid] = 0, col
            for b in boxes:
                gid = _add_box(o3d, scene, b.centre_at(alpha), b.size_xyz)
                gid_inst[gid], gid_col[gid] = b.instance_id, b.color_rgb
            static_scene = (scene, gid_inst, gid_col)
        scene, gid_inst, gid_col = static_scene
        for b in boxes:
            seq.box_centres_world.setdefault(b.instance_id, [])
            seq.box_centres_world[b.instance_id].append(T_ws[:3, :3] @ b.centre_at(alpha) + T_ws[:3, 3])
        R = T_sc[:3, :3]
        d = dirs_cam @ R.T
        o = np.broadcast_to(T_sc[:3, 3], d.shape)
        rays = o3d.core.Tensor(np.concatenate([o, d], 1).astype(np.float32))
        hit = scene.cast_rays(rays)
        t_hit = hit["t_hit"].numpy()
        gids = hit["geometry_ids"].numpy().astype(np.int64)
        nrm = hit["primitive_normals"].numpy()
        valid = np.isfinite(t_hit)
        depth = np.where(valid, t_hit, 0).astype(np.float32).reshape(height, width)
        inst = np.zeros(width * height, dtype=np.int32)
        rgb = np.zeros((width * height, 3), dtype=np.float32)
        shade = 0.55 + 0.45 * np.abs(nrm @ light)
        for gid, iid in gid_inst.items():
            sel = valid & (gids == gid)
            inst[sel] = iid
            rgb[sel] = np.asarray(gid_col[gid], np.float32) * shade[sel, None]
        T_wc = T_ws @ T_sc
        seq.frames.append(RGBDFrame(index=k, stamp_ns=k * 100_000_000, T_world_cam=T_wc, intrinsics=K,
                                    rgb=np.clip(rgb, 0, 255).astype(np.uint8).reshape(height, width, 3),
                                    depth_m=depth))
        seq.instance_ids.append(inst.reshape(height, width))
    seq.box_centres_world = {k: np.asarray(v) for k, v in seq.box_centres_world.items()}
    return seq


_CACHE: dict[tuple, RenderedSequence] = {}


def cached_sequence(kind: str = "z_up", n_frames: int = 48, moving: bool = True) -> RenderedSequence:
    """:func:`render_sequence` with the default boxes, rendered once per test session (treat
    the result as read-only)."""
    key = (kind, n_frames, moving)
    if key not in _CACHE:
        _CACHE[key] = render_sequence(kind, n_frames, boxes=default_boxes(moving))
    return _CACHE[key]
