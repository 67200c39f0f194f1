"""Dataset-folder sources on the real data in ../shared/data (TUM, 7-Scenes/3DMatch, Replica, ICL/Open3D)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
from conftest import shared_data

from daaam_cli.artifacts.frames import frames_info, iter_frames, read_poses
from daaam_cli.errors import InputError
from daaam_cli.ingest.config import IngestConfig
from daaam_cli.sources import folders
from daaam_cli.sources.registry import detect_format

SEVEN = "7scenes_redkitchen_tsdf"


def _ingest_ok(daaam, src: Path, run: Path, *extra: object) -> dict:
    rc, out, err = daaam("ingest", src, "--out", run, *extra)
    assert rc == 0, err
    return json.loads((run / "ingest" / "summary.json").read_text())


def _ingest_fails(daaam, src: Path, run: Path, *must_contain: str) -> str:
    rc, out, err = daaam("ingest", src, "--out", run)
    assert rc == 2, (out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in err
    for text in must_contain:
        assert text in lines[0], lines[0]
    assert not run.exists()
    return lines[0]


def _rgb_cv2(path: Path) -> np.ndarray:
    return cv2.cvtColor(cv2.imread(str(path), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)


def _depth_cv2(path: Path, unit_m: float) -> np.ndarray:
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert raw.dtype == np.uint16
    return np.where(raw == 65535, 0.0, raw.astype(np.float32) * np.float32(unit_m)).astype(np.float32)


# -- 7-Scenes (the must-show) ---------------------------------------------------------------

def test_7scenes_ingest_1000_frames_poses_exact_and_up(daaam, tmp_path):
    src = shared_data(SEVEN)
    run = tmp_path / "RUN"
    summary = _ingest_ok(daaam, src, run)
    assert summary["format"] == "7scenes" and summary["frames"] == 1000
    assert summary["rate_hz"] == pytest.approx(30.0) and summary["image_size"] == [640, 480]
    assert any("folder_rate_hz" in n for n in summary["notes"])

    stamps, T = read_poses(run / "ingest" / "frames.parquet")
    assert T.shape == (1000, 4, 4)
    for i in range(1000):
        assert np.array_equal(T[i], np.loadtxt(src / "frames" / f"frame-{i:06d}.pose.txt")), i
    assert np.array_equal(stamps, np.round(np.arange(1000) * 1e9 / 30).astype(np.int64))

    info = frames_info(run / "ingest" / "frames.parquet")
    g = np.loadtxt(src / "gravity-direction.txt")
    np.testing.assert_allclose(info.up_world, -g / np.linalg.norm(g), atol=1e-12)
    assert info.extra["source_format"] == "7scenes"
    assert info.extra["streams"]["poses"] == "frames/frame-*.pose.txt"
    assert info.platform == "handheld" and summary["platform"] == "handheld"

    # Decoded images equal cv2's decoding of the original files; frame 33 holds 65535 (no reading) pixels.
    raw33 = cv2.imread(str(src / "frames" / "frame-000033.depth.png"), cv2.IMREAD_UNCHANGED)
    assert (raw33 == 65535).any()
    for frame in iter_frames(run / "ingest" / "frames.parquet", start=32, stop=35):
        stem = src / "frames" / f"frame-{frame.index:06d}"
        assert frame.intrinsics.fx == 585.0 and frame.intrinsics.cx == 320.0 and frame.intrinsics.cy == 240.0
        assert np.array_equal(frame.rgb, _rgb_cv2(Path(f"{stem}.color.jpg")))
        assert np.array_equal(frame.depth_m, _depth_cv2(Path(f"{stem}.depth.png"), 1e-3))
        assert frame.depth_m.max() < 10.0  # 65535 mm is "invalid", never 65.5 m


def test_7scenes_frames_subfolder_and_bytes_kept():
    src = shared_data(SEVEN) / "frames"
    assert detect_format(src) == "7scenes"
    source = folders.open_7scenes(src, IngestConfig(max_frames=2))
    assert len(source.entries) == 1000 and source.info.up_world is not None
    frame = next(source.frames())
    assert frame.rgb_encoding == "jpeg" and frame.depth_encoding == "png16" and frame.depth_unit_m == 1e-3
    assert frame.rgb_bytes == (src / "frame-000000.color.jpg").read_bytes()
    assert frame.depth_bytes == (src / "frame-000000.depth.png").read_bytes()


def test_3dmatch_top_and_sequence_folder(daaam, tmp_path):
    top = shared_data("3dmatch_nvblox")
    numbers = [0, 1, 2, 116, 422]
    for i, src in enumerate((top, top / "seq-01")):
        run = tmp_path / f"RUN{i}"
        summary = _ingest_ok(daaam, src, run)
        assert summary["frames"] == 5 and summary["up_world"] is None
        stamps, T = read_poses(run / "ingest" / "frames.parquet")
        assert list(stamps) == [round(n * 1e9 / 30) for n in numbers]
        for k, n in enumerate(numbers):
            assert np.array_equal(T[k], np.loadtxt(top / "seq-01" / f"frame-{n:06d}.pose.txt"))
    frames = list(iter_frames(run / "ingest" / "frames.parquet", stop=2))
    assert frames[0].intrinsics.fx == pytest.approx(570.342205) and frames[0].intrinsics.cx == 320.0
    assert (frames[0].intrinsics.width, frames[0].intrinsics.height) == (640, 480)
    for f, n in zip(frames, numbers, strict=False):
        stem = top / "seq-01" / f"frame-{n:06d}"
        assert np.array_equal(f.rgb, _rgb_cv2(Path(f"{stem}.color.png")))
        assert np.array_equal(f.depth_m, _depth_cv2(Path(f"{stem}.depth.png"), 1e-3))


# -- Replica / NICE-SLAM --------------------------------------------------------------------

def test_replica_top_and_scene_folder(daaam, tmp_path):
    top = shared_data("replica_office0_nvblox")
    traj = np.loadtxt(top / "office0" / "traj.txt").reshape(-1, 4, 4)
    for i, src in enumerate((top, top / "office0")):
        assert detect_format(src) == "replica"
        run = tmp_path / f"RUN{i}"
        summary = _ingest_ok(daaam, src, run)
        assert summary["frames"] == 4 and summary["image_size"] == [1200, 680]
        _, T = read_poses(run / "ingest" / "frames.parquet")
        assert np.array_equal(T, traj[:4])
    frames = list(iter_frames(run / "ingest" / "frames.parquet"))
    intr = frames[0].intrinsics
    assert (intr.fx, intr.fy, intr.cx, intr.cy) == (600.0, 600.0, 599.5, 339.5)
    for f in frames:
        res = top / "office0" / "results"
        assert np.array_equal(f.rgb, _rgb_cv2(res / f"frame{f.index:06d}.jpg"))
        assert np.array_equal(f.depth_m, _depth_cv2(res / f"depth{f.index:06d}.png", 1 / 6553.5))
        assert 1.0 < f.depth_m[f.depth_m > 0].min() and f.depth_m.max() < 4.0


# -- ICL-NUIM / Open3D ----------------------------------------------------------------------

def _redwood_log(path: Path) -> np.ndarray:
    rows = [ln.split() for ln in path.read_text().splitlines() if ln.strip()]
    return np.array([[float(v) for v in r] for r in rows if len(r) == 4]).reshape(-1, 4, 4)


def test_icl_livingroom_211_frames(daaam, tmp_path):
    src = shared_data("open3d_testdata/livingroom1_clean_micro")
    run = tmp_path / "RUN"
    summary = _ingest_ok(daaam, src, run, "--set", "ingest.row_group_frames=256")
    assert summary["format"] == "icl" and summary["frames"] == 211
    assert summary["streams"]["intrinsics"].endswith("camera_primesense.json")
    _, T = read_poses(run / "ingest" / "frames.parquet")
    assert np.array_equal(T, _redwood_log(src / "trajectory_reconstruction.log"))
    f = next(iter_frames(run / "ingest" / "frames.parquet", start=100, stop=101))
    assert (f.intrinsics.fx, f.intrinsics.fy, f.intrinsics.cx, f.intrinsics.cy) == (525.0, 525.0, 319.5, 239.5)
    assert np.array_equal(f.rgb, _rgb_cv2(src / "image" / "00100.jpg"))
    assert np.array_equal(f.depth_m, _depth_cv2(src / "depth" / "00100.png", 1e-3))


def test_icl_5frames_prefers_trajectory_log_and_match_file():
    src = shared_data("open3d_testdata/RGBD_icl_livingroom_5frames")
    source = folders.open_icl(src, IngestConfig())
    assert source.info.streams["poses"] == "trajectory.log"  # not odometry.log
    assert [e.rgb.name for e in source.entries] == [f"{i:05d}.jpg" for i in range(5)]
    frames = list(source.frames())
    T = _redwood_log(src / "trajectory.log")
    assert len(frames) == 5 and all(np.array_equal(f.T_world_cam, T[k]) for k, f in enumerate(frames))


def test_slambook_ch5_is_not_a_supported_layout(daaam, tmp_path):
    # ch5_rgbd: colour/*.png, depth/*.pgm, pose.txt without stamps or an intrinsics file (K is only in
    # the book's C++ source) — none of the dataset layouts.
    _ingest_fails(daaam, shared_data("slambook2_rgbd/ch5_rgbd"), tmp_path / "RUN", "not a known layout",
                  "7-Scenes", "TUM RGB-D")


# -- TUM RGB-D (built from real TUM frames and the real fr1/xyz ground truth) ----------------

def _tum_folder(tmp_path: Path, name: str = "rgbd_dataset_freiburg1_xyz") -> Path:
    pair = shared_data("slambook2_rgbd/ch7_tum_pair")
    single = shared_data("open3d_testdata/single_frames_real")
    gt = shared_data("tum_trajectories_and_bags_evo/trajectories/freiburg1_xyz-groundtruth.txt")
    root = tmp_path / name
    (root / "rgb").mkdir(parents=True)
    (root / "depth").mkdir()
    colours = [pair / "1.png", pair / "2.png", single / "TUM_color.png"]
    depths = [pair / "1_depth.png", pair / "2_depth.png", single / "TUM_depth.png"]
    # Real fr1/xyz depth stamps (from the RGBD-SLAM estimate); colour 8 ms later, as in TUM.
    depth_s = ["1305031102.160407", "1305031102.194330", "1305031102.226738"]
    rgb_s = ["1305031102.168407", "1305031102.202330", "1305031102.234738", "1305031102.262000"]
    rgb_lines, depth_lines = ["# color images"], ["# depth maps"]
    for k, (c, d) in enumerate(zip(colours, depths, strict=True)):
        shutil.copy(c, root / "rgb" / f"{rgb_s[k]}.png")
        shutil.copy(d, root / "depth" / f"{depth_s[k]}.png")
        depth_lines.append(f"{depth_s[k]} depth/{depth_s[k]}.png")
    # A colour image with no depth partner (dropped, unpaired).
    shutil.copy(colours[0], root / "rgb" / f"{rgb_s[3]}.png")
    rgb_lines += [f"{s} rgb/{s}.png" for s in rgb_s[:4]]
    (root / "rgb.txt").write_text("\n".join(rgb_lines) + "\n")
    (root / "depth.txt").write_text("\n".join(depth_lines) + "\n")
    shutil.copy(gt, root / "groundtruth.txt")
    return root


def _tum_expected_pose(gt: Path, stamp_s: float) -> np.ndarray:
    from scipy.spatial.transform import Rotation, Slerp

    data = np.loadtxt(gt)
    k = int(np.searchsorted(data[:, 0], stamp_s))
    a, b = data[k - 1], data[k]
    alpha = (stamp_s - a[0]) / (b[0] - a[0])
    R = Slerp([0.0, 1.0], Rotation.from_quat([a[4:8], b[4:8]]))([alpha]).as_matrix()[0]
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = (1 - alpha) * a[1:4] + alpha * b[1:4]
    return T


def test_tum_folder_pairs_interpolates_and_uses_fr1_intrinsics(daaam, tmp_path):
    src = _tum_folder(tmp_path)
    assert detect_format(src) == "tum"
    run = tmp_path / "RUN"
    summary = _ingest_ok(daaam, src, run)
    assert summary["frames"] == 3 and summary["candidates"] == 4 and summary["dropped_no_pair"] == 1
    stamps, T = read_poses(run / "ingest" / "frames.parquet")
    assert list(stamps) == [1305031102168407000, 1305031102202330000, 1305031102234738000]
    for k, ns in enumerate(stamps):
        np.testing.assert_allclose(T[k], _tum_expected_pose(src / "groundtruth.txt", ns / 1e9), atol=2e-6)
    frames = list(iter_frames(run / "ingest" / "frames.parquet"))
    intr = frames[0].intrinsics
    assert (intr.fx, intr.fy, intr.cx, intr.cy) == (517.3, 516.5, 318.6, 255.3) and len(intr.distortion) == 5
    assert frames[0].depth_m.max() == pytest.approx(42819 / 5000, rel=1e-6)
    assert np.array_equal(frames[2].depth_m, _depth_cv2(
        shared_data("open3d_testdata/single_frames_real/TUM_depth.png"), 1 / 5000))
    assert json.loads((run / "ingest" / "summary.json").read_text())["streams"]["intrinsics"] == "TUM freiburg1 default"
    assert summary["platform"] == "handheld"


def test_tum_pioneer_sequences_are_robots():
    from daaam_cli.sources.folders import tum_platform

    assert tum_platform(Path("rgbd_dataset_freiburg2_pioneer_360")) == "robot"
    assert tum_platform(Path("rgbd_dataset_freiburg1_xyz")) == "handheld"


def test_tum_camera_yaml_overrides_folder_name_and_pose_tolerance(tmp_path):
    src = _tum_folder(tmp_path, "my_tum_copy")
    with pytest.raises(InputError, match="camera.yaml"):
        folders.open_tum(src, IngestConfig())
    (src / "camera.yaml").write_text("%YAML:1.0\nCamera.fx: 520.9\nCamera.fy: 521.0\nCamera.cx: 325.1\n"
                                     "Camera.cy: 249.7\nCamera.width: 640\nCamera.height: 480\n")
    source = folders.open_tum(src, IngestConfig())
    assert (source.intrinsics.fx, source.intrinsics.cy) == (520.9, 249.7)
    # An extra colour/depth pair 12 s before the ground truth starts has no pose: dropped and counted.
    rgb = src / "rgb.txt"
    shutil.copy(src / "rgb" / "1305031102.168407.png", src / "rgb" / "1305031090.000000.png")
    shutil.copy(src / "depth" / "1305031102.160407.png", src / "depth" / "1305031090.000000.png")
    rgb.write_text("1305031090.000000 rgb/1305031090.000000.png\n" + rgb.read_text())
    depth = src / "depth.txt"
    depth.write_text("1305031090.000000 depth/1305031090.000000.png\n" + depth.read_text())
    source = folders.open_tum(src, IngestConfig())
    assert source.stats.dropped_no_pose == 1 and len(source.entries) == 3


# -- bad inputs: exit 2, one line naming the file, no run directory --------------------------

def _seven_copy(tmp_path: Path, n: int = 3) -> Path:
    src = shared_data(SEVEN)
    root = tmp_path / "seven"
    (root / "frames").mkdir(parents=True)
    for name in ("camera-intrinsics.txt", "gravity-direction.txt"):
        shutil.copy(src / name, root / name)
    for i in range(n):
        for suffix in ("color.jpg", "depth.png", "pose.txt"):
            shutil.copy(src / "frames" / f"frame-{i:06d}.{suffix}", root / "frames" / f"frame-{i:06d}.{suffix}")
    return root


def test_bad_wrong_layout(daaam, tmp_path):
    src = tmp_path / "photos"
    src.mkdir()
    (src / "a.jpg").write_bytes(b"not really")
    _ingest_fails(daaam, src, tmp_path / "RUN", "not a known layout", "Replica", "ICL-NUIM")


def test_bad_missing_pose_file(daaam, tmp_path):
    src = _seven_copy(tmp_path)
    (src / "frames" / "frame-000001.pose.txt").unlink()
    _ingest_fails(daaam, src, tmp_path / "RUN", "frame-000001.pose.txt", "missing")


@pytest.mark.parametrize("content, expect", [
    ("1 0 0 0\n0 1 0 0\n0 0 nan 0\n0 0 0 1\n", "line 3"),
    ("1 0 0 0\n0 2 0 0\n0 0 1 0\n0 0 0 1\n", "not a rigid"),
    ("1 0 0 0\n0 1 0 0\n0 0 1 x\n0 0 0 1\n", "line 3"),
    ("1 0 0 0\n0 1 0 0\n", "found 2 rows"),
])
def test_bad_pose_values(daaam, tmp_path, content, expect):
    src = _seven_copy(tmp_path)
    (src / "frames" / "frame-000002.pose.txt").write_text(content)
    _ingest_fails(daaam, src, tmp_path / "RUN", "frame-000002.pose.txt", expect)


def test_bad_missing_intrinsics(daaam, tmp_path):
    src = _seven_copy(tmp_path)
    (src / "camera-intrinsics.txt").unlink()
    _ingest_fails(daaam, src, tmp_path / "RUN", "camera-intrinsics.txt", "not found")


@pytest.mark.parametrize("kind, expect", [("8bit", "8-bit grayscale PNG"), ("rgb16", "16-bit RGB PNG"),
                                          ("jpeg", "not a PNG")])
def test_bad_depth_encoding(daaam, tmp_path, kind, expect):
    src = _seven_copy(tmp_path)
    path = src / "frames" / "frame-000001.depth.png"
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if kind == "8bit":
        cv2.imwrite(str(path), (raw // 16).astype(np.uint8))
    elif kind == "rgb16":
        cv2.imwrite(str(path), np.dstack([raw, raw, raw]))
    else:
        path.write_bytes(cv2.imencode(".jpg", (raw // 16).astype(np.uint8))[1].tobytes())
    _ingest_fails(daaam, src, tmp_path / "RUN", "frame-000001.depth.png", expect, "16-bit single-channel")


def test_bad_depth_size(daaam, tmp_path):
    src = _seven_copy(tmp_path)
    path = src / "frames" / "frame-000002.depth.png"
    cv2.imwrite(str(path), cv2.imread(str(path), cv2.IMREAD_UNCHANGED)[:240, :320])
    _ingest_fails(daaam, src, tmp_path / "RUN", "frame-000002.depth.png", "320x240", "640x480")


def test_bad_replica_trajectory_line(daaam, tmp_path):
    top = shared_data("replica_office0_nvblox")
    src = tmp_path / "office0"
    shutil.copytree(top / "office0", src)
    shutil.copy(top / "cam_params.json", tmp_path / "cam_params.json")
    lines = (src / "traj.txt").read_text().splitlines()
    lines[2] = " ".join(["nan"] * 16)
    (src / "traj.txt").write_text("\n".join(lines) + "\n")
    _ingest_fails(daaam, src, tmp_path / "RUN", "traj.txt", "line 3", "non-finite")


def test_bad_tum_missing_groundtruth(daaam, tmp_path):
    src = _tum_folder(tmp_path)
    (src / "groundtruth.txt").unlink()
    _ingest_fails(daaam, src, tmp_path / "RUN", "groundtruth.txt", "missing")


def test_image_header_readers():
    src = shared_data(SEVEN) / "frames"
    assert folders.jpeg_size((src / "frame-000000.color.jpg").read_bytes()) == (640, 480)
    assert folders.png_header((src / "frame-000000.depth.png").read_bytes()) == (640, 480, 16, 0)
    assert folders.jpeg_size(b"\xff\xd8\xff") is None and folders.png_header(b"\x89PNG") is None


def test_decode_depth_u16_max_is_invalid():
    from daaam_cli.artifacts.frames import decode_depth

    raw = np.array([[0, 1000], [65535, 65534]], dtype=np.uint16)
    expected = np.array([[0.0, 1.0], [0.0, 65.534]], dtype=np.float32)
    np.testing.assert_allclose(decode_depth("raw_u16", raw.tobytes(), 1e-3, 2, 2), expected, rtol=1e-6)
    png = cv2.imencode(".png", raw)[1].tobytes()
    np.testing.assert_allclose(decode_depth("png16", png, 1e-3, 2, 2), expected, rtol=1e-6)
