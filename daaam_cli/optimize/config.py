"""Configuration of the optimize stage (factor graph + reconciliation)."""

from __future__ import annotations

from dataclasses import dataclass, field

from daaam_cli.core.config_fields import doc
from daaam_cli.optimize.factor_graph import FactorGraphConfig
from daaam_cli.optimize.reconcile import ReconcileParams


@dataclass
class OptimizeConfig:
    """Factor-graph noise models and the reconciliation thresholds."""

    enabled: bool = field(default=True, metadata=doc("Run the factor-graph optimisation (else keep positions)."))
    pose_stride: int = field(default=1, metadata=doc("Use every n-th trajectory pose as a factor-graph variable."))
    factor_graph: FactorGraphConfig = field(default_factory=FactorGraphConfig, metadata=doc(
        "Noise models of the pose priors, odometry and landmark factors."))
    reconcile: ReconcileParams = field(default_factory=ReconcileParams, metadata=doc(
        "When two fragments are one object."))
    timeline_gap_s: float = field(default=1.0, metadata=doc(
        "Observations closer in time than this join one interval of an object's observation timeline, seconds."))
    box_group_min_frames: int = field(default=2, metadata=doc(
        "Fragments the map's detector saw inside one box together in at least this many frames ..."))
    box_group_min_share: float = field(default=0.5, metadata=doc(
        "... and in at least this share of its frames where both were observed are parts of one object."))
