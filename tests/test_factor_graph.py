"""Factor-graph optimisation: invariants on synthetic trajectories with known truth."""

from __future__ import annotations

import numpy as np

from daaam_cli.core.geometry import invert_T, make_T
from daaam_cli.optimize.factor_graph import IncrementalOptimizer, Observation, optimize


def _trajectory(n: int) -> np.ndarray:
    Ts = []
    for i in range(n):
        yaw = 0.05 * i
        R = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
        Ts.append(make_T(R, np.array([0.1 * i, 0.02 * i, 1.0])))
    return np.stack(Ts)


def _observe(Ts, landmarks, rng, noise=0.0):
    obs = []
    for i, T in enumerate(Ts):
        T_cam_world = invert_T(T)
        for j, p in enumerate(landmarks):
            p_cam = T_cam_world[:3, :3] @ p + T_cam_world[:3, 3]
            obs.append(Observation(i, j, p_cam + rng.normal(0, noise, 3)))
    return obs


def test_exact_measurements_are_a_fixed_point():
    rng = np.random.default_rng(0)
    Ts = _trajectory(20)
    landmarks = rng.uniform(-2, 4, (5, 3))
    res = optimize(Ts, landmarks, _observe(Ts, landmarks, rng))
    assert res.final_error < 1e-9
    np.testing.assert_allclose(res.landmarks_xyz, landmarks, atol=1e-6)
    np.testing.assert_allclose(res.T_world_cam, Ts, atol=1e-6)


def test_noisy_initial_landmarks_converge_and_outlier_is_robust():
    rng = np.random.default_rng(1)
    Ts = _trajectory(30)
    landmarks = rng.uniform(-2, 4, (6, 3))
    obs = _observe(Ts, landmarks, rng, noise=0.01)
    obs[3].p_cam_xyz = obs[3].p_cam_xyz + np.array([3.0, 0, 0])  # a gross outlier
    init = landmarks + rng.normal(0, 0.5, landmarks.shape)
    res = optimize(Ts, init, obs)
    assert res.final_error < res.initial_error
    assert np.max(np.linalg.norm(res.landmarks_xyz - landmarks, axis=1)) < 0.05


def test_unobserved_landmark_keeps_its_position():
    Ts = _trajectory(5)
    res = optimize(Ts, np.array([[1.0, 2.0, 3.0]]), [])
    np.testing.assert_allclose(res.landmarks_xyz[0], [1, 2, 3], atol=1e-9)
    assert not res.landmark_observed[0]


def test_isam2_matches_batch():
    rng = np.random.default_rng(2)
    Ts = _trajectory(15)
    landmarks = rng.uniform(-2, 4, (3, 3))
    obs = _observe(Ts, landmarks, rng, noise=0.005)
    inc = IncrementalOptimizer()
    for i, T in enumerate(Ts):
        inc.add_pose(T, [(o.landmark, o.p_cam_xyz, landmarks[o.landmark] + 0.1) for o in obs if o.pose == i])
    batch = optimize(Ts, landmarks + 0.1, obs)
    for j in range(3):
        np.testing.assert_allclose(inc.landmark(j), batch.landmarks_xyz[j], atol=5e-3)
