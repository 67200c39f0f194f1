"""The keyframe pose graph (gtsam): tracking links consecutive keyframes, loop closures link
revisits through a robust (Cauchy) kernel so a wrong loop cannot bend the trajectory; after
Levenberg-Marquardt every frame follows the correction of the keyframes around it.
"""

from __future__ import annotations

import numpy as np

from daaam_cli.ingest.poses.loops import LoopClosure

# Standard deviations (rotation in rad, translation in m): tracking between neighbouring keyframes
# grows with the motion between them (a floor plus 2 % of the step), and a weak link bridges a
# stretch where tracking was lost (the motion there is unknown).
_ODOM_FLOOR = 0.005
_ODOM_PER_STEP = 0.02
_LOST_SIGMAS = (1.0, 1.0, 1.0, 2.0, 2.0, 2.0)
_LOOP_SIGMAS = (0.02, 0.02, 0.02, 0.02, 0.02, 0.02)


def optimise(T_odom: list[np.ndarray], lost_before: list[bool], loops: list[LoopClosure]) -> list[np.ndarray]:
    """Corrected keyframe poses; ``lost_before[k]``: tracking was lost between keyframes k-1 and k."""
    import gtsam

    if not loops or len(T_odom) < 2:
        return [T.copy() for T in T_odom]
    graph = gtsam.NonlinearFactorGraph()
    values = gtsam.Values()
    prior = gtsam.noiseModel.Constrained.All(6)
    lost = gtsam.noiseModel.Diagonal.Sigmas(np.array(_LOST_SIGMAS))
    loop = gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Cauchy.Create(1.0),
                                          gtsam.noiseModel.Diagonal.Sigmas(np.array(_LOOP_SIGMAS)))
    poses = [gtsam.Pose3(T) for T in T_odom]
    graph.add(gtsam.PriorFactorPose3(0, poses[0], prior))
    for k, pose in enumerate(poses):
        values.insert(k, pose)
        if k:
            step = poses[k - 1].between(pose)
            graph.add(gtsam.BetweenFactorPose3(k - 1, k, step, lost if lost_before[k] else _odometry_noise(step)))
    for lc in loops:
        graph.add(gtsam.BetweenFactorPose3(lc.a, lc.b, gtsam.Pose3(lc.T_a_b), loop))
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(100)
    result = gtsam.LevenbergMarquardtOptimizer(graph, values, params).optimize()
    return [result.atPose3(k).matrix() for k in range(len(poses))]


def _odometry_noise(step: object) -> object:
    import gtsam

    angle = float(np.linalg.norm(gtsam.Rot3.Logmap(step.rotation())))  # type: ignore[attr-defined]
    dist = float(np.linalg.norm(step.translation()))  # type: ignore[attr-defined]
    r, t = _ODOM_FLOOR + _ODOM_PER_STEP * angle, _ODOM_FLOOR + _ODOM_PER_STEP * dist
    return gtsam.noiseModel.Diagonal.Sigmas(np.array([r, r, r, t, t, t]))


def propagate(frame_T_odom: dict[int, np.ndarray], kf_frames: list[int], kf_T_odom: list[np.ndarray],
              kf_T_opt: list[np.ndarray]) -> dict[int, np.ndarray]:
    """Every tracked frame moved with the keyframes around it: the correction (optimised ∘ tracked⁻¹)
    of the keyframe before and after, interpolated on SE(3) by frame index."""
    import gtsam

    corr = [gtsam.Pose3(Topt @ np.linalg.inv(Tod)) for Tod, Topt in zip(kf_T_odom, kf_T_opt, strict=True)]
    kf = np.asarray(kf_frames)
    out: dict[int, np.ndarray] = {}
    for f, T in frame_T_odom.items():
        j = int(np.searchsorted(kf, f, side="right")) - 1
        if j < 0:
            c = corr[0]
        elif j >= len(kf) - 1 or kf[j] == f:
            c = corr[max(j, 0)]
        else:
            c = corr[j].slerp((f - kf[j]) / (kf[j + 1] - kf[j]), corr[j + 1])
        out[f] = c.matrix() @ T
    return out
