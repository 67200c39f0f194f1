"""The root configuration: one section per stage (each defined in its own package)."""

from __future__ import annotations

from dataclasses import dataclass, field

from daaam_cli.cluster.config import ClusterConfig
from daaam_cli.core.config_fields import doc
from daaam_cli.describe.config import DescribeConfig
from daaam_cli.export.config import ExportConfig
from daaam_cli.ingest.config import IngestConfig
from daaam_cli.mapping.stage_config import MapConfig
from daaam_cli.optimize.config import OptimizeConfig
from daaam_cli.query.config import QueryConfig
from daaam_cli.runtime_config import RuntimeConfig
from daaam_cli.sim.config import SimConfig


@dataclass
class DaaamConfig:
    """Everything the pipeline can be told. ``configs/default.yaml`` holds the defaults."""

    runtime: RuntimeConfig = field(default_factory=RuntimeConfig, metadata=doc("Threads, seeds."))
    ingest: IngestConfig = field(default_factory=IngestConfig, metadata=doc("Reading recordings."))
    map: MapConfig = field(default_factory=MapConfig, metadata=doc(
        "Fragments, tracking, 3D lifting, background volume, places (`daaam map`)."))
    describe: DescribeConfig = field(default_factory=DescribeConfig, metadata=doc(
        "Frame selection, localized captioning, embeddings, place descriptions (`daaam describe`)."))
    optimize: OptimizeConfig = field(default_factory=OptimizeConfig, metadata=doc(
        "Factor graph and reconciliation (`daaam optimize`)."))
    cluster: ClusterConfig = field(default_factory=ClusterConfig, metadata=doc("Regions (`daaam cluster`)."))
    export: ExportConfig = field(default_factory=ExportConfig, metadata=doc("Export formats (`daaam export`)."))
    query: QueryConfig = field(default_factory=QueryConfig, metadata=doc(
        "The tool-calling query agent and its LLM endpoint."))
    sim: SimConfig = field(default_factory=SimConfig, metadata=doc(
        "Synthetic recordings with ground truth and questions (`daaam sim`)."))
