"""Configuration of the traversability places: :class:`PlacesConfig` (grid cell, step and
robot height, footprint per platform, rectangle sides, floor search, free-space floor) and
:func:`resolve_platform`, which swaps in the hand-held footprint when the camera was carried
by a person. Field documentation is attached with :func:`~daaam_cli.core.config_fields.doc`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from daaam_cli.core.config_fields import doc


@dataclass
class PlacesConfig:
    """Traversability field and place tessellation."""

    cell_size_m: float = field(default=0.1, metadata=doc("Cell size of the 2D traversability grid, metres."))
    step_height_m: float = field(default=0.1, metadata=doc(
        "Surfaces within this height of the floor are floor; higher ones (up to robot_height_m) "
        "are obstacles, metres."))
    robot_height_m: float = field(default=1.5, metadata=doc(
        "Surfaces higher than this above the floor do not block the robot, metres."))
    robot_radius_m: float = field(default=0.3, metadata=doc(
        "Radius of the robot footprint: cells closer than this to an obstacle are not traversable "
        "(platform robot)."))
    platform: Literal["auto", "robot", "handheld"] = field(default="auto", metadata=doc(
        "What carried the camera, which sets the footprint: 'robot' uses robot_radius_m and "
        "trajectory_radius_m, 'handheld' (a person) handheld_radius_m and "
        "handheld_trajectory_radius_m; 'auto' takes the source's word (7-Scenes, TUM RGB-D except "
        "its pioneer sequences, Replica and ICL-NUIM folders are hand-held; bags and MCAP files "
        "are robots)."))
    handheld_radius_m: float = field(default=0.1, metadata=doc(
        "Footprint radius of a person carrying the camera, metres: a person passes a 0.5 m gap "
        "between a table and a counter by turning sideways (a body about 0.2-0.25 m deep)."))
    handheld_trajectory_radius_m: float = field(default=0.4, metadata=doc(
        "Radius around a hand-held camera's path marked as floor, metres: the person walked "
        "there, and a hand-held camera rarely looks at the floor it is carried over."))
    min_side_m: float = field(default=0.4, metadata=doc("Smallest rectangle side, metres."))
    max_side_m: float = field(default=2.0, metadata=doc("Largest rectangle side, metres (uniform coverage)."))
    min_edge_overlap_m: float = field(default=0.2, metadata=doc(
        "Two rectangles are connected when they touch along at least this length, metres."))
    corridor_edges: bool = field(default=True, metadata=doc(
        "Also connect rectangles linked through traversable cells too narrow for a rectangle of "
        "their own (a passage narrower than min_side_m plus the footprint): a minimum spanning "
        "tree of walking distances per passage."))
    floor_normal_max_angle_deg: float = field(default=30.0, metadata=doc(
        "Surface points whose normal is within this angle of up face up (floor / horizontal planes)."))
    floor_bin_m: float = field(default=0.02, metadata=doc("Bin of the floor height histogram, metres."))
    floor_min_points: int = field(default=100, metadata=doc(
        "A horizontal plane needs this many up-facing surface points to be the floor."))
    floor_min_fraction: float = field(default=0.1, metadata=doc(
        "... and at least this fraction of the largest horizontal plane's points."))
    up_max_angle_deg: float = field(default=30.0, metadata=doc(
        "When up is estimated: the horizontal plane's normal must be within this angle of the "
        "cameras' mean up vector."))
    floor_refine_max_angle_deg: float = field(default=5.0, metadata=doc(
        "The floor plane is refitted with a normal within this angle of the up prior (given or "
        "estimated) and heights are then measured along it: a source's gravity or a depth "
        "sensor's far-range error can tilt the floor by a few degrees, which over a room "
        "exceeds the step height. 0 disables the refit."))
    obstacle_min_points: int = field(default=1, metadata=doc(
        "Surface points between step and robot height needed to make a cell an obstacle."))
    fragment_floor: bool = field(default=True, metadata=doc(
        "Static fragment points within step_height_m of the floor count as floor surface: the "
        "segmenter cuts fragments (floor patches, rugs, the feet of furniture) out of the "
        "background volume, so the floor under them is only in the fragments. A cell that also "
        "holds an obstacle point stays an obstacle."))
    close_floor_holes: bool = field(default=True, metadata=doc(
        "Close one-cell holes in the observed floor (sensor dropouts)."))
    trajectory_as_floor: bool = field(default=True, metadata=doc(
        "Cells the camera passed over count as floor when their floor was never seen and they "
        "hold no obstacle (the agent stood there)."))
    trajectory_radius_m: float = field(default=0.2, metadata=doc(
        "Radius around the camera path marked as floor by trajectory_as_floor, metres."))
    trajectory_max_height_m: float = field(default=2.5, metadata=doc(
        "Only camera positions at most this high above the floor mark floor, metres."))
    free_space: bool = field(default=True, metadata=doc(
        "Cells whose floor was never seen count as floor when their column above the floor was "
        "seen free by the depth rays (map.free_space accumulator), they hold no obstacle and they "
        "lie within free_max_gap_m of observed floor or the camera path."))
    free_min_height_m: float = field(default=0.2, metadata=doc(
        "Free-space floor: the column must be seen free from this height above the floor up to "
        "robot_height_m (lower voxels mix with the floor surface and its noise), metres."))
    free_min_hits: int = field(default=3, metadata=doc(
        "Free-space floor: frames in which each voxel of the column must have been seen free."))
    free_max_gap_m: float = field(default=0.5, metadata=doc(
        "Free-space floor: only cells within this distance of observed floor (or trajectory "
        "floor) count, so free space over a void is not floor, metres."))
    align_to_walls: bool = field(default=True, metadata=doc(
        "Align the grid axes with the dominant wall direction (vertical surface normals), so "
        "rectangles follow the room; otherwise with the world axes projected on the floor."))
    max_grid_cells: int = field(default=4_000_000, metadata=doc(
        "Refuse larger grids (a sign of a wrong up vector or outliers)."))
    seed: int = field(default=0, metadata=doc("Seed of the RANSAC sampler (deterministic)."))


def resolve_platform(cfg: PlacesConfig, source_platform: str | None) -> tuple[PlacesConfig, str]:
    """The config with the footprint of the platform in effect (``cfg.platform``, or the source's
    hint when it is ``auto``; unknown sources are robots) → (config, platform)."""
    import dataclasses

    platform = cfg.platform
    if platform == "auto":
        platform = "handheld" if source_platform == "handheld" else "robot"
    if platform == "handheld":
        cfg = dataclasses.replace(cfg, robot_radius_m=cfg.handheld_radius_m,
                                  trajectory_radius_m=cfg.handheld_trajectory_radius_m)
    return cfg, platform
