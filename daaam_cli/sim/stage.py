"""Wiring of ``daaam sim``: scene → tour → events → render every frame → recording + ground truth + questions.

Outputs in the output folder: ``recording.mcap``, ``ground_truth.json``, ``questions.json`` and
``sim_config.yaml`` (the resolved ``sim`` section). All are written atomically; when all exist
and were made by the same config and version, the run is skipped unless ``force``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from daaam_cli import __version__
from daaam_cli.artifacts.atomic import write_json_atomic, write_text_atomic
from daaam_cli.core.config_fields import config_hash
from daaam_cli.core.geometry import invert_T, matrix_to_quat_wxyz
from daaam_cli.core.types import CameraIntrinsics
from daaam_cli.errors import ConfigError, InputError
from daaam_cli.sim import names
from daaam_cli.sim.config import SimConfig
from daaam_cli.sim.world import T_base_cam_of, check_config, intrinsics_of, sensor_images, static_transforms
from daaam_cli.sim.writer import RecordingWriter

RECORDING = "recording.mcap"
GROUND_TRUTH = "ground_truth.json"
QUESTIONS = "questions.json"
SIM_CONFIG = "sim_config.yaml"
OUTPUTS = (RECORDING, GROUND_TRUTH, QUESTIONS, SIM_CONFIG)


@dataclass
class SimOutcome:
    out_dir: Path
    skipped: bool
    frames: int = 0
    duration_s: float = 0.0
    rooms: list[str] = field(default_factory=list)
    objects: int = 0
    classes: int = 0
    events: list[str] = field(default_factory=list)
    questions: int = 0
    seconds: float = 0.0
    render_seconds: float = 0.0
    recording_bytes: int = 0


def sim_section(cfg: Any) -> SimConfig:
    return cfg.sim if hasattr(cfg, "sim") else cfg


def known_presets() -> list[str]:
    from daaam_cli.configuration import packaged_configs

    return [name[len("sim_"):] for name in packaged_configs("sim_")]


def load_preset(name: str) -> dict[str, Any]:
    """The partial config of ``configs/sim_<name>.yaml``."""
    import yaml

    from daaam_cli.configuration import CONFIG_DIR

    path = CONFIG_DIR.joinpath(f"sim_{name}.yaml")
    if not path.is_file():
        raise ConfigError(f"unknown sim preset '{name}'; known: {', '.join(known_presets())} (files configs/sim_NAME.yaml)")
    data = yaml.safe_load(path.read_text()) or {}
    if not isinstance(data, dict) or set(data) - {"sim"}:
        raise ConfigError(f"preset '{path}': expected a mapping with only a 'sim' section")
    return data


def _up_to_date(out_dir: Path, chash: str) -> bool:
    if not all((out_dir / name).is_file() for name in OUTPUTS):
        return False
    try:
        gt = json.loads((out_dir / GROUND_TRUTH).read_text())
    except (OSError, ValueError):
        return False
    return gt.get("config_hash") == chash and gt.get("producer", {}).get("version") == __version__


def stamp_ns(sim: SimConfig, t_s: float) -> int:
    """Message stamp of sim time ``t_s``: the time origin plus ``t_s`` (integer nanoseconds)."""
    return sim.time_origin_ns + round(t_s * 1e9)


def _producer() -> dict[str, str]:
    return {"name": "daaam sim", "version": __version__}


def _write_config(out_dir: Path, sim: SimConfig) -> None:
    import yaml

    write_text_atomic(out_dir / SIM_CONFIG, yaml.safe_dump({"sim": dataclasses.asdict(sim)}, sort_keys=False))


def _topic_table(with_instance: bool) -> dict[str, str]:
    t = {"color": names.TOPIC_COLOR, "depth": names.TOPIC_DEPTH, "camera_info": names.TOPIC_INFO,
         "tf": names.TOPIC_TF, "tf_static": names.TOPIC_TF_STATIC}
    if with_instance:
        t["instance"] = names.TOPIC_INSTANCE
    return t


def _intrinsics_dict(intr: CameraIntrinsics) -> dict[str, Any]:
    return {"width": intr.width, "height": intr.height, "fx": intr.fx, "fy": intr.fy, "cx": intr.cx, "cy": intr.cy,
            "distortion_model": "plumb_bob", "distortion": list(intr.distortion), "depth_unit_m": 0.001}


def _camera_dict(sim: SimConfig) -> dict[str, Any]:
    return {"frame_id": names.OPTICAL_FRAME, "base_frame": names.BASE_FRAME,
            "height_m": sim.camera_height_m, "pitch_deg": sim.camera_pitch_deg,
            "T_base_cam": [[round(float(v), 9) for v in row] for row in T_base_cam_of(sim)]}


def _agent_entry(t_s: float, T_world_base: np.ndarray, room: str | None) -> dict[str, Any]:
    R = T_world_base[:3, :3]
    q = matrix_to_quat_wxyz(R)
    return {"t_s": round(t_s, 6), "position_xyz": [round(float(v), 4) for v in T_world_base[:3, 3]],
            "yaw": round(math.atan2(R[1, 0], R[0, 0]), 5), "orientation_wxyz": [round(float(v), 6) for v in q],
            "room": room}


def _progress(items: Iterable[Any], total: int, progress: Callable[..., Iterator[Any]] | None) -> Iterable[Any]:
    return progress(items, "rendering", total=total) if progress else items


# -- procedural scenes --------------------------------------------------------------------------

def run_sim(out_dir: Path, cfg: Any, force: bool = False,
            progress: Callable[..., Iterator[Any]] | None = None) -> SimOutcome:
    """Simulate into ``out_dir`` with ``cfg.sim`` (or a :class:`SimConfig`). Mesh mode when ``mesh_path`` is set."""
    sim = sim_section(cfg)
    out_dir = Path(out_dir)
    if sim.mesh_path or sim.trajectory_path:
        return run_mesh_sim(out_dir, sim, force=force, progress=progress)
    check_config(sim)
    chash = config_hash(sim)
    if not force and _up_to_date(out_dir, chash):
        return SimOutcome(out_dir, skipped=True)
    t_start = time.perf_counter()
    from daaam_cli.sim.ground_truth import VisibilityTracker, build_ground_truth
    from daaam_cli.sim.objects import PERSON_CLASS
    from daaam_cli.sim.questions import generate_questions
    from daaam_cli.sim.world import build_world

    world = build_world(sim)
    scene, person, frame_times = world.scene, world.person, world.frame_times
    if sim.max_frames is not None:  # the first frames only: a quick recording of the same world
        frame_times = frame_times[:max(int(sim.max_frames), 1)]
    room_names = [r.name for r in scene.rooms]
    visibility = VisibilityTracker(world.max_id, sim.visibility_min_pixels)
    agent: list[dict] = []
    meta = {"seed": str(sim.seed), "config_hash": chash, "producer": f"daaam sim {__version__}"}
    t_render = 0.0
    with RecordingWriter(out_dir / RECORDING, world.intrinsics, sim.compression, with_instance=True,
                         metadata=meta, library=f"daaam-sim/{__version__}") as rec:
        rec.write_static_transforms(sim.time_origin_ns, static_transforms(sim))
        for i in _progress(range(len(frame_times)), len(frame_times), progress):
            r0 = time.perf_counter()
            view = world.render(i)
            t_render += time.perf_counter() - r0
            rgb8, depth_mm = world.sensor_images(i, view)
            visibility.add(frame_times[i], view.instance)
            T_world_base = world.T_world_base(i)
            rec.write_frame(stamp_ns(sim, frame_times[i]), T_world_base, rgb8, depth_mm, view.instance)
            agent.append(_agent_entry(frame_times[i], T_world_base, world.room_name(i)))

    gt = build_ground_truth(scene=scene, person=person, agent=agent, frame_times=frame_times, visibility=visibility,
                            events=world.events, intrinsics=_intrinsics_dict(world.intrinsics),
                            camera=_camera_dict(sim),
                            topics=_topic_table(True), seed=sim.seed, time_origin_ns=sim.time_origin_ns,
                            rate_hz=sim.rate_hz, producer=_producer(), config_hash=chash)
    questions = generate_questions(gt, sim.questions_per_type, sim.seed)
    write_json_atomic(out_dir / QUESTIONS, questions)
    _write_config(out_dir, sim)
    write_json_atomic(out_dir / GROUND_TRUTH, gt)  # last: its config hash marks the set complete
    things = [o for o in gt["objects"] if o["class"] != PERSON_CLASS]
    return SimOutcome(out_dir, False, len(frame_times), frame_times[-1], room_names,
                      len(things), len({o["class"] for o in things}),
                      [f"{e['type']} #{e['object_id']}" for e in gt["events"]], len(questions["data"]),
                      time.perf_counter() - t_start, t_render, (out_dir / RECORDING).stat().st_size)


# -- a given mesh along a given trajectory --------------------------------------------------------

def load_trajectory(path: Path) -> np.ndarray:
    """(N, 4, 4) camera-to-world poses from a text file of 16 numbers per line (Replica ``traj.txt``)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"trajectory '{path}' does not exist")
    rows = []
    for k, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        vals = line.replace(",", " ").split()
        if len(vals) != 16:
            raise InputError(f"trajectory '{path}' line {k}: expected 16 numbers (a row-major 4x4), found {len(vals)}")
        try:
            rows.append([float(v) for v in vals])
        except ValueError:
            raise InputError(f"trajectory '{path}' line {k}: not numbers: {line.strip()[:60]!r}") from None
    if not rows:
        raise InputError(f"trajectory '{path}' holds no poses")
    return np.asarray(rows, dtype=np.float64).reshape(-1, 4, 4)


def load_mesh(path: Path) -> tuple[Any, np.ndarray]:
    """(Mesh with grey triangle colours, (V, 3) float32 vertex colours in [0, 1]) from a PLY/OBJ file."""
    import open3d as o3d

    from daaam_cli.sim.primitives import Mesh

    path = Path(path)
    if not path.is_file():
        raise InputError(f"mesh '{path}' does not exist")
    m = o3d.io.read_triangle_mesh(str(path))
    verts = np.asarray(m.vertices, dtype=np.float64)
    tris = np.asarray(m.triangles, dtype=np.int32)
    if len(tris) == 0:
        raise InputError(f"mesh '{path}' has no triangles (expected a triangle mesh, PLY or OBJ)")
    cols = np.asarray(m.vertex_colors, dtype=np.float32)
    if len(cols) != len(verts):
        cols = np.full((len(verts), 3), 0.7, dtype=np.float32)
    return Mesh(verts, tris, np.full((len(tris), 3), 180, np.uint8)), cols


def run_mesh_sim(out_dir: Path, sim: SimConfig, force: bool = False,
                 progress: Callable[..., Iterator[Any]] | None = None) -> SimOutcome:
    """Render ``sim.mesh_path`` (vertex colours, no extra shading) along ``sim.trajectory_path``.

    Writes the same recording layout without the instance topic; the ground truth holds the
    agent poses only (base_link = camera pose composed with the inverse camera mount).
    """
    from daaam_cli.sim.ground_truth import FORMAT, SCHEMA_VERSION
    from daaam_cli.sim.render import GeometrySet, pixel_directions, render

    if not sim.mesh_path or not sim.trajectory_path:
        raise ConfigError("mesh rendering needs both sim.mesh_path and sim.trajectory_path (--mesh and --trajectory)")
    if sim.trajectory_stride < 1:
        raise ConfigError(f"config 'sim.trajectory_stride': {sim.trajectory_stride} should be >= 1")
    mesh_path, traj_path = Path(sim.mesh_path), Path(sim.trajectory_path)
    chash = config_hash({"sim": dataclasses.asdict(sim), "mesh": _file_id(mesh_path), "traj": _file_id(traj_path)})
    if not force and _up_to_date(out_dir, chash):
        return SimOutcome(out_dir, skipped=True)
    t_start = time.perf_counter()
    poses = load_trajectory(traj_path)[:: sim.trajectory_stride]
    if sim.max_frames is not None:
        poses = poses[: sim.max_frames]
    mesh, vertex_rgb = load_mesh(mesh_path)
    geo = GeometrySet([(mesh, 0)], vertex_rgb=[vertex_rgb])
    intr = intrinsics_of(sim)
    dirs = pixel_directions(intr)
    T_cam_base = invert_T(T_base_cam_of(sim))
    frame_times = [i / sim.rate_hz for i in range(len(poses))]
    agent = []
    t_render = 0.0
    meta = {"seed": str(sim.seed), "config_hash": chash, "mesh": mesh_path.name, "trajectory": traj_path.name}
    with RecordingWriter(out_dir / RECORDING, intr, sim.compression, with_instance=False, metadata=meta,
                                library=f"daaam-sim/{__version__}") as rec:
        rec.write_static_transforms(sim.time_origin_ns, static_transforms(sim))
        for i in _progress(range(len(poses)), len(poses), progress):
            T_world_cam = poses[i]
            r0 = time.perf_counter()
            view = render(geo, T_world_cam, intr, dirs, sim.ambient)
            t_render += time.perf_counter() - r0
            rgb8, depth_mm = sensor_images(sim, i, view)
            T_world_base = T_world_cam @ T_cam_base
            rec.write_frame(stamp_ns(sim, frame_times[i]), T_world_base, rgb8, depth_mm)
            agent.append(_agent_entry(frame_times[i], T_world_base, None))
    gt = {
        "format": FORMAT, "schema_version": SCHEMA_VERSION, "producer": _producer(), "config_hash": chash,
        "seed": sim.seed, "time_origin_ns": sim.time_origin_ns, "rate_hz": sim.rate_hz,
        "num_frames": len(frame_times), "duration_s": round(frame_times[-1], 6),
        "world_frame": {"name": "world", "up": None}, "intrinsics": _intrinsics_dict(intr),
        "camera": _camera_dict(sim), "topics": _topic_table(False),
        "source": {"mesh": str(mesh_path), "trajectory": str(traj_path), "stride": sim.trajectory_stride},
        "visibility_rule": None, "visibility_min_pixels": None,
        "rooms": [], "doors": [], "objects": [], "agent": agent, "events": [],
    }
    write_json_atomic(out_dir / QUESTIONS, {"version": 0.1, "data": []})
    _write_config(out_dir, sim)
    write_json_atomic(out_dir / GROUND_TRUTH, gt)
    return SimOutcome(out_dir, False, len(frame_times), frame_times[-1], [], 0, 0, [], 0,
                      time.perf_counter() - t_start, t_render, (out_dir / RECORDING).stat().st_size)


def _file_id(path: Path) -> dict[str, Any]:
    st = path.stat() if path.exists() else None
    return {"name": path.name, "size": st.st_size if st else None}


def summary_lines(o: SimOutcome) -> list[str]:
    if o.skipped:
        return [f"{o.out_dir}: up to date (same config); --force to simulate again"]
    lines = [f"{o.frames} frames, {o.duration_s:.1f} s → {o.out_dir / RECORDING} ({o.recording_bytes / 1e6:.1f} MB)"]
    if o.rooms:
        lines.append(f"rooms: {', '.join(o.rooms)}; {o.objects} objects of {o.classes} classes")
        lines.append(f"events: {', '.join(o.events) if o.events else 'none'}; {o.questions} questions")
    lines.append(f"took {o.seconds:.1f} s ({o.render_seconds:.1f} s ray casting)")
    return lines
