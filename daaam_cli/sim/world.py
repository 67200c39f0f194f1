"""The simulated world over time: scene + robot tour + events + person, and the per-frame render.

No file IO here: :func:`build_world` turns a :class:`SimConfig` into a :class:`World`, whose
:meth:`World.render` gives the view of frame ``i``. ``stage.py`` writes what it renders.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, field

import numpy as np

from daaam_cli.core.geometry import make_T
from daaam_cli.core.types import CameraIntrinsics
from daaam_cli.errors import ConfigError
from daaam_cli.sim.config import SimConfig
from daaam_cli.sim.events import Person, make_person, schedule_object_events
from daaam_cli.sim.names import BASE_FRAME, CAMERA_LINK_FRAME, OPTICAL_FRAME
from daaam_cli.sim.objects import person_mesh
from daaam_cli.sim.primitives import rot_z
from daaam_cli.sim.render import GeometrySet, Rendered, pixel_directions, render, to_sensor_images
from daaam_cli.sim.scene import KNOWN_ROOMS, Scene, generate_scene
from daaam_cli.sim.trajectory import Planner, Tour, plan_person_walks, plan_tour

# camera_link → optical frame: x right, y down, z forward
R_LINK_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
CAMERA_FORWARD_OFFSET_M = 0.1
STRIDE_M = 0.7  # a full walking cycle of the person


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
    """(parent, child, T_parent_child): base_link → camera_link (height, pitch down) → optical frame."""
    pitch = math.radians(sim.camera_pitch_deg)
    c, s = math.cos(pitch), math.sin(pitch)
    R_pitch = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])  # +pitch about y tips x (forward) down
    T_base_link = make_T(R_pitch, np.array([CAMERA_FORWARD_OFFSET_M, 0.0, sim.camera_height_m]))
    return [(BASE_FRAME, CAMERA_LINK_FRAME, T_base_link),
            (CAMERA_LINK_FRAME, OPTICAL_FRAME, make_T(R_LINK_OPTICAL, np.zeros(3)))]


def T_base_cam_of(sim: SimConfig) -> np.ndarray:
    (_, _, a), (_, _, b) = static_transforms(sim)
    return a @ b


def T_world_base_of(x: float, y: float, yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return make_T(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), np.array([x, y, 0.0]))


def frame_times_of(sim: SimConfig) -> list[float]:
    """Frame times in seconds from the first frame: i / rate for every frame within the duration."""
    if sim.rate_hz <= 0:
        raise ConfigError(f"config 'sim.rate_hz': {sim.rate_hz} is not positive")
    if sim.duration_s <= 0:
        raise ConfigError(f"config 'sim.duration_s': {sim.duration_s} is not positive")
    n = int(math.floor(sim.duration_s * sim.rate_hz + 1e-9))
    return [i / sim.rate_hz for i in range(max(n, 1))]


def check_config(sim: SimConfig) -> None:
    if not sim.rooms:
        raise ConfigError("config 'sim.rooms' is empty; expected room names, e.g. [kitchen, office]")
    for name in sim.rooms:
        if name not in KNOWN_ROOMS:
            close = difflib.get_close_matches(name, KNOWN_ROOMS, n=1)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            raise ConfigError(f"config 'sim.rooms': unknown room '{name}'{hint} (known: {', '.join(KNOWN_ROOMS)})")
    if len(sim.room_size_m) != 2 or not 2.5 <= sim.room_size_m[0] <= sim.room_size_m[1]:
        raise ConfigError(f"config 'sim.room_size_m': {sim.room_size_m} should be [min, max] with 2.5 <= min <= max")
    if sim.compression not in ("zstd", "lz4", "none"):
        raise ConfigError(f"config 'sim.compression': '{sim.compression}' is not one of zstd, lz4, none")
    if sim.visibility_min_pixels < 1:
        raise ConfigError(f"config 'sim.visibility_min_pixels': {sim.visibility_min_pixels} should be >= 1")


@dataclass
class World:
    sim: SimConfig
    scene: Scene
    tour: Tour
    person: Person | None
    events: list[dict]
    frame_times: list[float]
    base_poses: list[tuple[float, float, float]]  # (x, y, yaw) of base_link per frame
    frame_rooms: list[int]  # room index per frame, -1 outside every room
    intrinsics: CameraIntrinsics
    T_base_cam: np.ndarray
    dirs_cam: np.ndarray = field(repr=False)
    _cache: dict[tuple, GeometrySet] = field(default_factory=dict, repr=False)

    @property
    def max_id(self) -> int:
        return len(self.scene.objects) + (1 if self.person else 0)

    def T_world_base(self, i: int) -> np.ndarray:
        return T_world_base_of(*self.base_poses[i])

    def T_world_cam(self, i: int) -> np.ndarray:
        return self.T_world_base(i) @ self.T_base_cam

    def room_name(self, i: int) -> str | None:
        r = self.frame_rooms[i]
        return self.scene.rooms[r].name if r >= 0 else None

    def static_geometry(self, t_s: float) -> GeometrySet:
        """Background plus every object placement present at ``t_s`` (rebuilt only when that set changes)."""
        key = tuple((o.id, k) for o in self.scene.objects for k, p in enumerate(o.placements) if p.active(t_s))
        if key not in self._cache:
            self._cache.clear()
            self._cache[key] = GeometrySet([(self.scene.background, 0)]
                                           + [(self.scene.object(oid).world_mesh(k), oid) for oid, k in key])
        return self._cache[key]

    def person_geometry(self, t_s: float) -> GeometrySet | None:
        if self.person is None:
            return None
        pose = self.person.pose(t_s)
        if pose is None:
            return None
        x, y, heading, walked = pose
        mesh = person_mesh(self.person.rgb, 2.0 * math.pi * walked / STRIDE_M)
        return GeometrySet([(mesh.transformed(rot_z(heading - math.pi / 2), (x, y, 0.0)), self.person.id)])

    def render(self, i: int) -> Rendered:
        t = self.frame_times[i]
        return render(self.static_geometry(t), self.T_world_cam(i), self.intrinsics, self.dirs_cam,
                      self.sim.ambient, self.person_geometry(t))

    def sensor_images(self, i: int, view: Rendered) -> tuple[np.ndarray, np.ndarray]:
        """(rgb8, depth in mm) of a rendered frame with the sensor noise of frame ``i`` (seeded per frame)."""
        return sensor_images(self.sim, i, view)


def sensor_images(sim: SimConfig, i: int, view: Rendered) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(np.random.SeedSequence([sim.seed, 1, i]))
    return to_sensor_images(view, sim.min_depth_m, sim.max_depth_m, sim.depth_noise_base_m, sim.depth_noise_scale,
                            sim.depth_dropout, sim.rgb_noise, rng)


def build_world(sim: SimConfig) -> World:
    """Scene, tour, events and person for ``sim``; deterministic for ``sim.seed``."""
    check_config(sim)
    seeds = np.random.SeedSequence(sim.seed).spawn(4)
    rng_scene, rng_tour, rng_events, rng_person = (np.random.default_rng(s) for s in seeds)
    scene = generate_scene(list(sim.rooms), (sim.room_size_m[0], sim.room_size_m[1]), sim.wall_height_m,
                           sim.door_width_m, sim.objects_per_room, sim.robot_radius_m, rng_scene)
    assert scene.free_grid is not None
    planner = Planner(scene.free_grid, sim.robot_radius_m + 0.05)
    frame_times = frame_times_of(sim)
    tour = plan_tour(scene, planner, frame_times[-1] + 1e-6, sim.robot_speed_mps,
                     math.radians(sim.robot_turn_rate_dps), math.radians(sim.spin_deg), rng_tour)
    base_poses = [tour.pose(t) for t in frame_times]
    names = [r.name for r in scene.rooms]
    frame_rooms = []
    for x, y, _ in base_poses:
        room = scene.room_at(x, y)
        frame_rooms.append(names.index(room.name) if room else -1)
    events = schedule_object_events(scene, frame_rooms, frame_times, sim.rate_hz, sim.moved_objects,
                                    sim.removed_objects, sim.appeared_objects, rng_events)
    walks = []
    if sim.person_walks > 0:
        walks = plan_person_walks(scene, tour, Planner(scene.free_grid, 0.3), sim.person_walks,
                                  sim.person_speed_mps, rng_person)
    person = make_person(scene, walks, rng_person)
    world = World(sim, scene, tour, person, events, frame_times, base_poses, frame_rooms, intrinsics_of(sim),
                  T_base_cam_of(sim), pixel_directions(intrinsics_of(sim)))
    if world.max_id > 65535:
        raise ConfigError(f"{world.max_id} objects do not fit 16-bit instance ids; lower sim.objects_per_room")
    return world
