"""Frame selection (paper §3B): view quality, greedy set cover, eq. (2) against brute force."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from daaam_cli.describe import frame_selection as fs
from daaam_cli.describe.frame_selection import FrameSelection, greedy_set_cover, select_frames
from daaam_cli.describe.quality import MIN_AREA_PX, position_score, size_score, view_quality

W, H = 640, 480


# --------------------------------------------------------------------------- quality


@pytest.mark.parametrize("mode", ["product", "sum"])
def test_position_score_is_one_when_centred(mode):
    assert position_score(0.5, 0.5, mode=mode) == pytest.approx(1.0)
    assert view_quality(W / 2, H / 2, 1e9, W, H, position_mode=mode) == pytest.approx(1.0)


def test_position_score_is_zero_on_the_border():
    edges_u = np.array([0.0, 1.0, 0.5, 0.5, 0.0, 1.0])
    edges_v = np.array([0.5, 0.5, 0.0, 1.0, 0.0, 1.0])
    assert np.allclose(position_score(edges_u, edges_v), 0.0)
    # The literal joint entropy of {u, 1−u, v, 1−v} is 0 only in a corner, ln 2 / ln 4 on an edge.
    assert np.allclose(position_score([0.0, 1.0], [0.0, 1.0], mode="sum"), 0.0)
    assert position_score(0.0, 0.5, mode="sum") == pytest.approx(0.5)
    # Centres outside the image count as on the border.
    assert position_score(-0.2, 0.5) == 0.0


def test_position_score_peaks_at_the_centre_and_is_symmetric():
    u = np.linspace(0.0, 1.0, 101)
    for mode in ("product", "sum"):
        row = position_score(u, 0.5, mode=mode)
        assert np.argmax(row) == 50
        assert np.allclose(row, row[::-1])
        assert np.all(np.diff(row[:51]) > 0)
        assert row.min() >= 0.0 and row.max() <= 1.0


def test_size_score_saturates():
    assert size_score(0.0) == 0.0
    assert size_score(10 * MIN_AREA_PX) == pytest.approx(np.tanh(1.0))
    assert size_score(MIN_AREA_PX) == pytest.approx(np.tanh(0.1))
    assert size_score(100 * MIN_AREA_PX) > 0.9999
    areas = np.geomspace(1, 3e4, 50)
    assert np.all(np.diff(size_score(areas)) > 0)
    assert np.all(size_score(areas) < 1.0)
    assert size_score(1e9) == pytest.approx(1.0)


def test_view_quality_weights_and_broadcasts():
    q = view_quality(np.array([[W / 2], [0.0]]), H / 2, np.array([0.0, 1e9]), W, H)
    assert q.shape == (2, 2)
    assert q[0, 0] == pytest.approx(0.5)  # centred, no area
    assert q[0, 1] == pytest.approx(1.0)  # centred, huge
    assert q[1, 0] == pytest.approx(0.0)  # border, no area
    assert q[1, 1] == pytest.approx(0.5)  # border, huge
    assert view_quality(W / 2, H / 2, 0.0, W, H, alpha=1.0) == pytest.approx(1.0)
    with pytest.raises(ValueError):
        view_quality(1, 1, 1, W, H, alpha=1.5)
    with pytest.raises(ValueError):
        view_quality(1, 1, 1, 0, H)
    with pytest.raises(ValueError):
        position_score(0.5, 0.5, mode="max")  # type: ignore[arg-type]


# --------------------------------------------------------------------------- helpers


def brute_force(visible: np.ndarray, quality: np.ndarray, p: int) -> float:
    """Optimum of eq. (2) over all subsets of ``p`` frames (fragments seen nowhere ignored)."""
    active = visible.any(axis=0)
    if not active.any():
        return 0.0
    vis, q = visible[:, active], np.where(visible[:, active], quality[:, active], -np.inf)
    best = -np.inf
    for subset in itertools.combinations(range(vis.shape[0]), p):
        values = q[list(subset)].max(axis=0)
        if np.isfinite(values).all():
            best = max(best, float(values.sum()))
    return best


def expected_target(visible: np.ndarray, quality: np.ndarray, slack: int) -> tuple[int, int]:
    active = visible.any(axis=0)
    k_star = len(greedy_set_cover(visible[:, active], quality[:, active]))
    useful = int(visible[:, active].any(axis=1).sum())
    return k_star, min(k_star + slack, useful)


def check_feasible(result: FrameSelection, visible: np.ndarray, quality: np.ndarray, slack: int) -> None:
    k_star, p = expected_target(visible, quality, slack)
    assert result.k_star == k_star
    assert result.n_target == p
    frames = np.asarray(result.frames)
    assert frames.dtype.kind == "i"
    assert len(frames) == p == len(set(frames.tolist()))
    assert np.all(np.diff(frames) > 0)
    active = visible.any(axis=0)
    assign = np.asarray(result.assignment)
    assert assign.shape == (visible.shape[1],)
    assert np.all(assign[~active] == -1)
    for j in np.flatnonzero(active):
        assert assign[j] in frames, "every fragment goes to exactly one selected frame"
        assert visible[assign[j], j], "... in which it is visible"
    objective = float(sum(quality[assign[j], j] for j in np.flatnonzero(active)))
    assert result.objective == pytest.approx(objective, abs=1e-9)
    assert result.gap >= 0.0
    assert result.bound >= result.objective - 1e-9
    assert set(result.used_frames.tolist()) <= set(frames.tolist())


def random_instance(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Up to 8 frames × 10 fragments: scattered or run-shaped visibility, quantised qualities (ties)."""
    n = int(rng.choice([1, 2, 3, 4, 5, 6, 6, 7, 7, 8, 8, 8]))
    m = int(rng.integers(1, 11))
    kind = rng.integers(3)
    if kind == 0:
        visible = rng.random((n, m)) < rng.uniform(0.2, 0.9)
    else:
        visible = np.zeros((n, m), dtype=bool)
        for j in range(m):
            length = int(rng.integers(1, n + 1)) if rng.random() < 0.3 else int(rng.integers((n + 1) // 2, n + 1))
            start = int(rng.integers(0, n - length + 1))
            visible[start : start + length, j] = True
    hidden = rng.random(m) < 0.1  # visible nowhere
    visible[:, hidden] = False
    once = rng.random(m) < 0.08  # visible in exactly one frame
    for j in np.flatnonzero(once):
        visible[:, j] = False
        visible[rng.integers(n), j] = True
    levels = int(rng.choice([2, 3, 5, 1000]))
    quality = np.round(rng.random((n, m)) * levels) / levels
    quality[~visible] = rng.random(int((~visible).sum()))  # ignored: must not matter
    return visible, quality


# --------------------------------------------------------------------------- eq. (2)


def test_select_frames_equals_brute_force_on_random_instances():
    rng = np.random.default_rng(20260)
    methods: dict[str, int] = {}
    for _ in range(200):
        visible, quality = random_instance(rng)
        slack = int(rng.choice([0, 1, 1, 2]))
        result = select_frames(visible, quality, slack=slack, mip_rel_gap=1e-9)
        check_feasible(result, visible, quality, slack)
        _, p = expected_target(visible, quality, slack)
        assert result.objective == pytest.approx(brute_force(visible, quality, p), abs=1e-7)
        assert result.status in ("optimal", "trivial")
        assert result.gap <= 1e-7
        methods[result.method] = methods.get(result.method, 0) + 1
    # The sample reaches the reductions, the bounds and the branch and bound, not one path only.
    assert {"trivial", "reduction", "bound", "lp", "mip"} <= set(methods), methods


def test_branch_and_bound_path_equals_brute_force():
    """Scattered visibility and random qualities defeat the heuristics: HiGHS has to branch."""
    rng = np.random.default_rng(7)
    seen_mip = 0
    for _ in range(40):
        visible = rng.random((10, 14)) < 0.35
        quality = rng.random((10, 14))
        result = select_frames(visible, quality, slack=1, mip_rel_gap=1e-9)
        check_feasible(result, visible, quality, 1)
        _, p = expected_target(visible, quality, 1)
        assert result.objective == pytest.approx(brute_force(visible, quality, p), abs=1e-7)
        seen_mip += result.method == "mip"
    assert seen_mip > 0


def test_default_gap_is_within_tolerance_of_brute_force():
    rng = np.random.default_rng(3)
    for _ in range(30):
        visible, quality = random_instance(rng)
        result = select_frames(visible, quality)
        _, p = expected_target(visible, quality, 1)
        optimum = brute_force(visible, quality, p)
        assert result.objective >= optimum - 1e-6 * abs(optimum) - 1e-9


def test_paper_appendix_example():
    """Three frames of car, tree, hydrant, person; frame 3 misses some; ε = 0 → frame 2 for all."""
    names = ["car", "tree", "hydrant", "person"]
    # Frame 1: the scene sits at the left edge, small. Frame 2: centred, large. Frame 3: the
    # camera has moved on, hydrant and person are out of view, car and tree at the left edge.
    cx = np.array([[40.0, 90.0, 60.0, 120.0], [260.0, 380.0, 300.0, 340.0], [20.0, 50.0, 0.0, 0.0]])
    cy = np.array([[200.0, 150.0, 300.0, 260.0], [220.0, 200.0, 280.0, 250.0], [210.0, 160.0, 0.0, 0.0]])
    area = np.array([[900.0, 1500.0, 300.0, 700.0], [6000.0, 9000.0, 2500.0, 4000.0], [1200.0, 2000.0, 0.0, 0.0]])
    visible = np.array([[True] * 4, [True] * 4, [True, True, False, False]])
    quality = np.where(visible, view_quality(cx, cy, area, W, H), 0.0)
    assert np.all(quality[1] > quality[0]) and np.all(quality[1, :2] > quality[2, :2])

    result = select_frames(visible, quality, slack=0)
    assert result.k_star == 1
    assert result.frames.tolist() == [1]  # frame 2 of the paper (0-based index 1)
    assert result.assignment.tolist() == [1] * len(names)
    assert result.objective == pytest.approx(quality[1].sum())
    assert result.status == "optimal" and result.gap == 0.0

    two = select_frames(visible, quality, slack=1)  # ε = 1: one more frame, frame 2 still best for all
    assert len(two.frames) == 2 and 1 in two.frames.tolist()
    assert two.assignment.tolist() == [1] * len(names)


def test_fragments_visible_nowhere_are_left_out():
    visible = np.array([[True, False, False], [False, False, True]])
    quality = np.array([[0.5, 0.9, 0.0], [0.0, 0.9, 0.7]])
    result = select_frames(visible, quality, slack=0)
    assert result.assignment.tolist() == [0, -1, 1]
    assert result.frames.tolist() == [0, 1]
    assert result.objective == pytest.approx(1.2)
    assert result.status == "trivial"


def test_nothing_visible_and_empty_windows():
    for shape in [(0, 0), (5, 0), (0, 4), (3, 4)]:
        result = select_frames(np.zeros(shape, dtype=bool), np.zeros(shape))
        assert result.frames.size == 0
        assert result.k_star == 0 and result.n_target == 0
        assert np.all(result.assignment == -1) and result.assignment.shape == (shape[1],)
        assert result.objective == 0.0 and result.status == "trivial"


def test_forced_and_dominated_frames_are_reduced_exactly():
    rng = np.random.default_rng(11)
    visible = np.zeros((8, 9), dtype=bool)
    visible[:, :6] = rng.random((8, 6)) < 0.6
    visible[:, 6] = False
    visible[2, 6] = True  # seen only in frame 2: forces it
    visible[5, 7] = True  # seen only in frame 5: forces it
    visible[:, 8] = True
    quality = rng.random((8, 9))
    visible[7] = visible[6]
    quality[7] = quality[6] - 0.1  # frame 7 is dominated by frame 6
    result = select_frames(visible, quality, slack=2, mip_rel_gap=1e-9)
    check_feasible(result, visible, quality, 2)
    assert {2, 5} <= set(result.frames.tolist())
    assert result.reduction.n_forced_frames >= 2
    assert result.reduction.n_dominated_frames >= 1
    _, p = expected_target(visible, quality, 2)
    assert result.objective == pytest.approx(brute_force(visible, quality, p), abs=1e-9)


def test_input_validation():
    with pytest.raises(ValueError, match="shape"):
        select_frames(np.ones((3, 2), dtype=bool), np.ones((2, 3)))
    with pytest.raises(ValueError, match="2-D"):
        select_frames(np.ones(3, dtype=bool), np.ones(3))
    with pytest.raises(ValueError, match="slack"):
        select_frames(np.ones((2, 2), dtype=bool), np.ones((2, 2)), slack=-1)
    with pytest.raises(ValueError, match="solver"):
        select_frames(np.ones((2, 2), dtype=bool), np.ones((2, 2)), solver="gurobi")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="finite"):
        select_frames(np.ones((2, 2), dtype=bool), np.array([[0.5, np.nan], [0.1, 0.2]]))
    with pytest.raises(ValueError, match="lie in"):
        select_frames(np.ones((2, 2), dtype=bool), np.full((2, 2), 1e7))
    # Non-finite quality where nothing is visible is ignored; 0/1 integers are accepted.
    result = select_frames(np.array([[1, 0], [0, 1]]), np.array([[0.5, np.nan], [np.inf, 0.2]]), slack=0)
    assert result.objective == pytest.approx(0.7)


# --------------------------------------------------------------------------- bounds behind the certificate


def _drifting(n: int, m: int, seed: int, noise: float = 3.0) -> tuple[np.ndarray, np.ndarray]:
    """Objects drifting through the image: one contiguous run each, quality from view_quality."""
    rng = np.random.default_rng(seed)
    visible = np.zeros((n, m), dtype=bool)
    quality = np.zeros((n, m))
    for j in range(m):
        run = int(rng.integers(2, n + 1))
        start = int(rng.integers(0, n - run + 1))
        t = np.linspace(0.0, 1.0, run)
        cx = np.clip(rng.uniform(0, W) + rng.uniform(-W, W) * t + rng.normal(0, noise, run), 0, W)
        cy = np.clip(rng.uniform(50, H - 50) + rng.normal(0, noise, run), 0, H)
        area = rng.uniform(200, 20000) * np.exp(rng.normal(0, 0.05 * noise / 3.0, run))
        visible[start : start + run, j] = True
        quality[start : start + run, j] = view_quality(cx, cy, area, W, H)
    return visible, quality


def test_time_order_programme_bounds_hold_and_are_exact_for_unimodal_runs():
    rng = np.random.default_rng(5)
    for trial in range(60):
        if trial % 2:
            visible, quality = random_instance(rng)
        else:
            visible, quality = _drifting(int(rng.integers(2, 9)), int(rng.integers(1, 9)), trial, noise=3.0)
        active = visible.any(axis=0)
        if not active.any():
            continue
        vis, q = visible[:, active], np.where(visible[:, active], quality[:, active], 0.0)
        _, p = expected_target(visible, quality, 1)
        dp = fs._time_dp(vis, q, p)
        optimum = brute_force(vis, q, p)
        assert dp.upper >= optimum - 1e-9
        for t in range(vis.shape[0]):
            best_with_t = max(
                (
                    float(np.where(vis[list(s)], q[list(s)], -np.inf).max(axis=0).sum())
                    for s in itertools.combinations(range(vis.shape[0]), p)
                    if t in s
                ),
                default=-np.inf,
            )
            if np.isfinite(best_with_t):
                assert dp.upper_with[t] >= best_with_t - 1e-9
    # Noise-free drifting objects have unimodal quality on one run: the programme is exact.
    for seed in range(20):
        visible, quality = _drifting(8, 8, 100 + seed, noise=0.0)
        _, p = expected_target(visible, quality, 1)
        dp = fs._time_dp(visible, quality, p)
        optimum = brute_force(visible, quality, p)
        assert dp.frames is not None
        assert float(quality[dp.frames].max(axis=0, where=visible[dp.frames], initial=-np.inf).sum()) == pytest.approx(
            optimum
        )
        assert dp.upper == pytest.approx(optimum)


def test_lagrangian_bound_holds_for_any_multipliers():
    rng = np.random.default_rng(9)
    for _ in range(40):
        visible, quality = random_instance(rng)
        active = visible.any(axis=0)
        if not active.any():
            continue
        vis, q = visible[:, active], np.where(visible[:, active], quality[:, active], 0.0)
        _, p = expected_target(visible, quality, 1)
        core = fs._reduce(vis, q, p)
        if core.p <= 0 or core.M.shape[1] == 0:
            continue
        optimum = brute_force(vis, q, p)
        for _ in range(5):
            lam = rng.uniform(-0.5, 1.5, core.M.shape[1])
            bound, _ = fs._lagrangian_bound(core, lam)
            assert bound >= optimum - 1e-9


# --------------------------------------------------------------------------- solvers and limits


def test_cvxpy_route_agrees_with_highs_route():
    pytest.importorskip("cvxpy")
    rng = np.random.default_rng(1)
    instances = [_drifting(30, 25, 1), _drifting(20, 15, 2)]
    instances += [(rng.random((12, 15)) < 0.4, rng.random((12, 15))) for _ in range(2)]
    for visible, quality in instances:
        ours = select_frames(visible, quality)
        theirs = select_frames(visible, quality, solver="cvxpy")
        check_feasible(theirs, visible, quality, 1)
        assert theirs.method == "cvxpy" and theirs.status == "optimal"
        assert ours.objective == pytest.approx(theirs.objective, rel=1e-6)
        assert ours.k_star == theirs.k_star


def test_time_limit_returns_a_feasible_incumbent_with_a_certified_gap():
    rng = np.random.default_rng(4)
    visible = np.zeros((90, 150), dtype=bool)
    for j in range(150):
        run = int(rng.integers(5, 41))
        start = int(rng.integers(0, 90 - run + 1))
        visible[start : start + run, j] = True
    quality = rng.random((90, 150))  # no temporal structure: hard for every bound
    result = select_frames(visible, quality, time_limit_s=1e-3)
    check_feasible(result, visible, quality, 1)
    assert result.status == "time_limit"
    assert np.isfinite(result.gap) and result.gap >= 0.0
    assert result.bound >= result.objective


def test_time_limit_of_the_cvxpy_route_still_returns_a_feasible_selection():
    pytest.importorskip("cvxpy")
    rng = np.random.default_rng(6)
    visible = rng.random((40, 60)) < 0.3
    visible[0] = True  # keep it coverable
    quality = rng.random((40, 60))
    result = select_frames(visible, quality, solver="cvxpy", time_limit_s=1e-3)
    check_feasible(result, visible, quality, 1)
    assert result.status in ("time_limit", "optimal")
    assert result.gap >= 0.0


# --------------------------------------------------------------------------- anytime mode


def _noisy(n: int, m: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Runs of 5–40 frames; quality = 0.3 × per-entry noise + a smooth per-fragment profile."""
    rng = np.random.default_rng(seed)
    visible = np.zeros((n, m), dtype=bool)
    quality = np.zeros((n, m))
    t = np.arange(n)
    for j in range(m):
        run = int(min(rng.integers(5, 41), n))
        start = int(rng.integers(0, n - run + 1))
        visible[start : start + run, j] = True
        profile = 0.7 * np.exp(-0.5 * ((t - rng.uniform(start, start + run)) / rng.uniform(3.0, 20.0)) ** 2)
        quality[:, j] = profile + 0.3 * rng.random(n)
    return visible, quality


def test_anytime_bounds_hold_against_brute_force():
    rng = np.random.default_rng(31)
    methods: dict[str, int] = {}
    for _ in range(120):
        visible, quality = random_instance(rng)
        result = select_frames(visible, quality, mode="anytime", time_limit_s=0.05)
        check_feasible(result, visible, quality, 1)
        _, p = expected_target(visible, quality, 1)
        optimum = brute_force(visible, quality, p)
        assert result.bound >= optimum - 1e-7, "the certified bound is an upper bound"
        assert result.objective <= optimum + 1e-7
        if result.status == "optimal":
            assert result.objective == pytest.approx(optimum, abs=1e-6)
        methods[result.method] = methods.get(result.method, 0) + 1
    assert "lagrangian" in methods, methods


def test_lagrangian_dual_reaches_the_lp_value():
    from daaam_cli.describe.frame_selection.dual import LagrangianDual
    from daaam_cli.describe.frame_selection.solver_highs import _FacilityModel

    for seed in range(3):
        visible, quality = _noisy(40, 60, 70 + seed)
        q = np.where(visible, quality, 0.0)
        core = fs._reduce(visible, q, len(greedy_set_cover(visible, q)) + 1)
        x_lp, lam_lp = _FacilityModel(core).solve_lp(1, 30.0)
        lp_value, _ = fs._lagrangian_bound(core, lam_lp)  # at the LP duals: the LP optimum
        optimum = select_frames(visible, quality).objective
        dual = LagrangianDual(core)
        first = dual.run(max_iterations=5)
        assert dual.iterations == 5
        dual.run()  # goes on from there, to the end of its continuation
        assert dual.finished and dual.bound <= first
        assert dual.bound >= lp_value - 1e-6 * abs(lp_value), "no Lagrangian bound beats the LP"
        assert dual.bound <= lp_value + 2e-3 * abs(lp_value), (dual.bound, lp_value)
        assert dual.bound >= optimum - 1e-9
        exact, _ = fs._lagrangian_bound(core, dual.lam)
        assert exact == pytest.approx(dual.bound, rel=1e-9), "the bound is the exact dual at the returned λ"


def test_anytime_selection_is_the_same_whatever_the_budget():
    visible, quality = _noisy(70, 120, 2)
    short = select_frames(visible, quality, mode="anytime", time_limit_s=0.02)
    long = select_frames(visible, quality, mode="anytime", time_limit_s=0.2)
    check_feasible(short, visible, quality, 1)
    assert np.array_equal(short.frames, long.frames) and np.array_equal(short.assignment, long.assignment)
    assert long.gap <= short.gap + 1e-12 or long.status == "optimal"
    assert long.method == "lagrangian" and long.dual_iterations > 0
    exact = select_frames(visible, quality, mode="exact")
    assert long.bound >= exact.objective - 1e-9
    assert long.objective >= (1 - 1e-3) * exact.objective
    assert long.gap <= 0.02  # about as good as the LP bound (0.08 % here)


def test_selection_config_maps_modes_to_limits():
    from daaam_cli.configuration import load_config
    from daaam_cli.describe.config import SelectionConfig
    from daaam_cli.errors import ConfigError

    assert SelectionConfig().mode == "anytime" and SelectionConfig().limit_s == 0.05
    assert SelectionConfig(mode="exact").limit_s is None
    assert SelectionConfig(mode="exact", exact_time_limit_s=3.0).limit_s == 3.0
    with pytest.raises(ConfigError, match="time_limit_s must be > 0"):
        load_config(overrides=["describe.selection.time_limit_s=0"])
    with pytest.raises(ValueError, match="mode"):
        select_frames(np.ones((2, 2), dtype=bool), np.ones((2, 2)), mode="fast")  # type: ignore[arg-type]


def test_highs_banner_stays_out_of_stdout():
    import subprocess
    import sys

    code = (
        "import numpy as np\n"
        "from daaam_cli.describe.frame_selection import select_frames\n"
        "rng = np.random.default_rng(0)\n"
        "r = select_frames(rng.random((12, 15)) < 0.4, rng.random((12, 15)), mip_rel_gap=0)\n"
        "print('method', r.method)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert "HiGHS" not in out
    assert out.startswith("method ")
