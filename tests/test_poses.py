"""Recordings without poses: RGB-D tracking, loop closure, levelling, flagged frames; COLMAP models
in and out. Real 7-Scenes frames (GT poses kept from the estimator, used only to score it)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import bagfactory as bf
import numpy as np
import pytest
from conftest import shared_data

from daaam_cli.artifacts import layout
from daaam_cli.artifacts.frames import iter_frames, read_poses
from daaam_cli.ingest.poses import graph, level
from daaam_cli.ingest.poses.config import PoseEstimateConfig
from daaam_cli.ingest.poses.estimator import PoseEstimator
from daaam_cli.ingest.poses.loops import LoopClosure

SEVEN = "7scenes_redkitchen_tsdf"
# Quarter resolution, 3 cm voxels: a few times faster than the defaults, enough for short clips.
FAST = ("--set", "ingest.estimate.resolution_scale=0.25", "--set", "ingest.estimate.voxel_size_m=0.03")


def ate_rmse(est: np.ndarray, gt: np.ndarray) -> float:
    """Camera-position RMSE after the best rigid alignment (Umeyama without scale)."""
    P, Q = est[:, :3, 3], gt[:, :3, 3]
    mp, mq = P.mean(0), Q.mean(0)
    U, _, Vt = np.linalg.svd((P - mp).T @ (Q - mq))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    return float(np.sqrt(np.mean(np.sum(((R @ (P - mp).T).T + mq - Q) ** 2, axis=1))))


def fast_cfg() -> PoseEstimateConfig:
    return PoseEstimateConfig(resolution_scale=0.25, voxel_size_m=0.03)


def pose_less_copy(dst: Path, indices: list[int], zero_depth: set[int] = frozenset()) -> Path:  # type: ignore[assignment]
    """A 7-Scenes folder of the given frames (renumbered) without pose files; frames in
    ``zero_depth`` get an all-zero depth image."""
    import cv2

    src = shared_data(SEVEN)
    (dst / "frames").mkdir(parents=True)
    (dst / "camera-intrinsics.txt").write_bytes((src / "camera-intrinsics.txt").read_bytes())
    for k, i in enumerate(indices):
        base = src / "frames" / f"frame-{i:06d}"
        os.symlink(f"{base}.color.jpg", dst / "frames" / f"frame-{k:06d}.color.jpg")
        if k in zero_depth:
            cv2.imwrite(str(dst / "frames" / f"frame-{k:06d}.depth.png"), np.zeros((480, 640), np.uint16))
        else:
            os.symlink(f"{base}.depth.png", dst / "frames" / f"frame-{k:06d}.depth.png")
    return dst


def gt_poses(indices: list[int]) -> np.ndarray:
    src = shared_data(SEVEN)
    return np.asarray([np.loadtxt(src / "frames" / f"frame-{i:06d}.pose.txt") for i in indices])


# -- parts -------------------------------------------------------------------------------------

def _pose(yaw: float, t: tuple[float, float, float]) -> np.ndarray:
    T = np.eye(4)
    c, s = np.cos(yaw), np.sin(yaw)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:3, 3] = t
    return T


def test_a_loop_closure_pulls_a_drifted_square_back() -> None:
    # A 4 m square; tracking drifts 2 cm along x per metre. A loop from the last keyframe to the
    # first (where the camera truly is again) takes the drift out.
    true = [_pose(0.0, (x, y, 0.0)) for x, y in [(0, 0), (1, 0), (1, 1), (0, 1), (0, 0)]]
    drift = [T.copy() for T in true]
    for k, T in enumerate(drift):
        T[0, 3] += 0.02 * k
    loop = LoopClosure(0, 4, np.linalg.inv(true[0]) @ true[4], 0.8, 0.005)
    out = graph.optimise(drift, [False] * 5, [loop])
    assert np.linalg.norm(out[4][:3, 3] - true[4][:3, 3]) < 0.025  # of 0.08 m
    assert np.linalg.norm(drift[4][:3, 3] - true[4][:3, 3]) > 0.07
    # A wildly wrong loop is absorbed by the robust kernel: the trajectory barely moves.
    wrong = LoopClosure(0, 4, _pose(1.5, (3.0, -2.0, 1.0)), 0.8, 0.005)
    kept = graph.optimise(true, [False] * 5, [wrong])
    assert max(np.linalg.norm(a[:3, 3] - b[:3, 3]) for a, b in zip(kept, true, strict=True)) < 0.05
    # Frames between keyframes follow the interpolated correction.
    frames = graph.propagate({0: drift[0], 2: drift[1] @ _pose(0, (0.5, 0, 0)), 4: drift[2]}, [0, 4], [drift[0], drift[2]],
                             [true[0], true[2]])
    assert np.allclose(frames[4], true[2])


def test_levelling_puts_the_floor_normal_on_z() -> None:
    rng = np.random.default_rng(0)
    up = np.array([0.2, -0.9, 0.3])
    up /= np.linalg.norm(up)
    floor = rng.uniform(-2, 2, (1500, 3))
    floor -= np.outer(floor @ up + 1.2, up)  # the plane up·x = -1.2
    side = np.cross(up, [1.0, 0.0, 0.0])
    side /= np.linalg.norm(side)
    wall = rng.uniform(-2, 2, (1000, 3))
    wall -= np.outer(wall @ side - 1.0, side)  # a vertical wall: side·x = 1
    n, d = level.floor_plane(np.concatenate([floor, wall]), up + np.array([0.1, 0.0, 0.0]))
    assert n @ up > 0.999 and abs(d - 1.2) < 0.01
    R = level.levelling(n)[:3, :3]
    assert np.allclose(R @ up, [0, 0, 1], atol=2e-3)


# -- the estimator on real frames -------------------------------------------------------------

def test_tracking_real_frames_against_ground_truth() -> None:
    root = shared_data(SEVEN)
    import cv2

    indices = list(range(0, 60))
    est = PoseEstimator(fast_cfg(), np.loadtxt(root / "camera-intrinsics.txt"), 640, 480)
    for i in indices:
        base = root / "frames" / f"frame-{i:06d}"
        rgb = cv2.cvtColor(cv2.imread(f"{base}.color.jpg"), cv2.COLOR_BGR2RGB)
        d = cv2.imread(f"{base}.depth.png", cv2.IMREAD_UNCHANGED)
        depth = np.where(d == 65535, 0, d).astype(np.float32) / 1000.0
        causal = est.add(rgb, depth)
        assert causal is not None
    result = est.finish()
    assert result.ok.all() and result.keyframes >= 3
    assert ate_rmse(result.T_world_cam, gt_poses(indices)) < 0.03
    assert 0.5 < float(result.confidence.mean()) <= 1.0
    # Levelled: the 7-Scenes gravity file, carried into the estimated world, points down −z.
    g_world = np.loadtxt(root / "gravity-direction.txt")
    T_gt0 = gt_poses([0])[0]
    g_cam0 = T_gt0[:3, :3].T @ g_world
    g_est = result.T_world_cam[0][:3, :3] @ g_cam0
    assert g_est[2] / np.linalg.norm(g_est) < -0.97


# -- ingest -----------------------------------------------------------------------------------

def test_a_bag_without_tf_ingests_with_estimated_poses(daaam, tmp_path: Path) -> None:  # noqa: ANN001
    shared_data(SEVEN)
    scene = bf.load_7scenes(30)
    bag = bf.write_bag(tmp_path / "rec.bag", scene, bf.BagSpec(pose="none", imu=True))
    run = tmp_path / "run"
    rc, out, err = daaam("ingest", bag.path, "--out", run, *FAST)
    assert rc == 0, err
    assert "poses" in out and "estimated (RGB-D odometry, 0 loop closures)" in " ".join(out.split())
    summary = json.loads((run / layout.INGEST_SUMMARY).read_text())
    assert summary["poses"]["source"] == "estimated" and summary["poses"]["frames_flagged"] == 0
    assert summary["up_world"] == [0.0, 0.0, 1.0] and summary["poses"]["up_from"] == "IMU gravity"
    assert summary["streams"]["imu"] == bf.IMU_TOPIC
    run_json = json.loads((run / "run.json").read_text())
    assert run_json["stages"]["ingest"]["result"]["poses"]["method"].startswith("RGB-D odometry")
    stamps, T = read_poses(run / layout.FRAMES)
    assert len(T) == 30 and np.isfinite(T).all()
    assert ate_rmse(T, bag.T_world_cam) < 0.03
    # Levelled by the IMU: true gravity, seen from each camera, points down −z in the estimated world.
    for k in (0, 29):
        g_cam = scene.T_scene_cam[k][:3, :3].T @ (-scene.up_scene)
        assert (T[k][:3, :3] @ g_cam)[2] < -0.995
    assert not (run / layout.FRAMES_UNPOSED).exists()
    # --poses given refuses the same bag, naming what is missing.
    rc, _, err = daaam("ingest", bag.path, "--out", tmp_path / "run2", "--poses", "given")
    assert rc == 2 and "no pose source" in err


def test_lost_tracking_is_flagged_and_left_out(daaam, tmp_path: Path) -> None:  # noqa: ANN001
    # Frames 0-24 of the kitchen, then 8 frames from elsewhere (frame 500 on: another view), then
    # 25-39: the jump cannot be tracked; afterwards the camera is back where the model is.
    indices = list(range(25)) + list(range(500, 508)) + list(range(25, 40))
    src = pose_less_copy(tmp_path / "kitchen", indices)
    run = tmp_path / "run"
    rc, out, err = daaam("ingest", src, "--out", run, *FAST)
    assert rc == 0, err
    summary = json.loads((run / layout.INGEST_SUMMARY).read_text())
    flagged = summary["poses"]["flagged_ranges"]
    assert flagged and flagged[0][0] == 25 and 25 + 6 <= flagged[0][1] <= 32, flagged
    assert "tracking lost for frames 25–" in err
    kept = [f.index for f in iter_frames(run / layout.FRAMES, with_images=False)]
    assert 25 not in kept and 24 in kept and 39 in kept
    ok = np.asarray(kept)
    est = np.asarray([f.T_world_cam for f in iter_frames(run / layout.FRAMES, with_images=False)])
    assert ate_rmse(est, gt_poses([indices[k] for k in ok])) < 0.04


def test_a_track_that_never_rejoins_is_flagged(daaam, tmp_path: Path) -> None:  # noqa: ANN001
    # 25 kitchen frames, then 16 from elsewhere: after 5 failed frames the model restarts there,
    # but no loop closure joins that new track to the first, so its poses mean nothing here.
    indices = list(range(25)) + list(range(500, 516))
    src = pose_less_copy(tmp_path / "kitchen", indices)
    run = tmp_path / "run"
    rc, _, err = daaam("ingest", src, "--out", run, *FAST, "--set", "ingest.estimate.max_lost_frames=5")
    assert rc == 0, err
    poses = json.loads((run / layout.INGEST_SUMMARY).read_text())["poses"]
    assert poses["flagged_ranges"] == [[25, 40]] and poses["model_restarts"] == 1, poses
    assert [f.index for f in iter_frames(run / layout.FRAMES, with_images=False)] == list(range(25))


def test_recordings_without_depth_are_refused(daaam, tmp_path: Path) -> None:  # noqa: ANN001
    src = pose_less_copy(tmp_path / "flat", list(range(30)), zero_depth=set(range(3, 30)))
    rc, _, err = daaam("ingest", src, "--out", tmp_path / "run")
    assert rc == 2 and "Traceback" not in err
    assert len([ln for ln in err.strip().splitlines() if ln.strip()]) == 1, err
    assert "poses cannot be estimated without depth" in err and str(src) in err
    assert not (tmp_path / "run").exists()


# -- COLMAP -----------------------------------------------------------------------------------

def test_colmap_export_reads_back_and_ingests_with_the_same_poses(daaam, tmp_path: Path) -> None:  # noqa: ANN001
    import pycolmap

    # Estimated poses: rigid to float precision (the 7-Scenes files' rotations are orthonormal only
    # to 4e-4, and COLMAP stores quaternions; the export takes the nearest rotation).
    root = shared_data(SEVEN)
    src = pose_less_copy(tmp_path / "seven", list(range(8)))
    run = tmp_path / "run"
    assert daaam("ingest", src, "--out", run, *FAST)[0] == 0
    rc, _, err = daaam("export", run, "--format", "colmap")
    assert rc == 0, err
    model = run / "export" / "colmap"
    rec = pycolmap.Reconstruction(str(model / "sparse" / "0"))
    _, T = read_poses(run / layout.FRAMES)
    assert rec.num_images() == 8 and rec.num_cameras() == 1
    cam = next(iter(rec.cameras.values()))
    assert np.allclose(cam.params, [585, 585, 320.5, 240.5])  # COLMAP's pixel-centre convention
    for im in rec.images.values():
        k = int(im.name.split("-")[1].split(".")[0])
        T_cw = np.eye(4)
        T_cw[:3] = im.cam_from_world().matrix()
        np.testing.assert_allclose(np.linalg.inv(T_cw), T[k], atol=1e-6)
        assert (model / "images" / im.name).read_bytes() == (root / "frames" / f"frame-{k:06d}.color.jpg").read_bytes()
    # The folder ingests as a COLMAP dataset with those poses.
    run2 = tmp_path / "run2"
    rc, out, err = daaam("ingest", model, "--out", run2)
    assert rc == 0 and "(colmap)" in out, err
    _, T2 = read_poses(run2 / layout.FRAMES)
    np.testing.assert_allclose(T2, T, atol=1e-6)
    frame = next(iter_frames(run2 / layout.FRAMES))
    assert (frame.intrinsics.cx, frame.intrinsics.cy) == (320.0, 240.0)
    # A model whose image names match no file: one line naming the first missing one.
    (model / "images" / "frame-000000.jpg").rename(model / "images" / "renamed.jpg")
    rc, _, err = daaam("ingest", model, "--out", tmp_path / "run3")
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert "'frame-000000.jpg'" in err and "1 of its 8 images" in err


@pytest.mark.parametrize("mode", ["given", "estimate"])
def test_pose_modes_on_a_posed_folder(daaam, tmp_path: Path, mode: str) -> None:  # noqa: ANN001
    root = shared_data(SEVEN)
    src = tmp_path / "seven"
    (src / "frames").mkdir(parents=True)
    (src / "camera-intrinsics.txt").write_bytes((root / "camera-intrinsics.txt").read_bytes())
    for i in range(12):
        for ext in ("color.jpg", "depth.png", "pose.txt"):
            os.symlink(root / "frames" / f"frame-{i:06d}.{ext}", src / "frames" / f"frame-{i:06d}.{ext}")
    run = tmp_path / "run"
    rc, _, err = daaam("ingest", src, "--out", run, "--poses", mode, *FAST)
    assert rc == 0, err
    summary = json.loads((run / layout.INGEST_SUMMARY).read_text())
    _, T = read_poses(run / layout.FRAMES)
    if mode == "given":
        assert summary["poses"] == {"source": "given"}
        np.testing.assert_allclose(T, gt_poses(list(range(12))))
    else:
        assert summary["poses"]["source"] == "estimated"
        assert np.allclose(T[0][:3, 3], 0.0)  # the estimated world starts at the first camera
    rc, _, err = daaam("ingest", src, "--out", tmp_path / "bad", "--poses", "guess")
    assert rc == 2 and "ingest.poses is 'guess'; choose from auto, given, estimate" in err


def test_the_pipeline_line_says_the_poses_were_estimated() -> None:
    from daaam_cli.cli.summaries import _estimated_poses

    given = _estimated_poses({"poses": {"source": "given"}})
    estimated = _estimated_poses({"poses": {"source": "estimated", "loop_closures": 3, "frames_flagged": 2}})
    assert given == "" and estimated == "; poses: estimated (RGB-D odometry, 3 loop closures), 2 frames flagged"
