"""Configuration of the describe stage."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from daaam_cli.core.classes import ClassVoteParams
from daaam_cli.core.config_fields import doc
from daaam_cli.models.config import DescriberConfig, DetectorConfig, EmbedderConfig


@dataclass
class SelectionConfig:
    """How one window's prompt frames are chosen (eq. (2))."""

    mode: Literal["anytime", "exact"] = field(default="anytime", metadata=doc(
        "'anytime': return within time_limit_s with the heuristic selection (the same on any machine) and the "
        "gap a Lagrangian bound certifies for it; 'exact': prove the optimum, however long it takes."))
    time_limit_s: float = field(default=0.05, metadata=doc(
        "Budget of one window's selection in the anytime mode, seconds (50 ms: what a 10 Hz realtime mode "
        "affords)."))
    exact_time_limit_s: float = field(default=0.0, metadata=doc(
        "Time limit of the exact mode, seconds; 0 = none (run to the proof)."))
    solver: Literal["highs", "cvxpy"] = field(default="highs", metadata=doc(
        "Frame-selection solver: 'highs' (reductions, bounds, highspy) or 'cvxpy' (the authors' plain model)."))

    def __post_init__(self) -> None:
        if not self.time_limit_s > 0:
            raise ValueError(f"describe.selection.time_limit_s must be > 0, got {self.time_limit_s!r}")
        if not self.exact_time_limit_s >= 0:
            raise ValueError(f"describe.selection.exact_time_limit_s must be >= 0, got {self.exact_time_limit_s!r}")

    @property
    def limit_s(self) -> float | None:
        """The time limit handed to ``select_frames`` (None: none)."""
        if self.mode == "anytime":
            return self.time_limit_s
        return self.exact_time_limit_s if self.exact_time_limit_s > 0 else None


@dataclass
class DescribeConfig:
    """Windowed frame selection, batched localized captioning, embeddings, place descriptions."""

    window_frames: int = field(default=90, metadata=doc(
        "Frames per selection window (the authors' query_interval_frames)."))
    slack: int = field(default=1, metadata=doc("ε of eq. (2): frames selected beyond the greedy cover K*."))
    selection: SelectionConfig = field(default_factory=SelectionConfig, metadata=doc(
        "Frame selection per window: anytime (a time budget, certified gap) or exact."))
    alpha: float = field(default=0.5, metadata=doc("Weight of the position score in the view quality."))
    min_area_px: float = field(default=300.0, metadata=doc("A_min of the size score tanh(area / (10 A_min))."))
    min_obs_in_window: int = field(default=1, metadata=doc(
        "A fragment takes part in a window's selection when it has at least this many observations in it."))
    describer: DescriberConfig = field(default_factory=DescriberConfig, metadata=doc("The localized captioner."))
    embedder: EmbedderConfig = field(default_factory=EmbedderConfig, metadata=doc("Text and image embedders."))
    detector: DetectorConfig = field(default_factory=DetectorConfig, metadata=doc(
        "Object detector run on every selected frame; fragments get class votes from the boxes they overlap. "
        "Without its weights the stage warns once and goes on without classes."))
    classes: ClassVoteParams = field(default_factory=ClassVoteParams, metadata=doc(
        "How masks vote for detection classes and when votes name a class."))
    place_views: int = field(default=3, metadata=doc(
        "Views described per place; its description is the majority vote over them."))
    place_patch_radius_m: float = field(default=0.5, metadata=doc(
        "Radius of the floor patch around a place's floor point that is described, metres."))
    place_max_depth_m: float = field(default=4.0, metadata=doc(
        "Only views where the place's floor point is nearer than this are used, metres."))
