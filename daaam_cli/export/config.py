"""Configuration of the export stage."""

from __future__ import annotations

from dataclasses import dataclass, field

from daaam_cli.core.config_fields import doc


@dataclass
class ExportConfig:
    """Which files `daaam export` writes into RUN/export/."""

    formats: list[str] = field(default_factory=lambda: ["json", "graphml", "spark-dsg", "png"], metadata=doc(
        "Any of json, graphml, spark-dsg, png (top view), render (a 3D picture), rrd (Rerun; the rerun extra), "
        "mcap (Foxglove; the foxglove extra), colmap (cameras and poses as a COLMAP model, a folder)."))
    json_features: bool = field(default=False, metadata=doc(
        "Include the feature vectors in scene_graph.json (the query tools read RUN/cluster/scene_graph.json)."))
    rrd_images_every: int = field(default=0, metadata=doc(
        "rrd and mcap: also write every N-th colour frame (with the objects' masks in rrd); 0 = no images."))
    viewer_max_triangles: int = field(default=200_000, metadata=doc(
        "render, rrd and mcap: the background mesh is decimated to at most this many triangles (0 = as mapped)."))
    colmap_every: int = field(default=1, metadata=doc("colmap: every N-th frame becomes an image of the model."))
    colmap_images: bool = field(default=True, metadata=doc(
        "colmap: also write the images (and depth PNGs) the model names, so the folder is a dataset."))
