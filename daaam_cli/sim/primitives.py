"""Triangle-mesh primitives (numpy only): boxes, frustums/cylinders, spheres, and their union.

A :class:`Mesh` carries one RGB colour per triangle, so a composed object or a wall set can
mix colours while staying one ray-casting geometry.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Mesh:
    """``vertices_xyz`` (V, 3) float64 metres; ``triangles`` (T, 3) int32; ``triangle_rgb`` (T, 3) uint8."""

    vertices_xyz: np.ndarray
    triangles: np.ndarray
    triangle_rgb: np.ndarray

    def transformed(self, R: np.ndarray, t_xyz: np.ndarray) -> Mesh:
        v = self.vertices_xyz @ np.asarray(R, dtype=np.float64).T + np.asarray(t_xyz, dtype=np.float64)
        return Mesh(v, self.triangles, self.triangle_rgb)

    def recoloured(self, rgb: tuple[int, int, int]) -> Mesh:
        return Mesh(self.vertices_xyz, self.triangles, np.tile(np.asarray(rgb, np.uint8), (len(self.triangles), 1)))

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(min_xyz, max_xyz) of the vertices."""
        return self.vertices_xyz.min(axis=0), self.vertices_xyz.max(axis=0)


def merge(meshes: list[Mesh]) -> Mesh:
    """Union of meshes (no welding)."""
    verts, tris, cols = [], [], []
    offset = 0
    for m in meshes:
        verts.append(m.vertices_xyz)
        tris.append(m.triangles + offset)
        cols.append(m.triangle_rgb)
        offset += len(m.vertices_xyz)
    return Mesh(np.concatenate(verts), np.concatenate(tris).astype(np.int32), np.concatenate(cols).astype(np.uint8))


def _colour(n: int, rgb: tuple[int, int, int]) -> np.ndarray:
    return np.tile(np.asarray(rgb, dtype=np.uint8), (n, 1))


_BOX_TRIS = np.array([
    [0, 2, 1], [0, 3, 2],  # bottom (z-)
    [4, 5, 6], [4, 6, 7],  # top (z+)
    [0, 1, 5], [0, 5, 4],  # y-
    [2, 3, 7], [2, 7, 6],  # y+
    [1, 2, 6], [1, 6, 5],  # x+
    [3, 0, 4], [3, 4, 7],  # x-
], dtype=np.int32)


def box(size_xyz: tuple[float, float, float], center_xyz: tuple[float, float, float],
        rgb: tuple[int, int, int] = (128, 128, 128)) -> Mesh:
    """Axis-aligned box of ``size_xyz`` centred at ``center_xyz``."""
    sx, sy, sz = (0.5 * float(s) for s in size_xyz)
    corners = np.array([[-sx, -sy, -sz], [sx, -sy, -sz], [sx, sy, -sz], [-sx, sy, -sz],
                        [-sx, -sy, sz], [sx, -sy, sz], [sx, sy, sz], [-sx, sy, sz]])
    return Mesh(corners + np.asarray(center_xyz, dtype=np.float64), _BOX_TRIS.copy(), _colour(12, rgb))


def box_from_bounds(min_xyz: tuple[float, float, float], max_xyz: tuple[float, float, float],
                    rgb: tuple[int, int, int] = (128, 128, 128)) -> Mesh:
    lo = np.asarray(min_xyz, dtype=np.float64)
    hi = np.asarray(max_xyz, dtype=np.float64)
    return box(tuple(hi - lo), tuple(0.5 * (lo + hi)), rgb)  # type: ignore[arg-type]


def frustum(radius_bottom: float, radius_top: float, height: float, base_xyz: tuple[float, float, float],
            rgb: tuple[int, int, int] = (128, 128, 128), segments: int = 20) -> Mesh:
    """Closed truncated cone (a cylinder when the radii agree) standing on ``base_xyz``, axis +z."""
    ang = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    ring = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    bottom = np.column_stack([ring * radius_bottom, np.zeros(segments)])
    top = np.column_stack([ring * radius_top, np.full(segments, height)])
    verts = np.concatenate([bottom, top, [[0.0, 0.0, 0.0]], [[0.0, 0.0, height]]])
    cb, ct = 2 * segments, 2 * segments + 1
    tris = []
    for i in range(segments):
        j = (i + 1) % segments
        tris += [[i, j, segments + j], [i, segments + j, segments + i], [cb, j, i], [ct, segments + i, segments + j]]
    return Mesh(verts + np.asarray(base_xyz, dtype=np.float64), np.array(tris, dtype=np.int32),
                _colour(len(tris), rgb))


def cylinder(radius: float, height: float, base_xyz: tuple[float, float, float],
             rgb: tuple[int, int, int] = (128, 128, 128), segments: int = 20) -> Mesh:
    return frustum(radius, radius, height, base_xyz, rgb, segments)


def sphere(radius: float, center_xyz: tuple[float, float, float], rgb: tuple[int, int, int] = (128, 128, 128),
           rings: int = 10, segments: int = 16, scale_xyz: tuple[float, float, float] = (1.0, 1.0, 1.0)) -> Mesh:
    """UV sphere (an ellipsoid with ``scale_xyz``)."""
    verts = [[0.0, 0.0, 1.0]]
    for r in range(1, rings):
        theta = np.pi * r / rings
        for s in range(segments):
            phi = 2.0 * np.pi * s / segments
            verts.append([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)])
    verts.append([0.0, 0.0, -1.0])
    south = len(verts) - 1
    tris = []
    for s in range(segments):
        tris.append([0, 1 + s, 1 + (s + 1) % segments])
    for r in range(rings - 2):
        a0 = 1 + r * segments
        b0 = a0 + segments
        for s in range(segments):
            s1 = (s + 1) % segments
            tris += [[a0 + s, b0 + s, b0 + s1], [a0 + s, b0 + s1, a0 + s1]]
    last = 1 + (rings - 2) * segments
    for s in range(segments):
        tris.append([last + s, south, last + (s + 1) % segments])
    v = np.asarray(verts) * radius * np.asarray(scale_xyz, dtype=np.float64) + np.asarray(center_xyz, dtype=np.float64)
    return Mesh(v, np.array(tris, dtype=np.int32), _colour(len(tris), rgb))


def rot_z(yaw_rad: float) -> np.ndarray:
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_x(angle_rad: float) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle_rad: float) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
