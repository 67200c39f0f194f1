"""Factor-graph optimisation of agent poses and node (object / place) positions (paper §3E).

Variables: one ``Pose3`` per agent keyframe (``T_world_cam``) and one ``Point3`` per
landmark (object or place). Factors:

* a prior on every pose from the input poses (the odometry / SLAM estimate),
* a between-factor on consecutive poses (the input relative motion),
* for every landmark observation, a bearing-range factor from the observing pose to the
  landmark (the observation's 3D centroid expressed in that camera frame), with a robust
  (Huber) noise model so a bad observation cannot drag an object across the room.

Solved in batch with Levenberg–Marquardt; :class:`IncrementalOptimizer` wraps the same
factors in iSAM2 for the realtime runner.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from daaam_cli.core.config_fields import doc


@dataclass
class FactorGraphConfig:
    """Noise models (standard deviations) of the factors, and the solver's iteration limit."""

    prior_rot_sigma_rad: float = field(default=0.05, metadata=doc("Pose prior rotation sigma, radians."))
    prior_trans_sigma_m: float = field(default=0.10, metadata=doc("Pose prior translation sigma, metres."))
    odom_rot_sigma_rad: float = field(default=0.01, metadata=doc("Between-factor rotation sigma, radians."))
    odom_trans_sigma_m: float = field(default=0.02, metadata=doc("Between-factor translation sigma, metres."))
    obs_bearing_sigma_rad: float = field(default=0.05, metadata=doc("Landmark bearing sigma, radians."))
    obs_range_sigma_m: float = field(default=0.10, metadata=doc("Landmark range sigma, metres."))
    huber_k: float = field(default=1.345, metadata=doc("Huber threshold of the robust landmark noise (in sigmas)."))
    max_iterations: int = field(default=50, metadata=doc("Levenberg–Marquardt iterations."))


@dataclass
class Observation:
    """Landmark ``landmark`` seen from pose ``pose`` at ``p_cam_xyz`` (camera frame, metres)."""

    pose: int
    landmark: int
    p_cam_xyz: np.ndarray


@dataclass
class OptimizationResult:
    T_world_cam: np.ndarray  # (N, 4, 4)
    landmarks_xyz: np.ndarray  # (M, 3)
    initial_error: float
    final_error: float
    iterations: int
    num_factors: int
    landmark_observed: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))  # (M,)


def _noise(cfg: FactorGraphConfig):  # type: ignore[no-untyped-def]
    import gtsam

    prior = gtsam.noiseModel.Diagonal.Sigmas(np.array([cfg.prior_rot_sigma_rad] * 3 + [cfg.prior_trans_sigma_m] * 3))
    odom = gtsam.noiseModel.Diagonal.Sigmas(np.array([cfg.odom_rot_sigma_rad] * 3 + [cfg.odom_trans_sigma_m] * 3))
    obs_base = gtsam.noiseModel.Diagonal.Sigmas(np.array([cfg.obs_bearing_sigma_rad] * 2 + [cfg.obs_range_sigma_m]))
    obs = gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Huber.Create(cfg.huber_k), obs_base)
    return prior, odom, obs


def build_graph(
    T_world_cam: np.ndarray,
    landmarks_xyz: np.ndarray,
    observations: list[Observation],
    cfg: FactorGraphConfig,
):  # type: ignore[no-untyped-def]
    """(graph, initial values) for the poses, landmarks and observations."""
    import gtsam
    from gtsam.symbol_shorthand import L, X

    prior, odom, obs_noise = _noise(cfg)
    graph = gtsam.NonlinearFactorGraph()
    values = gtsam.Values()
    poses = [gtsam.Pose3(np.asarray(T, dtype=np.float64)) for T in T_world_cam]
    for i, pose in enumerate(poses):
        values.insert(X(i), pose)
        graph.add(gtsam.PriorFactorPose3(X(i), pose, prior))
        if i > 0:
            graph.add(gtsam.BetweenFactorPose3(X(i - 1), X(i), poses[i - 1].between(pose), odom))
    for j, p in enumerate(np.asarray(landmarks_xyz, dtype=np.float64).reshape(-1, 3)):
        values.insert(L(j), gtsam.Point3(*p))
    for o in observations:
        p = np.asarray(o.p_cam_xyz, dtype=np.float64)
        rng = float(np.linalg.norm(p))
        if rng < 1e-6:
            continue
        graph.add(gtsam.BearingRangeFactor3D(X(o.pose), L(o.landmark), gtsam.Unit3(p / rng), rng, obs_noise))
    return graph, values


def optimize(
    T_world_cam: np.ndarray,
    landmarks_xyz: np.ndarray,
    observations: list[Observation],
    cfg: FactorGraphConfig | None = None,
) -> OptimizationResult:
    """Batch Levenberg–Marquardt over poses and landmarks.

    ``T_world_cam``: (N, 4, 4) initial (input) poses; ``landmarks_xyz``: (M, 3) initial
    landmark positions (e.g. mean of observation centroids). Landmarks without any
    observation keep their initial position.
    """
    import gtsam
    from gtsam.symbol_shorthand import L, X

    cfg = cfg or FactorGraphConfig()
    T_world_cam = np.asarray(T_world_cam, dtype=np.float64).reshape(-1, 4, 4)
    landmarks_xyz = np.asarray(landmarks_xyz, dtype=np.float64).reshape(-1, 3)
    observed = np.zeros(len(landmarks_xyz), bool)
    for o in observations:
        observed[o.landmark] = True
    graph, values = build_graph(T_world_cam, landmarks_xyz, observations, cfg)
    # Unobserved landmarks would make the system singular: anchor them with a weak prior.
    weak = gtsam.noiseModel.Isotropic.Sigma(3, 10.0)
    for j in np.flatnonzero(~observed):
        graph.add(gtsam.PriorFactorPoint3(L(int(j)), gtsam.Point3(*landmarks_xyz[j]), weak))
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(cfg.max_iterations)
    optimizer = gtsam.LevenbergMarquardtOptimizer(graph, values, params)
    initial_error = graph.error(values)
    result = optimizer.optimize()
    poses = np.stack([result.atPose3(X(i)).matrix() for i in range(len(T_world_cam))]) if len(T_world_cam) else \
        np.zeros((0, 4, 4))
    points = np.stack([np.asarray(result.atPoint3(L(j))) for j in range(len(landmarks_xyz))]) if len(landmarks_xyz) \
        else np.zeros((0, 3))
    return OptimizationResult(poses, points, float(initial_error), float(graph.error(result)),
                              int(optimizer.iterations()), int(graph.size()), observed)


class IncrementalOptimizer:
    """The same factors in iSAM2, added pose by pose (for the realtime runner)."""

    def __init__(self, cfg: FactorGraphConfig | None = None):
        import gtsam

        self.cfg = cfg or FactorGraphConfig()
        self._prior, self._odom, self._obs = _noise(self.cfg)
        self.isam = gtsam.ISAM2(gtsam.ISAM2Params())
        self._last_pose: object | None = None
        self.num_poses = 0
        self._landmarks: set[int] = set()

    def add_pose(self, T_world_cam: np.ndarray, observations: list[tuple[int, np.ndarray, np.ndarray]] = ()) -> None:
        """Add the next pose and its observations ``(landmark id, p_cam_xyz, initial world xyz)``."""
        import gtsam
        from gtsam.symbol_shorthand import L, X

        graph = gtsam.NonlinearFactorGraph()
        values = gtsam.Values()
        i = self.num_poses
        pose = gtsam.Pose3(np.asarray(T_world_cam, dtype=np.float64))
        values.insert(X(i), pose)
        graph.add(gtsam.PriorFactorPose3(X(i), pose, self._prior))
        if self._last_pose is not None:
            graph.add(gtsam.BetweenFactorPose3(X(i - 1), X(i), self._last_pose.between(pose), self._odom))  # type: ignore[attr-defined]
        for landmark, p_cam, p_world in observations:
            p = np.asarray(p_cam, dtype=np.float64)
            rng = float(np.linalg.norm(p))
            if rng < 1e-6:
                continue
            if landmark not in self._landmarks:
                values.insert(L(landmark), gtsam.Point3(*np.asarray(p_world, dtype=np.float64)))
                self._landmarks.add(landmark)
            graph.add(gtsam.BearingRangeFactor3D(X(i), L(landmark), gtsam.Unit3(p / rng), rng, self._obs))
        self.isam.update(graph, values)
        self._last_pose = pose
        self.num_poses += 1

    def landmark(self, landmark: int) -> np.ndarray:
        from gtsam.symbol_shorthand import L

        return np.asarray(self.isam.calculateEstimate().atPoint3(L(landmark)))

    def pose(self, i: int) -> np.ndarray:
        from gtsam.symbol_shorthand import X

        return self.isam.calculateEstimate().atPose3(X(i)).matrix()
