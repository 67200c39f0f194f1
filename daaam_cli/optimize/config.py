"""Configuration of the optimize stage (factor graph + reconciliation)."""

from __future__ import annotations

from dataclasses import dataclass, field

from daaam_cli.configuration import doc


@dataclass
class OptimizeConfig:
    """Factor-graph noise models and the reconciliation thresholds."""

    enabled: bool = field(default=True, metadata=doc("Run the factor-graph optimisation (else keep positions)."))
    pose_stride: int = field(default=1, metadata=doc("Use every n-th trajectory pose as a factor-graph variable."))
    prior_rot_sigma_rad: float = field(default=0.05, metadata=doc("Pose prior rotation sigma, radians."))
    prior_trans_sigma_m: float = field(default=0.10, metadata=doc("Pose prior translation sigma, metres."))
    odom_rot_sigma_rad: float = field(default=0.01, metadata=doc("Between-factor rotation sigma, radians."))
    odom_trans_sigma_m: float = field(default=0.02, metadata=doc("Between-factor translation sigma, metres."))
    obs_bearing_sigma_rad: float = field(default=0.05, metadata=doc("Landmark bearing sigma, radians."))
    obs_range_sigma_m: float = field(default=0.10, metadata=doc("Landmark range sigma, metres."))
    huber_k: float = field(default=1.345, metadata=doc("Huber threshold of the robust landmark noise (in sigmas)."))
    max_iterations: int = field(default=50, metadata=doc("Levenberg–Marquardt iterations."))
    min_cosine: float = field(default=0.55, metadata=doc("Reconciliation: minimum feature cosine to merge."))
    overlap_factor: float = field(default=0.5, metadata=doc(
        "Reconciliation: merge when centroids are closer than this × the larger extent..."))
    min_merge_distance_m: float = field(default=0.25, metadata=doc("... or closer than this, metres ..."))
    min_box_iou: float = field(default=0.25, metadata=doc("... or their 3D boxes overlap at least this IoU."))
    max_size_ratio: float = field(default=2.5, metadata=doc("Reconciliation: sizes must agree within this ratio."))
    timeline_gap_s: float = field(default=1.0, metadata=doc(
        "Observations closer in time than this join one interval of an object's observation timeline, seconds."))
