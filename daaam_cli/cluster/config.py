"""Configuration of the cluster stage (regions and their summaries)."""

from __future__ import annotations

from dataclasses import dataclass, field

from daaam_cli.configuration import doc


@dataclass
class ClusterConfig:
    """Regions from the places graph."""

    method: str = field(default="louvain", metadata=doc(
        "Modularity-based community detection: 'louvain' (networkx, seeded) or 'greedy'."))
    resolution: float = field(default=1.0, metadata=doc("Modularity resolution (larger: more, smaller regions)."))
    min_edge_weight: float = field(default=0.05, metadata=doc(
        "Floor of an edge's similarity weight, so topology still joins dissimilar neighbours."))
    min_region_places: int = field(default=2, metadata=doc(
        "Regions with fewer places join the neighbouring region they share most edges with."))
    visit_min_duration_s: float = field(default=2.0, metadata=doc(
        "Shorter stays in a region (e.g. driving along a border) merge into the surrounding visit, seconds."))
    summary_max_objects: int = field(default=20, metadata=doc(
        "Objects sampled by farthest-point sampling for a region's summary."))
    use_llm: bool = field(default=True, metadata=doc(
        "Summarise regions with the LLM of the `query` section when an endpoint is configured."))
