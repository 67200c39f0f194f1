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

Modules, in pipeline order: ``config`` (:class:`PlacesConfig`, :func:`resolve_platform`),
``types`` (labels, :class:`Place`, :class:`PlaceEdge`, :class:`TraversabilityGrid`,
:class:`PlacesResult`), ``floor`` (step 1), ``grid`` (step 2), ``rectangles`` (step 3),
``edges`` (step 4) and ``extract`` (:func:`extract_places`, all steps together). The picture
``map/traversability.png`` is drawn by :mod:`daaam_cli.mapping.debug`.
"""

from __future__ import annotations

from daaam_cli.mapping.places.config import PlacesConfig, resolve_platform
from daaam_cli.mapping.places.edges import corridor_edges, touching_edges
from daaam_cli.mapping.places.extract import extract_places
from daaam_cli.mapping.places.floor import (
    camera_up_world,
    estimate_floor_height,
    estimate_up_world,
    refine_floor_plane,
)
from daaam_cli.mapping.places.grid import build_traversability_grid
from daaam_cli.mapping.places.rectangles import largest_rectangle, side_labels, tessellate
from daaam_cli.mapping.places.types import (
    LABEL_NAMES,
    NON_TRAVERSABLE,
    SIDES,
    TRAVERSABLE,
    UNKNOWN,
    Place,
    PlaceEdge,
    PlacesResult,
    TraversabilityGrid,
)

__all__ = [
    "LABEL_NAMES",
    "NON_TRAVERSABLE",
    "SIDES",
    "TRAVERSABLE",
    "UNKNOWN",
    "Place",
    "PlaceEdge",
    "PlacesConfig",
    "PlacesResult",
    "TraversabilityGrid",
    "build_traversability_grid",
    "camera_up_world",
    "corridor_edges",
    "estimate_floor_height",
    "estimate_up_world",
    "extract_places",
    "largest_rectangle",
    "refine_floor_plane",
    "resolve_platform",
    "side_labels",
    "tessellate",
    "touching_edges",
]
