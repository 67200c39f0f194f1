"""Configuration of the map stage's front end: segmentation, tracking and lifting (paper §3A).

The dataclasses are self-contained with defaults; the map stage composes them into its
``MapConfig``. Pixel quantities are given for a 640×480 image and scaled with the image
area (``*_px``) at run time.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from daaam_cli.core.config_fields import doc


@dataclass
class SegmenterConfig:
    """How each RGB-D frame is split into object segments."""

    name: str = field(default="geometric", metadata=doc(
        "Segmenter backend: geometric (default, CPU, no weights), oracle (ground-truth instance "
        "ids of a `daaam sim` recording) or fastsam (ultralytics FastSAM, optional extra)."))
    min_area_px: int = field(default=300, metadata=doc(
        "Smallest segment kept, in pixels of a 640×480 image (scaled with the image area)."))
    sighting_min_area_px: int = field(default=100, metadata=doc(
        "geometric: a segment smaller than min_area_px but at least this (640×480 pixels) is a sighting, not a "
        "segment: not tracked or lifted, but when it lands on an object's points (and its colour agrees) it "
        "counts on that object's timeline: a mug first glimpsed 3.6 m away as 30 pixels of a 320×240 image, "
        "minutes before it is close enough to track (0: off)."))
    max_area_fraction: float = field(default=0.75, metadata=doc(
        "Segments covering more than this fraction of the image are dropped (room structure)."))
    up_world: list[float] | None = field(default=None, metadata=doc(
        "World up direction (e.g. −gravity from ingest); None: estimated online from the camera "
        "poses and the dominant horizontal planes."))
    # geometric backend
    work_width_px: int = field(default=320, metadata=doc(
        "geometric: width of the internal working image (320×240 for 640×480 input; never "
        "upsampled); normals and planes use half of it."))
    max_depth_m: float = field(default=6.0, metadata=doc(
        "geometric: depth beyond this range is treated as invalid (too noisy to segment)."))
    depth_edge_abs_m: float = field(default=0.025, metadata=doc(
        "geometric: depth discontinuity threshold between neighbouring pixels, constant part (m)."))
    depth_edge_rel: float = field(default=0.03, metadata=doc(
        "geometric: depth discontinuity threshold, part proportional to depth (× depth)."))
    concave_edge_deg: float = field(default=30.0, metadata=doc(
        "geometric: neighbouring normals meeting at a concave crease sharper than this cut segments "
        "(convex creases, e.g. box corners, never cut)."))
    color_edge: float = field(default=16.0, metadata=doc(
        "geometric: colour difference between pixels two apart that cuts segments: 200 × the "
        "change of chromaticity (r, g)/(r+g+b), which shading does not change, combined with "
        "`color_intensity_weight` × the change of intensity."))
    color_intensity_weight: float = field(default=0.1, metadata=doc(
        "geometric: weight of intensity (0–255) in the colour difference; low, so that the shaded "
        "faces of one object are not cut apart."))
    plane_inlier_m: float = field(default=0.02, metadata=doc(
        "geometric: plane fit inlier distance at 1 m (grows linearly with depth)."))
    plane_min_fraction: float = field(default=0.04, metadata=doc(
        "geometric: smallest plane searched for, as a fraction of the valid pixels."))
    max_planes: int = field(default=5, metadata=doc("geometric: most planes extracted per frame."))
    wall_min_width_m: float = field(default=2.0, metadata=doc(
        "geometric: a vertical plane wider than this is a wall (background)."))
    wall_min_height_m: float = field(default=1.5, metadata=doc(
        "geometric: a vertical plane reaching this high above the floor is a wall (background); "
        "1.0 m suffices when it leaves the top of the image. Lower vertical planes (cabinet fronts, "
        "sofa backs) stay objects."))
    wall_plane_tol_m: float = field(default=0.03, metadata=doc(
        "geometric: a narrow vertical plane within this of the plane of a wall seen earlier (same "
        "facing, within wall_extend_m of its extent) is a piece of that wall: background, metres. "
        "Only tall walls are remembered (wall_min_height_m): a row of cabinet fronts wide enough to be "
        "background in one view would otherwise hide each of those cabinets ever after. 0 disables."))
    wall_extend_m: float = field(default=1.0, metadata=doc(
        "geometric: how far beyond a remembered wall's seen extent its plane still counts, metres "
        "(the wall above a door continues the wall beside it)."))
    floor_height_tol_m: float = field(default=0.2, metadata=doc(
        "geometric: a horizontal plane within this height of the lowest one seen is floor (background)."))
    support_min_area_m2: float = field(default=0.25, metadata=doc(
        "geometric: foreground horizontal planes larger than this (table tops, counters) are cut from "
        "the objects standing on them."))
    seed: int = field(default=0, metadata=doc("geometric: seed of the RANSAC sampler (deterministic)."))
    # fastsam backend
    weights_path: str | None = field(default=None, metadata=doc(
        "fastsam: local path of the FastSAM weights (e.g. FastSAM-s.pt); nothing is downloaded."))
    imgsz: int = field(default=640, metadata=doc("fastsam: inference image size."))
    conf: float = field(default=0.4, metadata=doc("fastsam: confidence threshold."))
    iou: float = field(default=0.9, metadata=doc("fastsam: NMS IoU threshold."))
    device: str = field(default="cpu", metadata=doc("fastsam: torch device."))


@dataclass
class TrackerConfig:
    """BoT-SORT-style association of segments across frames, compensated by the known poses."""

    association: str = field(default="auto", metadata=doc(
        "'botsort' (default for real segmenters), 'ground_truth' (track id = the segment's ground-truth id; "
        "for ablations with the simulator's oracle) or 'auto' (ground_truth with the oracle segmenter, else "
        "botsort)."))
    track_buffer: int = field(default=30, metadata=doc(
        "Frames a lost track is kept for re-identification before it is removed (authors: 30)."))
    min_obs_per_track: int = field(default=8, metadata=doc(
        "Tracks with fewer observations are not turned into fragments (authors: 8)."))
    high_thresh: float = field(default=0.5, metadata=doc(
        "Segments scoring at least this are matched in the first stage."))
    low_thresh: float = field(default=0.1, metadata=doc(
        "Segments scoring below this are ignored; between low and high they only extend "
        "existing tracks (second stage)."))
    new_track_thresh: float = field(default=0.6, metadata=doc(
        "Unmatched segments scoring at least this start a new track."))
    match_thresh: float = field(default=0.8, metadata=doc(
        "Largest association cost (1 − blended IoU) accepted in the first stage."))
    low_match_thresh: float = field(default=0.5, metadata=doc(
        "Largest association cost accepted in the second (low-score) stage."))
    mask_iou_weight: float = field(default=0.5, metadata=doc(
        "Weight of the mask IoU of the pose-warped track mask in the cost (box IoU gets the rest)."))
    centroid_gate_m: float = field(default=0.5, metadata=doc(
        "3D check: a match is rejected when the segment's 3D centroid is farther than this plus "
        "`centroid_gate_extent` × the track's extent from the track's last centroid."))
    centroid_gate_extent: float = field(default=1.0, metadata=doc(
        "3D check: multiple of the track's 3D extent added to the centroid gate."))
    occluded_fraction: float = field(default=0.8, metadata=doc(
        "A track whose warped points are hidden behind nearer depth for more than this fraction "
        "is treated as occluded and not matched in that frame."))
    track_points: int = field(default=300, metadata=doc(
        "3D points kept per track (world frame) to warp its mask into the next camera."))


@dataclass
class LiftConfig:
    """How masks are lifted to world-frame fragments."""

    voxel_size_m: float = field(default=0.02, metadata=doc(
        "Voxel size of each fragment's point set (one averaged point per voxel), metres."))
    max_points_per_fragment: int = field(default=20000, metadata=doc(
        "Cap on the points kept per fragment (evenly subsampled at finalize; while mapping the "
        "store keeps at most 4x this many voxels, dropping the least recently seen)."))
    spill_retired_tracks: bool = field(default=True, metadata=doc(
        "Keep the geometry of tracks the tracker retired on disk (RUN/map/.spill) until the end of the map "
        "stage, so memory does not grow with every track of a long recording; false keeps it in memory."))
    max_pixels_per_observation: int = field(default=4000, metadata=doc(
        "Masks with more valid-depth pixels are evenly subsampled to this many before lifting."))
    min_valid_pixels: int = field(default=20, metadata=doc(
        "An observation with fewer valid-depth mask pixels gets no 3D centroid (NaN)."))
    depth_min_m: float = field(default=0.1, metadata=doc("Depth readings below this are ignored, metres."))
    depth_max_m: float = field(default=6.0, metadata=doc("Depth readings beyond this are ignored, metres."))
    depth_band_rel: float = field(default=0.25, metadata=doc(
        "Depth outlier rejection: mask pixels whose depth differs from the mask's median depth by "
        "more than a band are dropped (mask edges that bleed onto the background). The band is "
        "the mask's lateral size in metres (its box's longer side × median depth / fx: objects "
        "are about as deep as they are wide), capped at this fraction of the median depth and "
        "at least depth_band_min_m."))
    depth_band_min_m: float = field(default=0.15, metadata=doc("Lower bound of the depth band, metres."))
    depth_gap_m: float = field(default=0.1, metadata=doc(
        "Depth outlier rejection, second rule: the mask's depths, sorted, are cut at the first gap "
        "wider than this (or depth_gap_rel × median depth) on either side of the median, which "
        "separates the object from background seen past its silhouette."))
    depth_gap_rel: float = field(default=0.05, metadata=doc("Relative part of the depth gap (× median depth)."))
    min_obs: int = field(default=8, metadata=doc(
        "Tracks with fewer observations are not turned into fragments (min_obs_per_track)."))
    min_voxel_views: int = field(default=2, metadata=doc(
        "A fragment drops the pieces of its points (voxels that touch) none of whose voxels at least "
        "this many of its track's views hit (1: keep every voxel). One frame whose segment leaked onto "
        "a neighbour otherwise adds that neighbour's surface to the fragment for good: its box, centre "
        "and colour, and a part-of test that finds the neighbour's own fragment lying on it. An edge "
        "seen once touches the rest of the surface and stays. Tracks with fewer than twice as many "
        "views keep every voxel."))
    island_gap_m: float = field(default=0.05, metadata=doc(
        "The island filter (min_voxel_views) keeps a piece that comes within this of a confirmed one "
        "(a surface's far side seen once through a gap), metres."))
    min_confirmed_share: float = field(default=0.5, metadata=doc(
        "The island filter (min_voxel_views) is skipped when it would keep less than this share of a "
        "fragment's voxels (a surface swept past once, a moving object's last position)."))
    dynamic_threshold_m: float = field(default=1.0, metadata=doc(
        "A fragment whose centre moves farther than this is dynamic and keeps a trajectory. The "
        "move is the largest distance between smoothed per-observation centroids minus the "
        "object's size (the median over observations of the largest side of the observed points' "
        "5-95 % box): the centroid of the visible surface of a static object shifts by up to its "
        "size as the viewpoint changes (a 1.2 m table seen from both ends: 0.9-1.1 m)."))
    motion_check: bool = field(default=True, metadata=doc(
        "Confirm a dynamic fragment by looking through the space it left: the surface points of "
        "its earlier positions are projected into the frames taken once it had arrived at its final "
        "position (and after each point was last observed); it stays dynamic unless those frames "
        "mostly still see a surface there (a long counter "
        "seen piece by piece has a travelling centroid too, but its surface never goes away)."))
    motion_min_through: float = field(default=0.2, metadata=doc(
        "Motion check: the fraction of votes that must see through the left-behind points "
        "(7-Scenes false alarms: 0.01-0.10; a moved sim box: 0.76)."))
    motion_min_votes: int = field(default=50, metadata=doc(
        "Motion check: fewer votes (the old position was not looked at again) leave the fragment "
        "dynamic."))
    motion_through_margin_m: float = field(default=0.1, metadata=doc(
        "Motion check: a return farther than this beyond a left-behind point sees through it, metres."))
    motion_consistent_margin_m: float = field(default=0.05, metadata=doc(
        "Motion check: a return within this of a left-behind point sees it still there, metres "
        "(tight, so the table top behind an object taken off it does not count)."))
    motion_sample_points: int = field(default=400, metadata=doc(
        "Motion check: left-behind points tested (evenly subsampled)."))
    absence_min_share: float = field(default=0.7, metadata=doc(
        "Absence (a static fragment's place seen empty, the placements' absent_since_s): the first frame, at "
        "least a second after the fragment was last observed, in which at least this share of its voting "
        "surface points are seen through (absence_through_margin_m); 0 turns it off."))
    absence_through_margin_m: float = field(default=0.05, metadata=doc(
        "Absence: a return farther than this beyond a surface point sees through it, metres (a return within "
        "the smaller of this and motion_consistent_margin_m sees it still there). 0.05, not the motion "
        "check's 0.1: a flat book taken off a cabinet leaves the cabinet top 5-10 cm behind its points along "
        "the rays (the 30-minute sim's move #39 is then known); the static 7-Scenes kitchen shows no absence "
        "at 0.05, one at 0.03."))
    absence_min_votes: int = field(default=10, metadata=doc(
        "Absence: ... and at least this many of its points see through (a glance at the place's edge does not count)."))
    absence_sample_points: int = field(default=48, metadata=doc(
        "Absence: surface points tested per fragment (evenly subsampled)."))
    absence_every_s: float = field(default=0.5, metadata=doc(
        "Absence: frames are tested at most this often (seconds): the time of absence is known to this resolution."))
    absence_colour_change: float = field(default=0.0, metadata=doc(
        "Absence by colour (a flat object, a book on a cabinet, leaves no hole to see through): frames tested "
        "for absence keep their colour as block means, and a block inside the fragment's projection, where the "
        "depth still shows a surface, has changed when its chromaticity differs from the fragment's points' "
        "there by more than this (and looks the same within half of it); 0 (default) turns it off. Off because "
        "on the static 7-Scenes kitchen 0.06 said 10 objects gone, and 0.08 with 3 blocks in 3 views still 7 "
        "(a real camera's colour is not registered to its depth and drifts with exposure); 0.06 suits "
        "simulated recordings."))
    absence_colour_block_px: int = field(default=8, metadata=doc(
        "Absence by colour: the colour blocks' side, pixels of a 640×480 image (scaled with its width)."))
    absence_colour_min_blocks: int = field(default=2, metadata=doc(
        "Absence by colour: at least this many blocks changed, and absence_min_share of those that vote ..."))
    absence_colour_views: int = field(default=2, metadata=doc(
        "... in this many tested frames in a row (a frame in which most blocks look the same starts again): the "
        "place is seen empty at the first of them."))
    absence_colour_sample_points: int = field(default=400, metadata=doc(
        "Absence by colour: surface points tested per fragment (evenly subsampled; the blocks inside its "
        "projection are those its points fill)."))
    smoothing_window: int = field(default=5, metadata=doc(
        "Running-median window (observations) applied to the per-observation centroids before "
        "the dynamic test."))
    bbox_percentiles: tuple[float, float] = field(default=(2.0, 98.0), metadata=doc(
        "Percentiles of the fragment points that bound its robust bounding box (the box is then "
        "widened by the share the percentiles cut from a uniformly sampled side, 2 % + 2 %)."))
