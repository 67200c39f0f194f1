"""Traversability places (paper §3D and appendix A "Place Extraction Details").

Steps, all in the world frame with the up direction explicit (never assumed to be +z):

1. **Up and floor.** ``up_world`` comes from the source (−gravity) when ingest recorded it;
   otherwise it is the normal of the dominant horizontal plane of the background (RANSAC over
   surface points whose normals agree with the cameras' mean up vector, −mean of the camera
   y axes since OpenCV y points down). The floor is the lowest large plane perpendicular to
   up below the cameras: the lowest strong peak of the height histogram of up-facing surface
   points. The floor plane is then refitted (RANSAC, normal within a few degrees of that up)
   and heights are measured along its normal: on 7-Scenes the floor is tilted 1.8° against
   the recorded gravity, 9 cm over the kitchen, nearly the step height.
   ``floor_height_m`` is signed: floor points satisfy ``p · up_world = floor_height_m``.
2. **Traversability field.** A gravity-aligned 2D grid (axes ``axis_a_world``,
   ``axis_b_world`` ⟂ up; aligned with the dominant wall direction when walls are seen).
   Floor cells hold up-facing surface within ``step_height_m`` of the floor; obstacle cells
   hold any surface (background or static fragment points) between step and robot height;
   static fragment points within step height of the floor are floor too (the segmenter cuts
   fragments, floor patches included, out of the background volume: on 7-Scenes they add
   244 floor cells, mostly under the table); everything else is unknown. Floor holes of one cell are closed. Cells the camera passed
   over whose floor was never seen (and that hold no obstacle) count as floor: the agent
   carrying the camera stood there, and a forward-looking camera rarely sees the floor right
   below it. Traversable = floor with no obstacle cell within the robot radius (unknown cells
   do not block; they are reported as "unknown" side labels instead).
   **Free space.** With a free-space accumulator (:class:`~daaam_cli.mapping.freespace.FreeSpaceGrid`,
   filled per frame from the depth rays) a cell whose floor was never integrated also counts
   as floor when its column was seen through: every height from ``free_min_height_m`` to
   ``robot_height_m`` above the floor lies in a voxel seen free in ≥ ``free_min_hits`` frames,
   the cell holds no obstacle, and it is within ``free_max_gap_m`` of observed (or trajectory)
   floor, so free space over a void or a stairwell is not taken for floor. On 7-Scenes this
   fills the strip between the table and the counters, whose floor surface the forward-looking
   camera never integrated though its rays crossed the space above it.
3. **Tessellation.** Greedy: take the largest all-traversable axis-aligned rectangle (both
   sides ≥ ``min_side_m``), split it into near-equal tiles no longer than ``max_side_m``,
   remove, repeat; then grow each rectangle into leftover traversable strips while it stays
   within ``max_side_m``. Each side is labelled by the majority of the cells just outside it.
4. **Places graph.** Places are rectangle centres on the floor plane (``centre_xyz``) and the
   reconstructed floor surface below/above them along up (``floor_xyz``). Two places are
   connected when their rectangles touch along a shared segment ≥ ``min_edge_overlap_m``;
   that shared segment is traversable on both sides (both rectangles are), which is the
   paper's "adjacent sides labelled traversable" test applied to the part of the side the
   two rectangles share (a side label covers the whole side and may be dominated by what
   lies beyond the rest of it). Rectangles linked through traversable cells that no rectangle
   covers (a passage narrower than the minimum side, e.g. the 0.5 m between a table and a
   counter) are connected too (``corridor_edges``): the field is the robot's configuration
   space, so such a chain of cells is a passage it fits through; per passage, a minimum
   spanning tree of walking distances joins the rectangles along it.

The footprint depends on what carried the camera (``platform``): a robot (``robot_radius_m``,
0.3 m) or a person (``handheld_radius_m``, 0.1 m: a person turns sideways through a gap a robot
cannot pass); ``auto`` takes the source's word (:func:`resolve_platform`).

Pure numpy/scipy; the background volume hands in its surface points and normals.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from daaam_cli.core.config_fields import doc

UNKNOWN, TRAVERSABLE, NON_TRAVERSABLE = 0, 1, 2
LABEL_NAMES = {UNKNOWN: "unknown", TRAVERSABLE: "traversable", NON_TRAVERSABLE: "non_traversable"}
SIDES = ("-a", "+a", "-b", "+b")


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


@dataclass
class Place:
    """One traversable rectangle. Positions in the world frame, metres."""

    place_id: int
    centre_xyz: np.ndarray  # (3,) rectangle centre on the floor plane
    floor_xyz: np.ndarray  # (3,) reconstructed floor surface along up from the centre
    corners_xyz: np.ndarray  # (4, 3) corners on the floor plane: (a0,b0), (a1,b0), (a1,b1), (a0,b1)
    size_m: tuple[float, float]  # side lengths along axis_a, axis_b
    side_labels: tuple[str, str, str, str]  # for SIDES ("-a", "+a", "-b", "+b")
    cell_box: tuple[int, int, int, int]  # grid cells, inclusive: (i0, j0, i1, j1)

    @property
    def area_m2(self) -> float:
        return float(self.size_m[0] * self.size_m[1])


@dataclass
class PlaceEdge:
    place_a: int
    place_b: int
    overlap_m: float  # via "side": length of the shared side segment; via "corridor": 0
    via: str = "side"  # "side": the rectangles touch; "corridor": linked by leftover traversable cells
    length_m: float = 0.0  # walking distance centre to centre through traversable cells


@dataclass
class TraversabilityGrid:
    """The gravity-aligned 2D grid. Cell (i, j) covers ``a ∈ origin_ab[0] + [i, i+1)·cell`` and
    ``b ∈ origin_ab[1] + [j, j+1)·cell`` where ``a = p · axis_a_world``, ``b = p · axis_b_world``."""

    origin_ab: np.ndarray  # (2,)
    cell_size_m: float
    axis_a_world: np.ndarray  # (3,)
    axis_b_world: np.ndarray  # (3,)
    up_world: np.ndarray  # (3,)
    floor_height_m: float
    floor_count: np.ndarray  # (Na, Nb) int32, floor surface points per cell
    obstacle_count: np.ndarray  # (Na, Nb) int32
    floor_offset_m: np.ndarray  # (Na, Nb) float32, mean floor height above floor_height_m (NaN: none)
    floor_from_trajectory: np.ndarray  # (Na, Nb) bool
    floor: np.ndarray  # (Na, Nb) bool, floor used (observed, closed, trajectory, free space)
    traversable: np.ndarray  # (Na, Nb) bool
    label: np.ndarray  # (Na, Nb) int8: UNKNOWN / TRAVERSABLE / NON_TRAVERSABLE
    floor_from_free_space: np.ndarray | None = None  # (Na, Nb) bool, floor from seen-free columns

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.label.shape)  # type: ignore[return-value]

    def ab_to_world(self, ab: np.ndarray, height_m: float | np.ndarray = 0.0) -> np.ndarray:
        """(N, 2) grid-plane coordinates (+ height above the floor) → (N, 3) world."""
        ab = np.asarray(ab, dtype=np.float64).reshape(-1, 2)
        h = self.floor_height_m + np.asarray(height_m, dtype=np.float64).reshape(-1, 1)
        return ab[:, :1] * self.axis_a_world + ab[:, 1:] * self.axis_b_world + h * self.up_world

    def world_to_ab(self, points_xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) world → (N, 2) grid-plane coordinates and (N,) height above the floor."""
        p = np.asarray(points_xyz, dtype=np.float64).reshape(-1, 3)
        ab = np.stack([p @ self.axis_a_world, p @ self.axis_b_world], axis=1)
        return ab, p @ self.up_world - self.floor_height_m

    def cell_of(self, ab: np.ndarray) -> np.ndarray:
        """(N, 2) grid-plane coordinates → (N, 2) int cell indices (may be out of range)."""
        return np.floor((np.asarray(ab) - self.origin_ab) / self.cell_size_m).astype(np.int64)


@dataclass
class PlacesResult:
    up_world: np.ndarray  # (3,) unit: the floor plane's normal (heights are measured along it)
    up_source: str  # prior: "given" | "estimated" | "cameras"; "+floor" when refitted to the floor
    floor_height_m: float  # NaN when no floor was found
    floor_found: bool
    places: list[Place]
    edges: list[PlaceEdge]
    grid: TraversabilityGrid | None
    up_prior_world: np.ndarray | None = None  # (3,) the given / estimated up before the floor refit
    note: str = ""
    timings_ms: dict[str, float] = field(default_factory=dict)
    platform: str = "robot"  # whose footprint was used (see resolve_platform)
    footprint_radius_m: float = 0.0  # the robot radius in effect

    def to_networkx(self) -> Any:
        """The places graph as a ``networkx.Graph`` (nodes: place ids; edge attr ``overlap_m``)."""
        import networkx as nx

        g = nx.Graph()
        for p in self.places:
            g.add_node(p.place_id, centre_xyz=p.centre_xyz, floor_xyz=p.floor_xyz, size_m=p.size_m)
        for e in self.edges:
            g.add_edge(e.place_a, e.place_b, overlap_m=e.overlap_m)
        return g


# -- 1. up direction and floor ------------------------------------------------------------------

def _unit(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64).reshape(3)
    n = float(np.linalg.norm(v))
    if not np.isfinite(n) or n < 1e-9:
        raise ValueError(f"cannot normalise vector {v.tolist()}")
    return v / n


def camera_up_world(T_world_cams: np.ndarray) -> np.ndarray:
    """Mean up vector of the cameras: −mean of their y axes in the world (OpenCV y is down)."""
    T = np.asarray(T_world_cams, dtype=np.float64).reshape(-1, 4, 4)
    return _unit(-T[:, :3, 1].mean(axis=0))


def _ransac_plane(points: np.ndarray, prior_up: np.ndarray, max_angle_deg: float, inlier_m: float,
                  iters: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray] | None:
    """Largest plane with normal within ``max_angle_deg`` of ``prior_up`` → (unit normal oriented
    like prior_up, inlier mask), refined by least squares on the inliers."""
    n = points.shape[0]
    if n < 3:
        return None
    cos_max = math.cos(math.radians(max_angle_deg))
    eval_pts = points if n <= 20000 else points[rng.choice(n, 20000, replace=False)]
    tri = rng.integers(0, n, size=(iters, 3))
    p0, p1, p2 = points[tri[:, 0]], points[tri[:, 1]], points[tri[:, 2]]
    normals = np.cross(p1 - p0, p2 - p0)
    norm = np.linalg.norm(normals, axis=1)
    ok = norm > 1e-9
    normals = normals[ok] / norm[ok, None]
    p0 = p0[ok]
    normals *= np.sign(normals @ prior_up)[:, None] + (normals @ prior_up == 0)[:, None]
    ok = normals @ prior_up >= cos_max
    normals, p0 = normals[ok], p0[ok]
    if normals.shape[0] == 0:
        return None
    offsets = np.einsum("ij,ij->i", normals, p0)
    best, best_count = -1, -1
    for start in range(0, normals.shape[0], 64):
        dist = np.abs(eval_pts @ normals[start:start + 64].T - offsets[start:start + 64])
        counts = (dist <= inlier_m).sum(axis=0)
        k = int(np.argmax(counts))
        if counts[k] > best_count:
            best, best_count = start + k, int(counts[k])
    normal, offset = normals[best], offsets[best]
    inliers = np.abs(points @ normal - offset) <= inlier_m
    sel = points[inliers]
    if sel.shape[0] >= 3:
        centre = sel.mean(axis=0)
        _, _, vt = np.linalg.svd(sel - centre, full_matrices=False)
        refined = vt[2] * (1.0 if vt[2] @ prior_up >= 0 else -1.0)
        if refined @ prior_up >= cos_max:
            normal = refined
            inliers = np.abs((points - centre) @ normal) <= inlier_m
    return _unit(normal), inliers


def estimate_up_world(points_xyz: np.ndarray, normals_xyz: np.ndarray | None, T_world_cams: np.ndarray,
                      config: PlacesConfig | None = None) -> tuple[np.ndarray, str]:
    """Up from the dominant horizontal plane of the background, seeded by the cameras' mean up.
    Returns (up_world, source) with source "estimated", or "cameras" when no plane was found."""
    cfg = config or PlacesConfig()
    cam_up = camera_up_world(T_world_cams)
    pts = np.asarray(points_xyz, dtype=np.float64)
    if normals_xyz is not None and len(normals_xyz) == len(pts):
        cand = pts[np.asarray(normals_xyz, dtype=np.float64) @ cam_up >= math.cos(math.radians(cfg.up_max_angle_deg))]
    else:
        cand = pts
    if cand.shape[0] < cfg.floor_min_points:
        return cam_up, "cameras"
    rng = np.random.default_rng(cfg.seed)
    fit = _ransac_plane(cand, cam_up, cfg.up_max_angle_deg, 0.03, 300, rng)
    if fit is None or int(fit[1].sum()) < cfg.floor_min_points:
        return cam_up, "cameras"
    return fit[0], "estimated"


def estimate_floor_height(points_xyz: np.ndarray, normals_xyz: np.ndarray | None, up_world: np.ndarray,
                          config: PlacesConfig | None = None, below_height_m: float | None = None
                          ) -> float | None:
    """Signed floor height along ``up_world`` (``p · up = h`` on the floor): the lowest strong
    peak of the height histogram of up-facing surface points, refined by the median of the
    points in it. ``below_height_m``: only heights below this are searched (the cameras').
    None when no horizontal plane is large enough."""
    cfg = config or PlacesConfig()
    up = _unit(up_world)
    pts = np.asarray(points_xyz, dtype=np.float64)
    h = pts @ up
    if normals_xyz is not None and len(normals_xyz) == len(pts):
        h = h[np.asarray(normals_xyz, dtype=np.float64) @ up >= math.cos(math.radians(cfg.floor_normal_max_angle_deg))]
    if below_height_m is not None:
        h = h[h < below_height_m]
    if h.size < cfg.floor_min_points:
        return None
    lo, hi = float(h.min()), float(h.max())
    nbins = max(1, int(math.ceil((hi - lo) / cfg.floor_bin_m)) + 1)
    counts = np.bincount(((h - lo) / cfg.floor_bin_m).astype(np.int64), minlength=nbins)
    # a plane with a little noise spreads over two or three bins
    smooth = counts + np.concatenate([[0], counts[:-1]]) + np.concatenate([counts[1:], [0]])
    need = max(cfg.floor_min_points, cfg.floor_min_fraction * smooth.max())
    strong = np.flatnonzero(smooth >= need)
    if strong.size == 0:
        return None
    k = int(strong[0])
    # climb to the local maximum of that peak
    while k + 1 < smooth.size and smooth[k + 1] > smooth[k]:
        k += 1
    centre = lo + (k + 0.5) * cfg.floor_bin_m
    near = h[np.abs(h - centre) <= 1.5 * cfg.floor_bin_m]
    return float(np.median(near)) if near.size else centre


def refine_floor_plane(points_xyz: np.ndarray, normals_xyz: np.ndarray | None, up_world: np.ndarray,
                       floor_height_m: float, config: PlacesConfig | None = None
                       ) -> tuple[np.ndarray, float] | None:
    """Refit the floor plane near ``floor_height_m`` with a normal within
    ``floor_refine_max_angle_deg`` of ``up_world`` → (floor normal, floor height along it), or
    None when too few floor points support a plane."""
    cfg = config or PlacesConfig()
    if cfg.floor_refine_max_angle_deg <= 0:
        return None
    up = _unit(up_world)
    pts = np.asarray(points_xyz, dtype=np.float64)
    h = pts @ up - floor_height_m
    near = np.abs(h) <= cfg.step_height_m
    if normals_xyz is not None and len(normals_xyz) == len(pts):
        near &= np.asarray(normals_xyz, dtype=np.float64) @ up >= math.cos(math.radians(cfg.floor_normal_max_angle_deg))
    cand = pts[near]
    if cand.shape[0] < cfg.floor_min_points:
        return None
    rng = np.random.default_rng(cfg.seed + 1)
    fit = _ransac_plane(cand, up, cfg.floor_refine_max_angle_deg, 0.025, 300, rng)
    if fit is None or int(fit[1].sum()) < cfg.floor_min_points:
        return None
    normal, inliers = fit
    return normal, float(np.median(cand[inliers] @ normal))


def _grid_axes(up: np.ndarray, points_xyz: np.ndarray, normals_xyz: np.ndarray | None,
               align_to_walls: bool) -> tuple[np.ndarray, np.ndarray]:
    world_axes = np.eye(3)
    seed = world_axes[int(np.argmin(np.abs(world_axes @ up)))]
    b1 = _unit(seed - (seed @ up) * up)
    b2 = np.cross(up, b1)
    if align_to_walls and normals_xyz is not None and len(normals_xyz) == len(points_xyz) and len(normals_xyz):
        n = np.asarray(normals_xyz, dtype=np.float64)
        vertical = np.abs(n @ up) < 0.3
        if vertical.sum() >= 50:
            nv = n[vertical]
            theta = np.arctan2(nv @ b2, nv @ b1)
            # walls of a room meet at right angles: the dominant direction mod 90°
            z = np.exp(4j * theta).mean()
            if abs(z) > 0.2:
                phi = float(np.angle(z)) / 4.0
                a = math.cos(phi) * b1 + math.sin(phi) * b2
                return _unit(a), _unit(np.cross(up, a))
    return b1, b2


# -- 2. traversability grid ---------------------------------------------------------------------

def _disk(radius_cells: float) -> np.ndarray:
    r = int(math.floor(radius_cells))
    y, x = np.mgrid[-r:r + 1, -r:r + 1]
    return (x * x + y * y) <= radius_cells * radius_cells + 1e-9


def _rasterise_path(ab: np.ndarray, origin: np.ndarray, cell: float, shape: tuple[int, int],
                    radius_m: float, max_jump_m: float = 1.0) -> np.ndarray:
    out = np.zeros(shape, dtype=bool)
    if ab.shape[0] == 0:
        return out
    samples = [ab[:1]]
    for p, q in zip(ab[:-1], ab[1:], strict=True):
        d = float(np.linalg.norm(q - p))
        if d > max_jump_m:
            samples.append(q[None])
            continue
        k = max(1, int(math.ceil(d / (0.5 * cell))))
        samples.append(p + (q - p) * (np.arange(1, k + 1)[:, None] / k))
    pts = np.concatenate(samples)
    idx = np.floor((pts - origin) / cell).astype(np.int64)
    ok = (idx[:, 0] >= 0) & (idx[:, 0] < shape[0]) & (idx[:, 1] >= 0) & (idx[:, 1] < shape[1])
    out[idx[ok, 0], idx[ok, 1]] = True
    if radius_m > 0:
        from scipy.ndimage import binary_dilation

        out = binary_dilation(out, structure=_disk(radius_m / cell))
    return out


def build_traversability_grid(points_xyz: np.ndarray, normals_xyz: np.ndarray | None, up_world: np.ndarray,
                              floor_height_m: float, camera_positions_xyz: np.ndarray | None = None,
                              obstacle_points_xyz: np.ndarray | None = None,
                              config: PlacesConfig | None = None, free_space: Any = None) -> TraversabilityGrid:
    """The 2D traversability field from background surface points (+ static fragment points as
    extra obstacles; + ``free_space``, a :class:`~daaam_cli.mapping.freespace.FreeSpaceGrid` or
    anything with ``count_at(points_xyz)`` and ``voxel_size_m``). See the module docstring."""
    from scipy.ndimage import binary_closing, binary_dilation, distance_transform_edt

    cfg = config or PlacesConfig()
    up = _unit(up_world)
    cell = float(cfg.cell_size_m)
    pts = np.asarray(points_xyz, dtype=np.float64).reshape(-1, 3)
    normals = None if normals_xyz is None else np.asarray(normals_xyz, dtype=np.float64).reshape(-1, 3)
    axis_a, axis_b = _grid_axes(up, pts, normals, cfg.align_to_walls)
    basis = np.stack([axis_a, axis_b])

    def ab_h(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return p @ basis.T, p @ up - floor_height_m

    ab, h = ab_h(pts)
    relevant = (h >= -cfg.step_height_m) & (h <= cfg.robot_height_m)
    extra_ab = np.zeros((0, 2))
    extra_h = np.zeros(0)
    extra_floor_ab = np.zeros((0, 2))
    extra_floor_h = np.zeros(0)
    if obstacle_points_xyz is not None and len(obstacle_points_xyz):
        extra_ab, extra_h = ab_h(np.asarray(obstacle_points_xyz, dtype=np.float64).reshape(-1, 3))
        if cfg.fragment_floor:
            on_floor = np.abs(extra_h) <= cfg.step_height_m
            extra_floor_ab, extra_floor_h = extra_ab[on_floor], extra_h[on_floor]
        keep = (extra_h > cfg.step_height_m) & (extra_h <= cfg.robot_height_m)
        extra_ab, extra_h = extra_ab[keep], extra_h[keep]
    cam_ab = np.zeros((0, 2))
    if camera_positions_xyz is not None and len(camera_positions_xyz) and cfg.trajectory_as_floor:
        cam_ab_all, cam_h = ab_h(np.asarray(camera_positions_xyz, dtype=np.float64).reshape(-1, 3))
        cam_ab = cam_ab_all[(cam_h > 0) & (cam_h <= cfg.trajectory_max_height_m)]
    bound_pts = np.concatenate([ab[relevant], extra_ab, cam_ab])
    if bound_pts.shape[0] == 0:
        bound_pts = np.zeros((1, 2))
    margin = 2 * cell
    lo = np.floor((bound_pts.min(axis=0) - margin) / cell) * cell
    hi = bound_pts.max(axis=0) + margin
    shape = tuple(int(v) for v in np.maximum(1, np.ceil((hi - lo) / cell)).astype(int))
    if shape[0] * shape[1] > cfg.max_grid_cells:
        raise ValueError(f"traversability grid of {shape[0]}x{shape[1]} cells at {cell} m exceeds "
                         f"max_grid_cells={cfg.max_grid_cells}; check up_world and outlying points")

    def cells(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        idx = np.floor((q - lo) / cell).astype(np.int64)
        ok = (idx[:, 0] >= 0) & (idx[:, 0] < shape[0]) & (idx[:, 1] >= 0) & (idx[:, 1] < shape[1])
        return idx[:, 0] * shape[1] + idx[:, 1], ok

    ncell = shape[0] * shape[1]
    up_facing = (np.ones(len(pts), bool) if normals is None or len(normals) != len(pts)
                 else normals @ up >= math.cos(math.radians(cfg.floor_normal_max_angle_deg)))
    is_floor = (np.abs(h) <= cfg.step_height_m) & up_facing
    is_obst = (h > cfg.step_height_m) & (h <= cfg.robot_height_m)
    flat_f, ok_f = cells(np.concatenate([ab[is_floor], extra_floor_ab]))
    hf = np.concatenate([h[is_floor], extra_floor_h])[ok_f]
    flat_f = flat_f[ok_f]
    floor_count = np.bincount(flat_f, minlength=ncell)
    floor_sum = np.bincount(flat_f, weights=hf, minlength=ncell)
    flat_o, ok_o = cells(np.concatenate([ab[is_obst], extra_ab]))
    obstacle_count = np.bincount(flat_o[ok_o], minlength=ncell)
    floor_count = floor_count.reshape(shape).astype(np.int32)
    obstacle_count = obstacle_count.reshape(shape).astype(np.int32)
    with np.errstate(invalid="ignore", divide="ignore"):
        floor_offset = np.where(floor_count > 0, floor_sum.reshape(shape) / np.maximum(floor_count, 1), np.nan)

    obstacle = obstacle_count >= cfg.obstacle_min_points
    floor = floor_count > 0
    if cfg.close_floor_holes:
        floor = binary_closing(floor, structure=np.ones((3, 3), bool), border_value=0) | floor
    from_traj = np.zeros(shape, dtype=bool)
    path = np.zeros(shape, dtype=bool)
    if cam_ab.shape[0]:
        path = _rasterise_path(cam_ab, lo, cell, shape, cfg.trajectory_radius_m)
        from_traj = path & ~floor & ~obstacle
        floor = floor | from_traj
    from_free = np.zeros(shape, dtype=bool)
    seed = floor | path
    if cfg.free_space and free_space is not None and seed.any():
        cand = ~floor & ~obstacle & (obstacle_count == 0)
        if cfg.free_max_gap_m >= 0:
            cand &= distance_transform_edt(~seed) * cell <= cfg.free_max_gap_m + 1e-9
        from_free = _free_columns(free_space, cand, lo, cell, axis_a, axis_b, up, floor_height_m, cfg)
        floor = floor | from_free
    floor &= ~obstacle
    blocked = binary_dilation(obstacle, structure=_disk(cfg.robot_radius_m / cell)) if obstacle.any() else obstacle
    traversable = floor & ~blocked
    label = np.full(shape, UNKNOWN, dtype=np.int8)
    label[blocked] = NON_TRAVERSABLE
    label[traversable] = TRAVERSABLE
    return TraversabilityGrid(
        origin_ab=lo, cell_size_m=cell, axis_a_world=axis_a, axis_b_world=axis_b, up_world=up,
        floor_height_m=float(floor_height_m), floor_count=floor_count, obstacle_count=obstacle_count,
        floor_offset_m=floor_offset.astype(np.float32), floor_from_trajectory=from_traj, floor=floor,
        traversable=traversable, label=label, floor_from_free_space=from_free)


def _free_columns(free_space: Any, candidates: np.ndarray, origin: np.ndarray, cell: float,
                  axis_a: np.ndarray, axis_b: np.ndarray, up: np.ndarray, floor_height_m: float,
                  cfg: PlacesConfig) -> np.ndarray:
    """Candidate cells whose centre column is seen free (≥ free_min_hits frames) at every
    free-space voxel step from free_min_height_m to below robot_height_m above the floor."""
    out = candidates.copy()
    step = float(getattr(free_space, "voxel_size_m", cell))
    heights = np.arange(cfg.free_min_height_m, cfg.robot_height_m - 1e-9, step)
    if heights.size == 0:
        return np.zeros_like(candidates)
    for h in heights:
        ii, jj = np.nonzero(out)
        if ii.size == 0:
            break
        a = origin[0] + (ii + 0.5) * cell
        b = origin[1] + (jj + 0.5) * cell
        pts = a[:, None] * axis_a + b[:, None] * axis_b + (floor_height_m + h) * up
        seen = np.asarray(free_space.count_at(pts)) >= cfg.free_min_hits
        out[ii[~seen], jj[~seen]] = False
    return out


# -- 3. tessellation ----------------------------------------------------------------------------

def _run_lengths(ok: np.ndarray, axis: int) -> np.ndarray:
    """Consecutive True cells ending at each cell along ``axis`` (0 where False)."""
    n = ok.shape[axis]
    shape = [1, 1]
    shape[axis] = n
    idx = np.broadcast_to(np.arange(1, n + 1, dtype=np.int32).reshape(shape), ok.shape)
    last_false = np.maximum.accumulate(np.where(ok, 0, idx), axis=axis)
    return idx - last_false


def largest_rectangle(free: np.ndarray, min_cells: int = 1, max_height: int | None = None
                      ) -> tuple[int, int, int, int] | None:
    """Largest-area all-True axis-aligned rectangle of ``free`` (2D bool) whose sides are both
    ≥ ``min_cells`` → (i0, j0, i1, j1) inclusive, or None. ``max_height`` bounds the side along
    the first axis (bounds the cost on large grids). Ties: smallest height first, then the
    first bottom-right corner in row-major order. Cost O(heights × cells), vectorised."""
    free = np.asarray(free, dtype=bool)
    if not free.any():
        return None
    run = _run_lengths(free, 0)  # consecutive True cells ending at (i, j) down the first axis
    max_k = int(run.max()) if max_height is None else min(int(run.max()), int(max_height))
    best_area, best = 0, None
    W = free.shape[1]
    for k in range(max(1, min_cells), max_k + 1):
        ok = run >= k
        if not ok.any():
            break
        width = _run_lengths(ok, 1)  # consecutive ok cells ending at (i, j) along the second axis
        width = np.where(width >= min_cells, width, 0)
        flat = int(np.argmax(width))
        w = int(width.reshape(-1)[flat])
        if w and k * w > best_area:
            i, j = divmod(flat, W)
            best_area, best = k * w, (i - k + 1, j - w + 1, i, j)
    return best


def _split_lengths(n: int, max_cells: int) -> list[int]:
    parts = max(1, math.ceil(n / max_cells))
    edges = np.round(np.linspace(0, n, parts + 1)).astype(int)
    return [int(b - a) for a, b in zip(edges[:-1], edges[1:], strict=True)]


def tessellate(traversable: np.ndarray, min_cells: int, max_cells: int) -> list[tuple[int, int, int, int]]:
    """Greedy largest-rectangle-first decomposition of the traversable cells into disjoint
    rectangles with sides in [min_cells, max_cells] → list of (i0, j0, i1, j1) inclusive."""
    free = np.asarray(traversable, dtype=bool).copy()
    rects: list[tuple[int, int, int, int]] = []
    while True:
        r = largest_rectangle(free, min_cells, max_height=4 * max_cells)
        if r is None:
            break
        i0, j0, i1, j1 = r
        ii = i0
        for hi in _split_lengths(i1 - i0 + 1, max_cells):
            jj = j0
            for wj in _split_lengths(j1 - j0 + 1, max_cells):
                rects.append((ii, jj, ii + hi - 1, jj + wj - 1))
                jj += wj
            ii += hi
        free[i0:i1 + 1, j0:j1 + 1] = False
    # grow into leftover strips too thin for a rectangle of their own
    changed = True
    while changed:
        changed = False
        for n, (i0, j0, i1, j1) in enumerate(rects):
            if i1 - i0 + 1 < max_cells and i0 > 0 and free[i0 - 1, j0:j1 + 1].all():
                free[i0 - 1, j0:j1 + 1] = False
                i0 -= 1
                changed = True
            if i1 - i0 + 1 < max_cells and i1 + 1 < free.shape[0] and free[i1 + 1, j0:j1 + 1].all():
                free[i1 + 1, j0:j1 + 1] = False
                i1 += 1
                changed = True
            if j1 - j0 + 1 < max_cells and j0 > 0 and free[i0:i1 + 1, j0 - 1].all():
                free[i0:i1 + 1, j0 - 1] = False
                j0 -= 1
                changed = True
            if j1 - j0 + 1 < max_cells and j1 + 1 < free.shape[1] and free[i0:i1 + 1, j1 + 1].all():
                free[i0:i1 + 1, j1 + 1] = False
                j1 += 1
                changed = True
            rects[n] = (i0, j0, i1, j1)
    return rects


def side_labels(label: np.ndarray, rect: tuple[int, int, int, int]) -> tuple[str, str, str, str]:
    """Majority label of the cells just outside each side (order :data:`SIDES`); cells outside
    the grid are unknown; ties go to the more restrictive label."""
    i0, j0, i1, j1 = rect
    H, W = label.shape

    def strip(ii: np.ndarray, jj: np.ndarray) -> str:
        inside = (ii >= 0) & (ii < H) & (jj >= 0) & (jj < W)
        vals = np.full(ii.shape, UNKNOWN, dtype=np.int64)
        vals[inside] = label[ii[inside], jj[inside]]
        counts = np.bincount(vals, minlength=3)
        order = (NON_TRAVERSABLE, UNKNOWN, TRAVERSABLE)
        best = max(order, key=lambda c: (counts[c], -order.index(c)))
        return LABEL_NAMES[best]

    js = np.arange(j0, j1 + 1)
    is_ = np.arange(i0, i1 + 1)
    return (strip(np.full(js.shape, i0 - 1), js), strip(np.full(js.shape, i1 + 1), js),
            strip(is_, np.full(is_.shape, j0 - 1)), strip(is_, np.full(is_.shape, j1 + 1)))


def touching_edges(rects: list[tuple[int, int, int, int]], min_overlap_cells: int) -> list[tuple[int, int, int]]:
    """Pairs of rectangles that share a side segment of ≥ ``min_overlap_cells`` cells →
    (index_a, index_b, overlap_cells) with index_a < index_b."""
    if not rects:
        return []
    r = np.asarray(rects, dtype=np.int64)
    i0, j0, i1, j1 = r[:, 0], r[:, 1], r[:, 2], r[:, 3]
    out = []
    for a in range(len(rects)):
        # b lies beyond a's +a side, or beyond a's +b side
        ov_j = np.minimum(j1[a], j1) - np.maximum(j0[a], j0) + 1
        ov_i = np.minimum(i1[a], i1) - np.maximum(i0[a], i0) + 1
        touch_a = (i0 == i1[a] + 1) & (ov_j >= min_overlap_cells)
        touch_b = (j0 == j1[a] + 1) & (ov_i >= min_overlap_cells)
        for b in np.flatnonzero(touch_a):
            out.append((min(a, int(b)), max(a, int(b)), int(ov_j[b])))
        for b in np.flatnonzero(touch_b):
            out.append((min(a, int(b)), max(a, int(b)), int(ov_i[b])))
    return sorted(out)


def corridor_edges(traversable: np.ndarray, rects: list[tuple[int, int, int, int]],
                   connected: set[tuple[int, int]] | None = None) -> list[tuple[int, int, float]]:
    """Rectangles linked through traversable cells that no rectangle covers (a strip narrower
    than the minimum side: the gap between a table and a counter) → (index_a, index_b,
    path_cells) with index_a < index_b: the walking distance in cells between the two
    rectangle centres through the strip.

    The traversable field is already the configuration space of the robot (obstacles grown by
    its footprint), so any 4-connected chain of traversable cells is a passage it fits through.
    Per leftover component, the rectangles bordering it are joined by a minimum spanning tree of
    their geodesic distances (one edge per hop along a corridor, not all pairs); pairs already
    in ``connected`` (touching rectangles) keep their side edge.
    """
    from scipy.ndimage import label as cc_label
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra, minimum_spanning_tree

    if len(rects) < 2:
        return []
    trav = np.asarray(traversable, dtype=bool)
    H, W = trav.shape
    owner = np.full((H, W), -1, np.int64)
    for n, (i0, j0, i1, j1) in enumerate(rects):
        owner[i0:i1 + 1, j0:j1 + 1] = n
    leftover = trav & (owner < 0)
    comp, n_comp = cc_label(leftover)
    if n_comp == 0:
        return []
    connected = connected or set()
    # the graph: every traversable cell (leftover and rectangle cells), 4-neighbour steps of 1
    idx = np.full((H, W), -1, np.int64)
    idx[trav] = np.arange(int(trav.sum()))
    rows, cols = [], []
    for di, dj in ((1, 0), (0, 1)):
        a = idx[: H - di, : W - dj]
        b = idx[di:, dj:]
        ok = (a >= 0) & (b >= 0)
        # within one rectangle or leftover↔rectangle/leftover; never straight from one
        # rectangle into another (that is a side edge, or no edge)
        oa, ob = owner[: H - di, : W - dj][ok], owner[di:, dj:][ok]
        keep = (oa < 0) | (ob < 0) | (oa == ob)
        rows.append(a[ok][keep])
        cols.append(b[ok][keep])
    r = np.concatenate(rows)
    c = np.concatenate(cols)
    n_nodes = int(trav.sum())
    graph = coo_matrix((np.ones(len(r)), (r, c)), shape=(n_nodes, n_nodes)).tocsr()
    centres = np.array([idx[(i0 + i1) // 2, (j0 + j1) // 2] for i0, j0, i1, j1 in rects])
    out: list[tuple[int, int, float]] = []
    for k in range(1, n_comp + 1):
        cells = comp == k
        grown = np.zeros_like(cells)
        grown[1:, :] |= cells[:-1, :]
        grown[:-1, :] |= cells[1:, :]
        grown[:, 1:] |= cells[:, :-1]
        grown[:, :-1] |= cells[:, 1:]
        members = np.unique(owner[grown & (owner >= 0)])
        if len(members) < 2:
            continue
        # walking distances restricted to this component plus the bordering rectangles
        allowed = cells | np.isin(owner, members)
        sub_nodes = idx[allowed]
        sub = graph[sub_nodes][:, sub_nodes]
        pos = {int(v): n for n, v in enumerate(sub_nodes)}
        src = [pos[int(centres[m])] for m in members]
        dist = dijkstra(sub, directed=False, indices=src)[:, src]
        finite = np.where(np.isfinite(dist), dist, 0.0)
        tree = minimum_spanning_tree(coo_matrix(np.triu(finite + (finite > 0) * 1e-9, 1))).tocoo()
        for a, b in zip(tree.row, tree.col, strict=True):
            ia, ib = sorted((int(members[a]), int(members[b])))
            if (ia, ib) not in connected and np.isfinite(dist[a, b]):
                out.append((ia, ib, float(dist[a, b])))
    return sorted(set(out))


# -- 4. everything together ---------------------------------------------------------------------

def extract_places(surface_points_xyz: np.ndarray, surface_normals_xyz: np.ndarray | None = None,
                   T_world_cams: np.ndarray | None = None, up_world: np.ndarray | None = None,
                   obstacle_points_xyz: np.ndarray | None = None,
                   config: PlacesConfig | None = None, free_space: Any = None) -> PlacesResult:
    """Places and their graph from the background surface.

    ``surface_points_xyz`` / ``surface_normals_xyz``: (N, 3) world background surface (e.g.
    :meth:`BackgroundVolume.extract_points`). ``T_world_cams``: (K, 4, 4) camera poses of the
    window (up estimate, floor search below the cameras, trajectory floor). ``up_world``: the
    source's up direction (−gravity) when known. ``obstacle_points_xyz``: static fragment
    points; fragments are cut out of the background volume, so they must be passed here to
    block the robot. ``free_space``: the free-space accumulator
    (:class:`~daaam_cli.mapping.freespace.FreeSpaceGrid`) for ``config.free_space``.
    """
    cfg = config or PlacesConfig()
    t0 = time.perf_counter()
    pts = np.asarray(surface_points_xyz, dtype=np.float64).reshape(-1, 3)
    normals = None if surface_normals_xyz is None else np.asarray(surface_normals_xyz, dtype=np.float64).reshape(-1, 3)
    if normals is not None and normals.shape[0] != pts.shape[0]:
        raise ValueError(f"{normals.shape[0]} normals for {pts.shape[0]} surface points")
    T = None if T_world_cams is None else np.asarray(T_world_cams, dtype=np.float64).reshape(-1, 4, 4)
    if up_world is not None:
        up, source = _unit(up_world), "given"
    elif T is not None and T.shape[0]:
        up, source = estimate_up_world(pts, normals, T, cfg)
    else:
        raise ValueError("extract_places needs up_world or camera poses (T_world_cams) to find up")
    t_up = time.perf_counter()
    cam_pos = None if T is None else T[:, :3, 3]
    below = None if cam_pos is None or cam_pos.shape[0] == 0 else float(np.median(cam_pos @ up))
    floor_h = estimate_floor_height(pts, normals, up, cfg, below_height_m=below)
    up_prior = up
    if floor_h is not None:
        refit = refine_floor_plane(pts, normals, up, floor_h, cfg)
        if refit is not None:
            up, floor_h = refit
            source += "+floor"
    t_floor = time.perf_counter()
    timings = {"up_ms": 1e3 * (t_up - t0), "floor_ms": 1e3 * (t_floor - t_up)}
    if floor_h is None:
        return PlacesResult(up, source, float("nan"), False, [], [], None, up_prior_world=up_prior,
                            note=f"no horizontal plane of ≥ {cfg.floor_min_points} up-facing surface points "
                                 "below the cameras: the floor was not seen", timings_ms=timings)
    grid = build_traversability_grid(pts, normals, up, floor_h, cam_pos, obstacle_points_xyz, cfg, free_space)
    t_grid = time.perf_counter()
    cell = cfg.cell_size_m
    min_cells = max(1, int(math.ceil(cfg.min_side_m / cell - 1e-9)))
    max_cells = max(min_cells, int(math.floor(cfg.max_side_m / cell + 1e-9)))
    rects = tessellate(grid.traversable, min_cells, max_cells)
    rects.sort(key=lambda r: (r[0], r[1]))
    t_tess = time.perf_counter()
    places = []
    for pid, (i0, j0, i1, j1) in enumerate(rects):
        a0 = grid.origin_ab[0] + i0 * cell
        b0 = grid.origin_ab[1] + j0 * cell
        a1 = grid.origin_ab[0] + (i1 + 1) * cell
        b1 = grid.origin_ab[1] + (j1 + 1) * cell
        centre_ab = np.array([(a0 + a1) / 2, (b0 + b1) / 2])
        corners = grid.ab_to_world(np.array([[a0, b0], [a1, b0], [a1, b1], [a0, b1]]))
        ci, cj = (i0 + i1) / 2.0, (j0 + j1) / 2.0
        core = grid.floor_offset_m[int(math.floor(ci)):int(math.ceil(ci)) + 1,
                                   int(math.floor(cj)):int(math.ceil(cj)) + 1]
        vals = core[np.isfinite(core)]
        if vals.size == 0:
            whole = grid.floor_offset_m[i0:i1 + 1, j0:j1 + 1]
            vals = whole[np.isfinite(whole)]
        dh = float(np.median(vals)) if vals.size else 0.0
        places.append(Place(
            place_id=pid,
            centre_xyz=grid.ab_to_world(centre_ab)[0],
            floor_xyz=grid.ab_to_world(centre_ab, dh)[0],
            corners_xyz=corners,
            size_m=(float(a1 - a0), float(b1 - b0)),
            side_labels=side_labels(grid.label, (i0, j0, i1, j1)),
            cell_box=(int(i0), int(j0), int(i1), int(j1)),
        ))
    min_overlap = max(1, int(math.ceil(cfg.min_edge_overlap_m / cell - 1e-9)))
    edges = [PlaceEdge(a, b, n * cell, "side", float(np.linalg.norm(places[a].centre_xyz - places[b].centre_xyz)))
             for a, b, n in touching_edges(rects, min_overlap)]
    if cfg.corridor_edges:
        linked = {(e.place_a, e.place_b) for e in edges}
        edges += [PlaceEdge(a, b, 0.0, "corridor", n * cell) for a, b, n in corridor_edges(grid.traversable, rects, linked)]
        edges.sort(key=lambda e: (e.place_a, e.place_b))
    t_end = time.perf_counter()
    timings.update(grid_ms=1e3 * (t_grid - t_floor), tessellate_ms=1e3 * (t_tess - t_grid),
                   places_ms=1e3 * (t_end - t_tess), total_ms=1e3 * (t_end - t0))
    return PlacesResult(up, source, float(floor_h), True, places, edges, grid, up_prior_world=up_prior,
                        timings_ms=timings, footprint_radius_m=float(cfg.robot_radius_m))
