"""Configuration of the cluster stage (regions and their summaries)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from daaam_cli.core.config_fields import doc


@dataclass
class ClusterConfig:
    """Regions from the places graph."""

    method: Literal["louvain", "greedy"] = field(default="louvain", metadata=doc(
        "Modularity-based community detection: 'louvain' (networkx, seeded) or 'greedy'."))
    resolution: float = field(default=1.0, metadata=doc("Modularity resolution (larger: more, smaller regions)."))
    weight_temperature: float = field(default=0.05, metadata=doc(
        "Edge weight exp(-(1 - cosine) / temperature) of two places' features: small values separate rooms "
        "whose floors are described differently."))
    min_edge_weight: float = field(default=0.05, metadata=doc(
        "Floor of an edge's similarity weight, so topology still joins dissimilar neighbours."))
    trajectory_edges: bool = field(default=True, metadata=doc(
        "Join places the agent moved between directly (the trajectory proves they are connected)."))
    trajectory_edge_max_m: float = field(default=3.0, metadata=doc(
        "Longest place-to-place step accepted from the trajectory, metres."))
    min_region_area_m2: float = field(default=4.0, metadata=doc(
        "Regions whose places cover less floor than this join the neighbour they are most strongly "
        "tied to (summed edge similarity), m². About a 2 m x 2 m room: places cover only the floor "
        "that was seen, so a briefly visited bedroom covers 5 m² of its 19 m² (6 m² merged it away)."))
    visit_min_duration_s: float = field(default=2.0, metadata=doc(
        "Shorter stays in a region (e.g. driving along a border) merge into the surrounding visit, seconds."))
    summary_max_objects: int = field(default=20, metadata=doc(
        "Objects sampled by farthest-point sampling for a region's summary."))
    use_llm: bool = field(default=True, metadata=doc(
        "Summarise regions with the LLM of the `query` section when an endpoint is configured."))
