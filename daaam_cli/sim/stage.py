"""Wiring of ``daaam sim``: scene → tour → events → render every frame → recording + ground truth + questions.

Outputs in the output folder: ``recording.mcap``, ``ground_truth.json``, ``questions.json`` and
``sim_config.yaml`` (the resolved ``sim`` section). All are written atomically; when all exist
and were made by the same config and version, the run is skipped unless ``force``.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from daaam_cli import __version__
from daaam_cli.artifacts.atomic import write_json_atomic, write_text_atomic
from daaam_cli.configuration import config_hash
from daaam_cli.core.geometry import invert_T, make_T, matrix_to_quat_wxyz
from daaam_cli.core.types import CameraIntrinsics
from daaam_cli.errors import ConfigError, InputError
from daaam_cli.sim import writer as topics
from daaam_cli.sim.config import SimConfig

log = logging.getLogger(__name__)

RECORDING = "recording.mcap"
GROUND_TRUTH = "ground_truth.json"
QUESTIONS = "questions.json"
SIM_CONFIG = "sim_config.yaml"
OUTPUTS = (RECORDING, GROUND_TRUTH, QUESTIONS, SIM_CONFIG)

# camera_link → optical frame: x right, y down, z forward
R_LINK_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
CAMERA_FORWARD_OFFSET_M = 0.1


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


def intrinsics_of(sim: SimConfig) -> CameraIntrinsics:
    if sim.width < 8 or sim.height < 8:
        raise ConfigError(f"config 'sim.width/height': {sim.width}x{sim.height} is too small; expected at least 8x8")
    fx = sim.fx if sim.fx is not None else 525.0 * sim.width / 640.0
    fy = sim.fy if sim.fy is not None else fx
    cx = sim.cx if sim.cx is not None else (sim.width - 1) / 2.0
    cy = sim.cy if sim.cy is not None else (sim.height - 1) / 2.0
    return CameraIntrinsics(float(fx), float(fy), float(cx), float(cy), int(sim.width), int(sim.height),
                            (0.0, 0.0, 0.0, 0.0, 0.0))


def static_transforms(sim: SimConfig) -> list[tuple[str, str, np.ndarray]]:
    """base_link → camera_link (height, pitch down) → camera_color_optical_frame."""
    pitch = math.radians(sim.camera_pitch_deg)
    c, s = math.cos(pitch), math.sin(pitch)
    R_pitch = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])  # +pitch about y tips x (forward) down
    T_base_link = make_T(R_pitch, np.array([CAMERA_FORWARD_OFFSET_M, 0.0, sim.camera_height_m]))
    T_link_opt = make_T(R_LINK_OPTICAL, np.zeros(3))
    return [(topics.BASE_FRAME, topics.CAMERA_LINK_FRAME, T_base_link),
            (topics.CAMERA_LINK_FRAME, topics.OPTICAL_FRAME, T_link_opt)]


def T_base_cam_of(sim: SimConfig) -> np.ndarray:
    (_, _, a), (_, _, b) = static_transforms(sim)
    return a @ b


def T_world_base_of(x: float, y: float, yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return make_T(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), np.array([x, y, 0.0]))


def frame_times_of(sim: SimConfig) -> list[float]:
    if sim.rate_hz <= 0:
        raise ConfigError(f"config 'sim.rate_hz': {sim.rate_hz} is not positive")
    if sim.duration_s <= 0:
        raise ConfigError(f"config 'sim.duration_s': {sim.duration_s} is not positive")
    n = int(math.floor(sim.duration_s * sim.rate_hz + 1e-9))
    return [i / sim.rate_hz for i in range(max(n, 1))]


def _check(sim: SimConfig) -> None:
    from daaam_cli.sim.scene import KNOWN_ROOMS

    if not sim.rooms:
        raise ConfigError("config 'sim.rooms' is empty; expected room names, e.g. [kitchen, office]")
    for name in sim.rooms:
        if name not in KNOWN_ROOMS:
            import difflib

            close = difflib.get_close_matches(name, KNOWN_ROOMS, n=1)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            raise ConfigError(f"config 'sim.rooms': unknown room '{name}'{hint} (known: {', '.join(KNOWN_ROOMS)})")
    if len(sim.room_size_m) != 2 or not 2.5 <= sim.room_size_m[0] <= sim.room_size_m[1]:
        raise ConfigError(f"config 'sim.room_size_m': {sim.room_size_m} should be [min, max] with 2.5 <= min <= max")
    if sim.compression not in ("zstd", "lz4", "none"):
        raise ConfigError(f"config 'sim.compression': '{sim.compression}' is not one of zstd, lz4, none")


def known_presets() -> list[str]:
    from daaam_cli.configuration import CONFIG_DIR

    return sorted(p.stem[len("sim_"):] for p in CONFIG_DIR.glob("sim_*.yaml"))


def load_preset(name: str) -> dict[str, Any]:
    """The partial config of ``configs/sim_<name>.yaml``."""
    import yaml

    from daaam_cli.configuration import CONFIG_DIR

    path = CONFIG_DIR / f"sim_{name}.yaml"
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


def _producer() -> dict[str, str]:
    return {"name": "daaam sim", "version": __version__}


def _write_config(out_dir: Path, sim: SimConfig) -> None:
    import yaml

    write_text_atomic(out_dir / SIM_CONFIG, yaml.safe_dump({"sim": dataclasses.asdict(sim)}, sort_keys=False))


def _topic_table(with_instance: bool) -> dict[str, str]:
    t = {"color": topics.TOPIC_COLOR, "depth": topics.TOPIC_DEPTH, "camera_info": topics.TOPIC_INFO,
         "tf": topics.TOPIC_TF, "tf_static": topics.TOPIC_TF_STATIC}
    if with_instance:
        t["instance"] = topics.TOPIC_INSTANCE
    return t


def _intrinsics_dict(intr: CameraIntrinsics) -> dict[str, Any]:
    return {"width": intr.width, "height": intr.height, "fx": intr.fx, "fy": intr.fy, "cx": intr.cx, "cy": intr.cy,
            "distortion_model": "plumb_bob", "distortion": list(intr.distortion), "depth_unit_m": 0.001}


def _camera_dict(sim: SimConfig) -> dict[str, Any]:
    return {"frame_id": topics.OPTICAL_FRAME, "base_frame": topics.BASE_FRAME,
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
    _check(sim)
    chash = config_hash(sim)
    if not force and _up_to_date(out_dir, chash):
        return SimOutcome(out_dir, skipped=True)
    t_start = time.perf_counter()
    from daaam_cli.sim.events import make_person, schedule_object_events
    from daaam_cli.sim.ground_truth import VisibilityTracker, build_ground_truth
    from daaam_cli.sim.objects import PERSON_CLASS, person_mesh
    from daaam_cli.sim.primitives import rot_z
    from daaam_cli.sim.questions import generate_questions
    from daaam_cli.sim.render import GeometrySet, pixel_directions, render, to_sensor_images
    from daaam_cli.sim.scene import generate_scene
    from daaam_cli.sim.trajectory import Planner, plan_person_walks, plan_tour

    seeds = np.random.SeedSequence(sim.seed).spawn(4)
    rng_scene, rng_tour, rng_events, rng_person = (np.random.default_rng(s) for s in seeds)
    scene = generate_scene(list(sim.rooms), (sim.room_size_m[0], sim.room_size_m[1]), sim.wall_height_m,
                           sim.door_width_m, sim.objects_per_room, sim.robot_radius_m, rng_scene)
    assert scene.free_grid is not None
    planner = Planner(scene.free_grid, sim.robot_radius_m + 0.05)
    frame_times = frame_times_of(sim)
    tour = plan_tour(scene, planner, frame_times[-1] + 1e-6, sim.robot_speed_mps, math.radians(sim.robot_turn_rate_dps),
                     math.radians(sim.spin_deg), rng_tour)
    base_poses = [tour.pose(t) for t in frame_times]
    room_names = [r.name for r in scene.rooms]
    frame_rooms = []
    for x, y, _ in base_poses:
        room = scene.room_at(x, y)
        frame_rooms.append(room_names.index(room.name) if room else -1)
    events = schedule_object_events(scene, frame_rooms, frame_times, sim.rate_hz, sim.moved_objects,
                                    sim.removed_objects, sim.appeared_objects, rng_events)
    walks = []
    if sim.person_walks > 0:
        person_planner = Planner(scene.free_grid, 0.3)
        walks = plan_person_walks(scene, tour, person_planner, sim.person_walks, sim.person_speed_mps, rng_person)
    person = make_person(scene, walks, rng_person)
    max_id = len(scene.objects) + (1 if person else 0)
    if max_id > 65535:
        raise ConfigError(f"{max_id} objects do not fit 16-bit instance ids; lower sim.objects_per_room")

    intr = intrinsics_of(sim)
    dirs = pixel_directions(intr)
    T_base_cam = T_base_cam_of(sim)
    visibility = VisibilityTracker(max_id, sim.visibility_min_pixels)
    agent: list[dict] = []
    cache: dict[tuple, GeometrySet] = {}
    chash_meta = {"seed": str(sim.seed), "config_hash": chash, "producer": f"daaam sim {__version__}"}
    t_render = 0.0
    with topics.RecordingWriter(out_dir / RECORDING, intr, sim.compression, with_instance=True,
                                metadata=chash_meta, library=f"daaam-sim/{__version__}") as rec:
        origin = sim.time_origin_ns
        rec.write_static_transforms(origin, static_transforms(sim))
        for i in _progress(range(len(frame_times)), len(frame_times), progress):
            t = frame_times[i]
            key = tuple((o.id, k) for o in scene.objects for k, p in enumerate(o.placements) if p.active(t))
            if key not in cache:
                cache.clear()
                cache[key] = GeometrySet([(scene.background, 0)] + [(scene.object(oid).world_mesh(k), oid)
                                                                     for oid, k in key])
            dynamic = None
            if person is not None:
                pose = person.pose(t)
                if pose is not None:
                    px, py, heading, walked = pose
                    mesh = person_mesh(person.rgb, walked / 0.35 * math.pi / 2).transformed(
                        rot_z(heading - math.pi / 2), (px, py, 0.0))
                    dynamic = GeometrySet([(mesh, person.id)])
            x, y, yaw = base_poses[i]
            T_world_base = T_world_base_of(x, y, yaw)
            T_world_cam = T_world_base @ T_base_cam
            r0 = time.perf_counter()
            view = render(cache[key], T_world_cam, intr, dirs, sim.ambient, dynamic)
            t_render += time.perf_counter() - r0
            frame_rng = np.random.default_rng(np.random.SeedSequence([sim.seed, 1, i]))
            rgb8, depth_mm = to_sensor_images(view, sim.min_depth_m, sim.max_depth_m, sim.depth_noise_base_m,
                                              sim.depth_noise_scale, sim.depth_dropout, sim.rgb_noise, frame_rng)
            visibility.add(t, view.instance)
            rec.write_frame(origin + round(t * 1e9), T_world_base, rgb8, depth_mm, view.instance)
            agent.append(_agent_entry(t, T_world_base, room_names[frame_rooms[i]] if frame_rooms[i] >= 0 else None))

    gt = build_ground_truth(scene=scene, person=person, agent=agent, frame_times=frame_times, visibility=visibility,
                            events=events, intrinsics=_intrinsics_dict(intr), camera=_camera_dict(sim),
                            topics=_topic_table(True), seed=sim.seed, time_origin_ns=sim.time_origin_ns,
                            rate_hz=sim.rate_hz, producer=_producer(), config_hash=chash)
    questions = generate_questions(gt, sim.questions_per_type, sim.seed)
    write_json_atomic(out_dir / QUESTIONS, questions)
    _write_config(out_dir, sim)
    write_json_atomic(out_dir / GROUND_TRUTH, gt)  # last: its config hash marks the set complete
    classes = {o["class"] for o in gt["objects"]}
    return SimOutcome(out_dir, False, len(frame_times), frame_times[-1], room_names,
                      len([o for o in gt["objects"] if o["class"] != PERSON_CLASS]), len(classes),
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
    from daaam_cli.sim.render import GeometrySet, pixel_directions, render, to_sensor_images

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
    with topics.RecordingWriter(out_dir / RECORDING, intr, sim.compression, with_instance=False, metadata=meta,
                                library=f"daaam-sim/{__version__}") as rec:
        rec.write_static_transforms(sim.time_origin_ns, static_transforms(sim))
        for i in _progress(range(len(poses)), len(poses), progress):
            T_world_cam = poses[i]
            r0 = time.perf_counter()
            view = render(geo, T_world_cam, intr, dirs, sim.ambient)
            t_render += time.perf_counter() - r0
            frame_rng = np.random.default_rng(np.random.SeedSequence([sim.seed, 1, i]))
            rgb8, depth_mm = to_sensor_images(view, sim.min_depth_m, sim.max_depth_m, sim.depth_noise_base_m,
                                              sim.depth_noise_scale, sim.depth_dropout, sim.rgb_noise, frame_rng)
            T_world_base = T_world_cam @ T_cam_base
            rec.write_frame(sim.time_origin_ns + round(frame_times[i] * 1e9), T_world_base, rgb8, depth_mm)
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
