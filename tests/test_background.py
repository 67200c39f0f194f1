"""The background TSDF volume: integrates the non-fragment depth in the world frame."""

from __future__ import annotations

import numpy as np
import pytest
from synth_room import cached_sequence

from daaam_cli.core.types import RGBDFrame
from daaam_cli.mapping.background import BackgroundConfig, BackgroundVolume


def _integrate(seq, exclude: bool) -> BackgroundVolume:
    vol = BackgroundVolume(BackgroundConfig(depth_max_m=6.0))
    for f, inst in zip(seq.frames, seq.instance_ids, strict=True):
        assert vol.integrate(f, inst > 0 if exclude else None)
    return vol


@pytest.fixture(scope="module")
def room():
    return cached_sequence("y_down", n_frames=48)


@pytest.fixture(scope="module")
def volumes(room):
    return _integrate(room, exclude=True), _integrate(room, exclude=False)


def _inside_box(seq, points_world: np.ndarray, box, margin: float, above_floor: float) -> np.ndarray:
    p = seq.to_scene(points_world.astype(np.float64))
    lo = np.asarray(box.centre_xyz) - np.asarray(box.size_xyz) / 2 - margin
    hi = np.asarray(box.centre_xyz) + np.asarray(box.size_xyz) / 2 + margin
    lo[2] = max(lo[2], above_floor)
    return np.all((p >= lo) & (p <= hi), axis=1)


def test_volume_is_not_empty_and_meshes(volumes):
    vol, _ = volumes
    assert vol.num_frames == 48 and vol.num_blocks > 50 and vol.num_voxels_allocated > 0
    mesh = vol.extract_mesh()
    assert len(mesh.triangles) > 5000 and len(mesh.vertices) > 2000 and mesh.has_vertex_colors()
    surf = vol.extract_points()
    assert len(surf) > 5000
    np.testing.assert_allclose(np.linalg.norm(surf.normals_xyz, axis=1), 1.0, atol=1e-3)
    assert surf.colors_rgb.min() >= 0.0 and surf.colors_rgb.max() <= 1.0


def test_surface_lies_on_the_room(room, volumes):
    vol, _ = volumes
    p = room.to_scene(vol.extract_points().points_xyz.astype(np.float64))
    hx, hy = 3.0, 2.5
    dist = np.minimum.reduce([np.abs(p[:, 2]), np.abs(np.abs(p[:, 0]) - hx), np.abs(np.abs(p[:, 1]) - hy)])
    assert np.median(dist) < 0.01 and np.mean(dist < 0.05) > 0.98


def test_excluded_fragments_leave_no_surface(room, volumes):
    vol_ex, vol_all = volumes
    pts_ex = vol_ex.extract_points().points_xyz
    pts_all = vol_all.extract_points().points_xyz
    mesh_ex = np.asarray(vol_ex.extract_mesh().vertices)
    for box in room.boxes:
        if box.path_end_xyz is not None:
            continue
        above = 0.1 if box.centre_xyz[2] - box.size_xyz[2] / 2 < 0.05 else -1.0  # floor below floor boxes stays
        n_ex = _inside_box(room, pts_ex, box, 0.05, above).sum()
        n_mesh = _inside_box(room, mesh_ex, box, 0.05, above).sum()
        n_all = _inside_box(room, pts_all, box, 0.05, above).sum()
        assert n_ex == 0 and n_mesh == 0, (box.name, n_ex, n_mesh)
        assert n_all > 20, (box.name, n_all)  # without the masks the object is in the volume


def test_tsdf_queries(room, volumes):
    vol, _ = volumes
    up = room.up_world
    floor_pt = room.T_world_scene[:3, :3] @ np.array([-0.5, -1.5, 0.0]) + room.T_world_scene[:3, 3]
    pts = np.array([floor_pt, floor_pt + 0.1 * up, floor_pt - 0.1 * up, floor_pt + 50.0 * up])
    tsdf, w = vol.query_tsdf(pts)
    assert w[0] > 0 and abs(tsdf[0]) < 0.5  # at the surface (normalised by the truncation)
    assert w[1] > 0 and tsdf[1] > 0.2  # in front: free
    assert w[2] > 0 and tsdf[2] < -0.2  # behind the floor
    assert w[3] == 0 and np.isnan(tsdf[3])  # never observed
    centres, t, ww = vol.observed_voxels()
    assert len(centres) == len(t) == len(ww) > 1000 and ww.min() >= 1.0 and np.all(np.abs(t) <= 1.0 + 1e-5)


def test_frames_without_depth_integrate_nothing(room):
    f = room.frames[0]
    vol = BackgroundVolume()
    empty = RGBDFrame(f.index, f.stamp_ns, f.T_world_cam, f.intrinsics, f.rgb, np.zeros_like(f.depth_m))
    assert vol.integrate(empty) is False and vol.num_frames == 0
    assert len(vol.extract_points()) == 0 and len(vol.extract_mesh().triangles) == 0
    with pytest.raises(ValueError, match="exclude_mask shape"):
        vol.integrate(f, np.zeros((3, 3), bool))
