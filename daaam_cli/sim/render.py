"""CPU rendering with open3d's ``RaycastingScene``: shaded colour, z-depth and instance ids.

Rays go through pixel centres (OpenCV convention) with camera-frame directions
``((u - cx) / fx, (v - cy) / fy, 1)``, so the hit distance ``t_hit`` *is* the z-depth.
Colour is Lambertian in linear light: ``albedo * (ambient + (1 - ambient) * max(0, n . light))``
on the side of each (flat) triangle that faces the camera, then sRGB-encoded; so shading scales
an object's linear RGB and keeps its hue. With flat triangles the shaded colour is a property of
(triangle, side): it is computed per triangle, and a pixel only looks its triangle up. Meshes
that carry their own lighting (Replica) show their interpolated vertex colours instead.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from daaam_cli.core.types import CameraIntrinsics
from daaam_cli.sim.primitives import Mesh

LIGHT_DIR = np.array([0.35, 0.25, 0.90]) / np.linalg.norm([0.35, 0.25, 0.90])
INVALID_ID = np.uint32(0xFFFFFFFF)
_LUT_SIZE = 4096


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    """sRGB in [0, 1] → linear RGB (IEC 61966-2-1)."""
    c = np.asarray(c, dtype=np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _encode_lut() -> np.ndarray:
    c = np.linspace(0.0, 1.0, _LUT_SIZE)
    return np.where(c <= 0.0031308, c * 12.92, 1.055 * c ** (1 / 2.4) - 0.055).astype(np.float32)


_ENCODE = _encode_lut()


def linear_to_srgb(c: np.ndarray) -> np.ndarray:
    """Linear RGB in [0, 1] → sRGB in [0, 1] (table lookup, 1/4096 steps)."""
    idx = np.rint(np.clip(c, 0.0, 1.0) * (_LUT_SIZE - 1)).astype(np.int32)
    return np.take(_ENCODE, idx)


@dataclass
class Rendered:
    """``rgb`` (H, W, 3) uint8 sRGB; ``depth_m`` (H, W) float32 z-depth, inf where nothing was hit;
    ``instance`` (H, W) uint16 object id (0 = background or nothing)."""

    rgb: np.ndarray
    depth_m: np.ndarray
    instance: np.ndarray


class GeometrySet:
    """Meshes in one ray-casting scene, each with an instance id; colours per triangle or per vertex."""

    def __init__(self, meshes: list[tuple[Mesh, int]], vertex_rgb: list[np.ndarray | None] | None = None):
        import open3d as o3d

        self.scene = o3d.t.geometry.RaycastingScene()
        self.instance_of_geometry = np.zeros(len(meshes), dtype=np.uint16)
        offsets = np.zeros(len(meshes) + 1, dtype=np.int64)
        for i, (mesh, instance_id) in enumerate(meshes):
            gid = self.scene.add_triangles(
                o3d.core.Tensor(np.ascontiguousarray(mesh.vertices_xyz, dtype=np.float32)),
                o3d.core.Tensor(np.ascontiguousarray(mesh.triangles, dtype=np.uint32)))
            assert gid == i
            self.instance_of_geometry[i] = instance_id
            offsets[i + 1] = offsets[i] + len(mesh.triangles)
        self.triangle_offset = offsets
        self.vertices = [np.asarray(m.vertices_xyz, dtype=np.float64) for m, _ in meshes]
        self.vertex_rgb = None
        self.triangles_all = None
        if vertex_rgb is not None:
            # one mesh with vertex colours (a scanned scene): keep what barycentric interpolation needs
            assert len(meshes) == 1 and vertex_rgb[0] is not None
            self.vertex_rgb = np.asarray(vertex_rgb[0], dtype=np.float32)
            self.triangles_all = np.asarray(meshes[0][0].triangles, dtype=np.int64)
            return
        corners = [m.vertices_xyz[m.triangles] for m, _ in meshes]  # (T, 3, 3) each
        tri = np.concatenate(corners) if corners else np.zeros((0, 3, 3))
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
        self.triangle_normal = n
        self.triangle_point = tri[:, 0].copy()
        rgb = np.concatenate([m.triangle_rgb for m, _ in meshes]) if meshes else np.zeros((0, 3))
        self.albedo_linear = srgb_to_linear(rgb / 255.0)
        self._lit: dict[float, tuple[np.ndarray, np.ndarray]] = {}

    def lit_colours(self, ambient: float) -> tuple[np.ndarray, np.ndarray]:
        """sRGB uint8 (T, 3) of every triangle seen from the +normal side and from the -normal side."""
        if ambient not in self._lit:
            nl = self.triangle_normal @ LIGHT_DIR
            out = []
            for side in (1.0, -1.0):
                shade = ambient + (1.0 - ambient) * np.clip(side * nl, 0.0, 1.0)
                srgb = linear_to_srgb(self.albedo_linear * shade[:, None])
                out.append(np.clip(np.rint(srgb * 255.0), 0, 255).astype(np.uint8))
            self._lit = {ambient: (out[0], out[1])}
        return self._lit[ambient]

    def frame_colours(self, origin_xyz: np.ndarray, ambient: float) -> np.ndarray:
        """(T, 3) uint8: each triangle's colour on the side that faces ``origin_xyz``."""
        pos, neg = self.lit_colours(ambient)
        facing = np.einsum("ij,ij->i", np.asarray(origin_xyz, np.float64) - self.triangle_point,
                           self.triangle_normal) >= 0.0
        return np.where(facing[:, None], pos, neg)

    def cast(self, rays: np.ndarray) -> dict[str, np.ndarray]:
        import open3d as o3d

        out = self.scene.cast_rays(o3d.core.Tensor.from_numpy(np.ascontiguousarray(rays, dtype=np.float32)))
        return {k: out[k].numpy() for k in ("t_hit", "geometry_ids", "primitive_ids", "primitive_uvs")}


def pixel_directions(intr: CameraIntrinsics) -> np.ndarray:
    """(H * W, 3) float32 camera-frame ray directions with z = 1, row-major over (v, u)."""
    u, v = np.meshgrid(np.arange(intr.width, dtype=np.float64), np.arange(intr.height, dtype=np.float64))
    d = np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones_like(u)], axis=-1).reshape(-1, 3)
    return np.ascontiguousarray(d, dtype=np.float32)


def make_rays(T_world_cam: np.ndarray, dirs_cam: np.ndarray) -> np.ndarray:
    """(N, 6) float32 rays (origin, direction) in the world for camera-frame ``dirs_cam`` (N, 3)."""
    R = np.ascontiguousarray(np.asarray(T_world_cam[:3, :3], dtype=np.float32).T)
    dirs_world = np.asarray(dirs_cam, dtype=np.float32) @ R  # contiguous result: BLAS (an `out=` view is slow)
    origin = np.broadcast_to(np.asarray(T_world_cam[:3, 3], dtype=np.float32), dirs_world.shape)
    return np.concatenate([origin, dirs_world], axis=1)


def _shade(hit: dict[str, np.ndarray], geo: GeometrySet, origin_xyz: np.ndarray, ambient: float) -> np.ndarray:
    """(N, 3) uint8 sRGB colours of hit rays (every ray in ``hit`` must have hit ``geo``)."""
    prim = hit["primitive_ids"].astype(np.int64)
    if geo.vertex_rgb is not None:
        corners = np.take(geo.triangles_all, prim, axis=0)
        uv = hit["primitive_uvs"]
        w0 = 1.0 - uv[:, 0] - uv[:, 1]
        rgb = (w0[:, None] * np.take(geo.vertex_rgb, corners[:, 0], axis=0)
               + uv[:, :1] * np.take(geo.vertex_rgb, corners[:, 1], axis=0)
               + uv[:, 1:] * np.take(geo.vertex_rgb, corners[:, 2], axis=0))
        return np.clip(np.rint(rgb * 255.0), 0, 255).astype(np.uint8)
    tri = np.take(geo.triangle_offset, hit["geometry_ids"].astype(np.int64)) + prim
    return np.take(geo.frame_colours(origin_xyz, ambient), tri, axis=0)


def _compose(hit: dict[str, np.ndarray], geo: GeometrySet, origin_xyz: np.ndarray, ambient: float
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(depth float32 with inf for misses, instance uint16, rgb uint8) of a cast."""
    ok = hit["geometry_ids"] != INVALID_ID
    if ok.all():
        depth = hit["t_hit"]
        inst = np.take(geo.instance_of_geometry, hit["geometry_ids"].astype(np.int64))
        return depth, inst, _shade(hit, geo, origin_xyz, ambient)
    depth = np.where(ok, hit["t_hit"], np.float32(np.inf)).astype(np.float32)
    inst = np.zeros(len(ok), dtype=np.uint16)
    rgb = np.zeros((len(ok), 3), dtype=np.uint8)
    if ok.any():
        sub = {k: v[ok] for k, v in hit.items()}
        inst[ok] = np.take(geo.instance_of_geometry, sub["geometry_ids"].astype(np.int64))
        rgb[ok] = _shade(sub, geo, origin_xyz, ambient)
    return depth, inst, rgb


def render(geo: GeometrySet, T_world_cam: np.ndarray, intr: CameraIntrinsics, dirs_cam: np.ndarray,
           ambient: float = 0.35, dynamic: GeometrySet | None = None) -> Rendered:
    """Render one view of ``geo`` (plus ``dynamic`` geometry, cast only over its projected box)."""
    H, W = intr.height, intr.width
    origin = np.asarray(T_world_cam[:3, 3], dtype=np.float64)
    rays = make_rays(T_world_cam, dirs_cam)
    depth, inst, rgb = _compose(geo.cast(rays), geo, origin, ambient)
    if dynamic is not None:
        box = _projected_box(dynamic, T_world_cam, intr)
        if box is not None:
            u0, u1, v0, v1 = box
            pix = (np.arange(v0, v1)[:, None] * W + np.arange(u0, u1)[None, :]).ravel()
            dh = dynamic.cast(np.ascontiguousarray(rays[pix]))
            closer = (dh["geometry_ids"] != INVALID_ID) & (dh["t_hit"] < depth[pix])
            if closer.any():
                p = pix[closer]
                sub = {k: v[closer] for k, v in dh.items()}
                depth[p] = sub["t_hit"]
                inst[p] = np.take(dynamic.instance_of_geometry, sub["geometry_ids"].astype(np.int64))
                rgb[p] = _shade(sub, dynamic, origin, ambient)
    return Rendered(rgb.reshape(H, W, 3), depth.reshape(H, W), inst.reshape(H, W))


def _projected_box(geo: GeometrySet, T_world_cam: np.ndarray, intr: CameraIntrinsics
                   ) -> tuple[int, int, int, int] | None:
    """Pixel box (u0, u1, v0, v1), end-exclusive, covering the geometry's projection; None if behind/outside."""
    pts = np.concatenate(geo.vertices)
    R, t = T_world_cam[:3, :3], T_world_cam[:3, 3]
    cam = (pts - t) @ R
    if not np.any(cam[:, 2] > 1e-3):
        return None
    if np.any(cam[:, 2] <= 1e-3):  # straddles the image plane: cast everything
        return 0, intr.width, 0, intr.height
    u = intr.fx * cam[:, 0] / cam[:, 2] + intr.cx
    v = intr.fy * cam[:, 1] / cam[:, 2] + intr.cy
    u0, u1 = int(np.floor(u.min())) - 1, int(np.ceil(u.max())) + 2
    v0, v1 = int(np.floor(v.min())) - 1, int(np.ceil(v.max())) + 2
    u0, v0 = max(u0, 0), max(v0, 0)
    u1, v1 = min(u1, intr.width), min(v1, intr.height)
    if u0 >= u1 or v0 >= v1:
        return None
    return u0, u1, v0, v1


def to_sensor_images(r: Rendered, min_depth_m: float, max_depth_m: float, noise_base_m: float, noise_scale: float,
                     dropout: float, rgb_noise: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(rgb uint8 (H, W, 3), depth uint16 millimetres with 0 = invalid) with the configured sensor noise."""
    rgb8 = r.rgb
    if rgb_noise > 0:
        noisy = r.rgb.astype(np.float32) + rng.normal(0.0, rgb_noise, r.rgb.shape).astype(np.float32)
        rgb8 = np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
    z = r.depth_m.astype(np.float64)
    valid = np.isfinite(z) & (z >= min_depth_m) & (z <= max_depth_m)
    if noise_base_m > 0 or noise_scale > 0:
        zf = np.where(valid, z, 0.0)
        z = zf + rng.standard_normal(z.shape) * (noise_base_m + noise_scale * zf * zf)
    if dropout > 0:
        valid &= rng.random(z.shape) >= dropout
    mm = np.where(valid, np.rint(np.where(valid, z, 0.0) * 1000.0), 0.0)
    return rgb8, np.clip(mm, 0, 65535).astype(np.uint16)
