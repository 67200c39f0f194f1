"""Configuration of the simulator (``daaam sim``). Presets live in ``configs/sim_<name>.yaml``."""

from __future__ import annotations

from dataclasses import dataclass, field

from daaam_cli.core.config_fields import doc


@dataclass
class SimConfig:
    """A synthetic RGB-D recording: scene, robot tour, dynamic events, sensor model, questions."""

    seed: int = field(default=0, metadata=doc(
        "Seed of everything random (layout, objects, colours, tour, events, noise, questions). "
        "The same seed and config give byte-identical outputs."))
    rooms: list[str] = field(default_factory=lambda: ["kitchen", "office"], metadata=doc(
        "Room names, one room each, laid out on a grid and joined by doors. Known: kitchen, office, "
        "living room, bedroom, dining room, study."))
    room_size_m: list[float] = field(default_factory=lambda: [4.0, 5.0], metadata=doc(
        "Range [min, max] of a room's side length, metres (drawn per grid row/column)."))
    wall_height_m: float = field(default=2.6, metadata=doc("Height of walls and ceiling, metres."))
    door_width_m: float = field(default=1.0, metadata=doc("Width of door openings, metres."))
    objects_per_room: float = field(default=1.0, metadata=doc(
        "Scale of each room template's object counts (1: the template; 0.5 fewer, 2 more)."))
    duration_s: float = field(default=30.0, metadata=doc(
        "Length of the recording, seconds. The tour visits the rooms in turn (first room first and "
        "again after the others) and continues with random rooms until the time is up."))
    rate_hz: float = field(default=10.0, metadata=doc("Frame rate, Hz."))
    time_origin_ns: int = field(default=1_700_000_000_000_000_000, metadata=doc(
        "Unix time of the first frame, nanoseconds (message stamps = origin + sim time)."))
    width: int = field(default=640, metadata=doc("Image width, pixels."))
    height: int = field(default=480, metadata=doc("Image height, pixels."))
    fx: float | None = field(default=None, metadata=doc("Focal length x, pixels (None: 525 * width / 640)."))
    fy: float | None = field(default=None, metadata=doc("Focal length y, pixels (None: same as fx)."))
    cx: float | None = field(default=None, metadata=doc("Principal point x, pixels (None: (width - 1) / 2)."))
    cy: float | None = field(default=None, metadata=doc("Principal point y, pixels (None: (height - 1) / 2)."))
    camera_height_m: float = field(default=1.2, metadata=doc("Camera height above the floor, metres."))
    camera_pitch_deg: float = field(default=15.0, metadata=doc("Camera pitch below the horizon, degrees."))
    robot_speed_mps: float = field(default=0.6, metadata=doc("Robot cruise speed, m/s."))
    robot_turn_rate_dps: float = field(default=60.0, metadata=doc("Robot turn rate, degrees/s."))
    robot_radius_m: float = field(default=0.3, metadata=doc(
        "Robot radius, metres; its path keeps this far (plus 5 cm) from walls and furniture."))
    spin_deg: float = field(default=360.0, metadata=doc(
        "On each room visit the robot turns on the spot by this much to look around, degrees."))
    moved_objects: int = field(default=1, metadata=doc("Small objects moved to another place during the tour."))
    removed_objects: int = field(default=1, metadata=doc("Small objects removed during the tour."))
    appeared_objects: int = field(default=1, metadata=doc("Small objects that appear during the tour."))
    person_walks: int = field(default=1, metadata=doc(
        "Times a walking person (class 'person') crosses the robot's view."))
    person_speed_mps: float = field(default=1.0, metadata=doc("Walking speed of the person, m/s."))
    min_depth_m: float = field(default=0.2, metadata=doc("Depth below this is invalid (0), metres."))
    max_depth_m: float = field(default=8.0, metadata=doc("Depth beyond this is invalid (0), metres."))
    depth_noise_base_m: float = field(default=0.001, metadata=doc(
        "Depth noise standard deviation at zero range, metres (sigma = base + scale * z^2)."))
    depth_noise_scale: float = field(default=0.0015, metadata=doc(
        "Quadratic growth of the depth noise with depth, 1/m (sigma = base + scale * z^2)."))
    depth_dropout: float = field(default=0.002, metadata=doc(
        "Fraction of depth pixels randomly set invalid (0)."))
    rgb_noise: float = field(default=0.0, metadata=doc(
        "Standard deviation of Gaussian colour noise, in 0-255 units (0: none)."))
    ambient: float = field(default=0.35, metadata=doc(
        "Ambient light (0-1) in linear light; shading = ambient + (1 - ambient) * max(0, n . light), "
        "applied to the linear albedo before sRGB encoding."))
    visibility_min_pixels: int = field(default=50, metadata=doc(
        "An object counts as visible in a frame when at least this many pixels carry its id."))
    questions_per_type: int = field(default=4, metadata=doc(
        "Questions generated per type (binary, position, time, duration, counting, text), at most."))
    compression: str = field(default="zstd", metadata=doc("MCAP chunk compression: zstd, lz4 or none."))
    mesh_path: str | None = field(default=None, metadata=doc(
        "Render this mesh (PLY/OBJ with vertex colours) instead of a procedural scene."))
    trajectory_path: str | None = field(default=None, metadata=doc(
        "With mesh_path: camera-to-world poses, one row-major 4x4 (16 numbers) per line (Replica traj.txt)."))
    trajectory_stride: int = field(default=1, metadata=doc("With mesh_path: use every n-th pose."))
    max_frames: int | None = field(default=None, metadata=doc(
        "Stop after this many frames (None: the whole recording or trajectory); the ground truth covers "
        "the frames rendered."))
