"""Configuration of the export stage."""

from __future__ import annotations

from dataclasses import dataclass, field

from daaam_cli.core.config_fields import doc


@dataclass
class ExportConfig:
    """Which files `daaam export` writes into RUN/export/."""

    formats: list[str] = field(default_factory=lambda: ["json", "graphml", "spark-dsg", "png"], metadata=doc(
        "Any of json, graphml, spark-dsg, png."))
    json_features: bool = field(default=False, metadata=doc(
        "Include the feature vectors in scene_graph.json (the query tools read RUN/cluster/scene_graph.json)."))
