"""The root configuration: one section per stage (each defined in its own package)."""

from __future__ import annotations

from dataclasses import dataclass, field

from daaam_cli.configuration import doc
from daaam_cli.ingest.config import IngestConfig
from daaam_cli.runtime_config import RuntimeConfig


@dataclass
class DaaamConfig:
    """Everything the pipeline can be told. ``configs/default.yaml`` holds the defaults."""

    runtime: RuntimeConfig = field(default_factory=RuntimeConfig, metadata=doc("Threads, seeds."))
    ingest: IngestConfig = field(default_factory=IngestConfig, metadata=doc("Reading recordings."))
