"""Shared types of the traversability places: the cell labels (:data:`UNKNOWN`,
:data:`TRAVERSABLE`, :data:`NON_TRAVERSABLE`), the side order :data:`SIDES`, one place
(:class:`Place`) and one edge (:class:`PlaceEdge`) of the places graph, the gravity-aligned
2D field (:class:`TraversabilityGrid`) and everything together (:class:`PlacesResult`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

UNKNOWN, TRAVERSABLE, NON_TRAVERSABLE = 0, 1, 2
LABEL_NAMES = {UNKNOWN: "unknown", TRAVERSABLE: "traversable", NON_TRAVERSABLE: "non_traversable"}
SIDES = ("-a", "+a", "-b", "+b")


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
