"""Configuration of pose estimation (``ingest.estimate``): RGB-D tracking, keyframes, loop closure."""

from __future__ import annotations

from dataclasses import dataclass, field

from daaam_cli.core.config_fields import doc


@dataclass
class PoseEstimateConfig:
    """How camera poses are estimated when a recording has none (``ingest.poses``)."""

    threads: int = field(default=1, metadata=doc(
        "OpenMP threads for tracking and integration (open3d's kernels); 0: the machine's cores, at most 4 (one with runtime.workers 1). "
        "One by default: OpenMP threads spin while they wait, so on a loaded machine (the realtime mode's "
        "mapper and describer run beside ingest) more threads are slower, not faster."))
    resolution_scale: float = field(default=0.5, metadata=doc(
        "Image scale the tracker works at (0.5: 320×240 from 640×480)."))
    voxel_size_m: float = field(default=0.02, metadata=doc(
        "Voxel size of the local TSDF model that frames are tracked against, metres."))
    depth_max_m: float = field(default=4.0, metadata=doc("Depth beyond this is ignored by the tracker, metres."))
    depth_diff_m: float = field(default=0.07, metadata=doc(
        "Largest point-to-model distance counted as a correspondence when tracking, metres."))
    model_update_every: int = field(default=2, metadata=doc(
        "Integrate a tracked frame into the model and re-render it every n-th frame (the render costs most)."))
    min_fitness: float = field(default=0.25, metadata=doc(
        "A frame whose share of pixels matching the model is below this has lost tracking (flagged)."))
    max_step_m: float = field(default=0.25, metadata=doc(
        "A frame-to-frame motion larger than this is a tracking failure (flagged), metres."))
    max_lost_frames: int = field(default=30, metadata=doc(
        "After this many failed frames in a row the local model restarts from the last good pose."))
    model_blocks: int = field(default=3000, metadata=doc(
        "Capacity of the local model in 16³-voxel blocks (80 kB each; the 7-Scenes kitchen needs 740 at 2 cm); "
        "when it is nearly full the model restarts at the "
        "current pose, so memory stays bounded on long recordings."))
    keyframe_translation_m: float = field(default=0.15, metadata=doc("New keyframe after this much motion, metres."))
    keyframe_rotation_deg: float = field(default=15.0, metadata=doc("… or this much rotation, degrees."))
    keyframe_max_frames: int = field(default=30, metadata=doc("… or this many frames."))
    loop_closure: bool = field(default=True, metadata=doc(
        "Close loops between keyframes (place candidates + ICP check) and solve a pose graph (gtsam)."))
    loop_min_gap_frames: int = field(default=150, metadata=doc(
        "Keyframes closer in time than this are never loop candidates (tracking links them already)."))
    loop_radius_m: float = field(default=1.0, metadata=doc(
        "Candidate keyframes lie within this distance of the current estimate, metres."))
    loop_max_angle_deg: float = field(default=45.0, metadata=doc("… and look within this angle of it, degrees."))
    loop_candidates: int = field(default=3, metadata=doc(
        "Geometric checks per keyframe: the most similar candidates by appearance."))
    loop_min_fitness: float = field(default=0.4, metadata=doc(
        "ICP overlap a loop needs to be accepted (share of points within the inlier distance)."))
    loop_max_rmse_m: float = field(default=0.02, metadata=doc("… and its largest inlier RMSE, metres."))
    loop_agreement_m: float = field(default=0.05, metadata=doc(
        "The dense RGB-D check may move the ICP result by at most this, metres."))
    loop_max_correction_m: float = field(default=0.5, metadata=doc(
        "A loop that would move a keyframe further than this from its tracked pose is rejected, metres."))
    min_valid_depth: float = field(default=0.1, metadata=doc(
        "A frame with a smaller share of valid depth pixels has no usable depth."))
    up_from_floor: bool = field(default=True, metadata=doc(
        "Level the world: z up from the floor plane (RANSAC over keyframe points), or from an IMU's gravity "
        "when the recording has one."))
