"""The map stage's configuration section: its sub-stages' dataclasses composed."""

from __future__ import annotations

from dataclasses import dataclass, field

from daaam_cli.core.config_fields import doc
from daaam_cli.mapping.background import BackgroundConfig
from daaam_cli.mapping.config import SegmenterConfig, TrackerConfig
from daaam_cli.mapping.depthless import DepthlessConfig
from daaam_cli.mapping.detections import MapDetectorConfig
from daaam_cli.mapping.freespace import FreeSpaceConfig
from daaam_cli.mapping.lift import LiftConfig
from daaam_cli.mapping.places import PlacesConfig
from daaam_cli.mapping.revisit import RevisitConfig
from daaam_cli.mapping.sightings import SightingsConfig


@dataclass
class MapConfig:
    """Segmentation, tracking, lifting, background volume and places."""

    segmenter: SegmenterConfig = field(default_factory=SegmenterConfig, metadata=doc("Per-frame segmentation."))
    tracker: TrackerConfig = field(default_factory=TrackerConfig, metadata=doc("BoT-SORT-style tracking."))
    lift: LiftConfig = field(default_factory=LiftConfig, metadata=doc("Lifting fragments to 3D."))
    revisit: RevisitConfig = field(default_factory=RevisitConfig, metadata=doc(
        "Revisits: a retired track on a surface the map holds joins that surface's track."))
    sightings: SightingsConfig = field(default_factory=SightingsConfig, metadata=doc(
        "Sightings: segments too small to track count on the timeline of the object they land on."))
    background: BackgroundConfig = field(default_factory=BackgroundConfig, metadata=doc("Background TSDF."))
    free_space: FreeSpaceConfig = field(default_factory=FreeSpaceConfig, metadata=doc(
        "Coarse free-space voxels seen through by depth rays (used when places.free_space)."))
    places: PlacesConfig = field(default_factory=PlacesConfig, metadata=doc("Traversability places."))
    detector: MapDetectorConfig = field(default_factory=MapDetectorConfig, metadata=doc(
        "The object detector on every n-th frame: its boxes split, carve and group segments, and tracks vote "
        "for their classes."))
    depthless: DepthlessConfig = field(default_factory=DepthlessConfig, metadata=doc(
        "Objects the depth has nothing of (a steel sink, a lit screen): placed where the rays through their "
        "detection boxes meet."))
    frame_stride: int = field(default=1, metadata=doc("Process every n-th ingested frame."))
    workers: int = field(default=0, metadata=doc(
        "Map workers: 1 prepares each frame in this process; 2 decodes, segments and detects the next "
        "frames in a second process while this one tracks, lifts and integrates (the same artifacts, "
        "byte for byte); 0 = as runtime.workers.", affects_results=False))
    integrate_stride: int = field(default=1, metadata=doc(
        "Integrate every n-th processed frame into the background volume."))
    place_visibility_depth_m: float = field(default=4.0, metadata=doc(
        "A place counts as observed in a frame when its floor point is in view within this range, metres."))
    floor_fragment_max_height_m: float = field(default=0.05, metadata=doc(
        "Fragments lying entirely within this height of the floor (floor texture, rug edges, the floor "
        "itself split off by the segmenter) are dropped as background. 0 keeps them."))
    debug_images: int = field(default=0, metadata=doc(
        "Write this many overlay pictures of fragments and track ids to RUN/map/debug/."))
