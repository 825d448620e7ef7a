"""windup.solve(method="prioritized"): level 1 against scipy's bounded least squares, level 2
against an SLSQP solve with level 1 held, the direction-preserving scale, and bad levels."""

import numpy as np
import pytest
from scipy.optimize import lsq_linear, minimize

import windup


def problem(seed, m=6, n=6):
    rng = np.random.default_rng(seed)
    J = rng.normal(size=(m, n))
    Q = rng.uniform(0.5, 10.0, size=m)
    R = rng.uniform(0.01, 1.0, size=n)
    lower = -rng.uniform(0.2, 1.0, size=n)
    upper = rng.uniform(0.2, 1.0, size=n)
    return J, Q, R, rng.normal(size=m) * 3.0, np.zeros(n), lower, upper


@pytest.mark.parametrize("seed", range(20))
def test_level_one_is_the_bounded_least_squares_optimum(seed):
    J, Q, R, v, up, lower, upper = problem(seed)
    top, rest = [0, 1, 2], [3, 4, 5]
    a = windup.solve(J, Q, R, target=v, preferred=up, lower=lower, upper=upper, method="prioritized", levels=[top, rest])
    assert np.all(a.command >= lower) and np.all(a.command <= upper)
    sq = np.sqrt(Q[top])
    ref = lsq_linear(sq[:, None] * J[top], sq * v[top], bounds=(lower, upper), method="bvls", tol=1e-14, lsmr_tol=None)
    best = 0.5 * float(np.sum((sq * (J[top] @ ref.x - v[top])) ** 2))
    assert a.levels[0]["cost"] <= best + 1e-9 * (1.0 + best)
    assert a.levels[0]["cost"] >= best - 1e-9 * (1.0 + best)
    assert a.levels[0]["rows"] == top and a.levels[1]["rows"] == rest

    # Level 2 among the level-1 optima: SLSQP with level 1's outputs held (a loose reference).
    t = J[top] @ a.command
    sq2 = np.sqrt(Q[rest])
    res = minimize(
        lambda u: 0.5 * np.sum((sq2 * (J[rest] @ u - v[rest])) ** 2),
        a.command,
        jac=lambda u: J[rest].T @ (sq2**2 * (J[rest] @ u - v[rest])),
        bounds=list(zip(lower, upper)),
        constraints=[{"type": "eq", "fun": lambda u: J[top] @ u - t, "jac": lambda u: J[top]}],
        method="SLSQP",
        options={"ftol": 1e-14, "maxiter": 500},
    )
    assert a.levels[1]["cost"] <= res.fun + 1e-6 * (1.0 + res.fun)


def test_direction_preserving_level_reports_alpha():
    J = np.eye(2)
    a = windup.solve(
        J, [1.0, 1.0], [1e-3, 1e-3], target=[4.0, 2.0], preferred=[0.0, 0.0], lower=[-1.0, -1.0], upper=[1.0, 1.0],
        method="prioritized", levels=[[0, 1]], scale=[True],
    )
    np.testing.assert_allclose(a.command, [1.0, 0.5], atol=1e-12)
    assert abs(a.levels[0]["alpha"] - 0.25) < 1e-12
    assert a.first_limited == 0


def test_quad_motor_failure_keeps_roll_and_pitch():
    # PX4 rows (roll, pitch, yaw, x, y, z) of a quad X, rotor 1 dead: [roll, pitch] > [thrust] > [yaw].
    l, k = 0.25 / np.sqrt(2.0), 0.016
    J = np.array([[-l, l, l, -l], [l, -l, l, -l], [k, k, -k, -k], [0] * 4, [0] * 4, [-1.0] * 4])
    alloc = windup.Allocator(
        [1000, 1000, 100, 0, 0, 100], [1e-3] * 4, "prioritized", levels=[[0, 1], [5], [2, 3, 4]]
    )
    a = alloc.allocate(J, target=[0.0, 0.0, 0.0, 0, 0, -17.2], preferred=[4.3] * 4, lower=[0.0] * 4, upper=[0.0, 8, 8, 8])
    assert abs(a.unmet[0]) <= 1e-9 and abs(a.unmet[1]) <= 1e-9
    np.testing.assert_allclose(a.command, [0.0, 0.0, 8.0, 8.0], atol=1e-12)
    assert a.first_limited == 1 and a.levels[2]["limited"]


def test_repeated_tick_reports_its_path():
    # A fixed J and demand, as a multirotor's allocator sees them tick after tick: the first
    # (cold) tick's guess of the working set is already the optimum's, so it and every later
    # tick solve a kept working set in one pass, always with the same answer.
    l, k = 0.25 / np.sqrt(2.0), 0.016
    J = np.array([[-l, l, l, -l], [l, -l, l, -l], [k, k, -k, -k], [0] * 4, [0] * 4, [-1.0] * 4])
    alloc = windup.Allocator(
        [1000, 1000, 100, 0, 0, 100], [1e-3] * 4, "prioritized", levels=[[0, 1], [5], [2, 3, 4]]
    )
    kw = dict(target=[0.1, -0.05, 0.0, 0, 0, -17.2], preferred=[4.3] * 4, lower=[0.0] * 4, upper=[0.0, 8, 8, 8])
    ticks = [alloc.allocate(J, **kw) for _ in range(20)]
    paths = [a.path for a in ticks]
    assert paths == ["kept"] * 20
    for a in ticks[1:]:
        np.testing.assert_allclose(a.command, ticks[0].command, atol=1e-12)


def trajectory(seed):
    """24 ticks of a prioritised problem as a user drives it: J drifting as J_0·(I + ε·t·D), or
    fixed with the demand moving, or jumping mid-run; the top level's singular values spread by
    up to 1e-6; some levels direction-preserving; failed actuators (lower = upper)."""
    rng = np.random.default_rng(seed)
    m, n = int(rng.integers(4, 9)), int(rng.integers(3, 13))
    rows = rng.permutation(m)
    cuts = sorted(rng.choice(np.arange(1, m), size=min(2, m - 1), replace=False))
    levels = [list(map(int, part)) for part in np.split(rows, cuts) if len(part)]
    scale = [bool(rng.random() < 0.4) for _ in levels]
    # The top level's singular values spread from 1 to `spread`.
    J0 = rng.normal(size=(m, n))
    spread = [1.0, 1e-2, 1e-4, 1e-6][int(rng.integers(0, 4))]
    U, _, Vt = np.linalg.svd(J0[levels[0]], full_matrices=False)
    J0[levels[0]] = (U * np.geomspace(1.0, spread, len(Vt))) @ Vt
    D = rng.normal(size=(n, n))
    eps = 10.0 ** rng.uniform(-4, -2)
    motion = int(rng.integers(0, 3))
    Q = rng.uniform(0.5, 10.0, size=m)
    R = rng.uniform(1e-3, 1e-1, size=n)
    lower, upper = -rng.uniform(0.2, 1.0, size=n), rng.uniform(0.2, 1.0, size=n)
    failed = rng.random(n) < 0.15
    lower[failed] = upper[failed] = rng.uniform(-0.1, 0.1, size=failed.sum())
    v0, dv = rng.normal(size=m) * 2.0, rng.normal(size=m) * 0.05
    ticks = []
    for t in range(24):
        if motion == 0:
            J = J0 @ (np.eye(n) + eps * t * D)
        elif motion == 1:
            J = J0
        else:
            J = J0 if t < 12 else J0 @ (np.eye(n) + 0.3 * D)
        ticks.append((J, v0 + (t * dv if motion != 0 else 0.0)))
    return ticks, levels, scale, Q, R, lower, upper, spread


def test_a_warm_tick_answers_what_a_fresh_solve_of_it_answers():
    # Issue 37's reproduction: 300 trajectories, tick after tick through one Allocator, each
    # tick compared with a fresh windup.solve of the same problem. A tick whose rank decisions
    # sat within 10x of the rank tolerance (rank_margin < 10: round-off decides it) is
    # counted, not compared.
    near = 0
    for seed in range(300):
        ticks, levels, scale, Q, R, lower, upper, spread = trajectory(seed)
        n = len(R)
        alloc = windup.Allocator(Q, R, "prioritized", levels=levels, scale=scale)
        kw = dict(preferred=np.zeros(n), lower=lower, upper=upper)
        for t, (J, v) in enumerate(ticks):
            warm = alloc.allocate(J, target=v, **kw)
            cold = windup.solve(J, Q, R, target=v, method="prioritized", levels=levels, scale=scale, **kw)
            if min(warm.rank_margin, cold.rank_margin) < 10:
                near += 1
                continue
            gap = np.max(np.abs(warm.command - cold.command))
            # Least squares with a residual loses spread⁻² of its digits.
            tolerance = max(1e-9, 10 * np.finfo(float).eps / spread**2)
            assert gap <= tolerance, (seed, t, gap, warm.path, warm.rank_margin)
    # Measured over 2000 trajectories: 22% of the ticks of a 1e-6 spread, 0.2% of a 1e-4 one.
    assert near < 0.1 * 300 * 24, near


def test_bad_levels_raise():
    J, Q, R, v, up, lower, upper = problem(0)
    kw = dict(target=v, preferred=up, lower=lower, upper=upper)
    with pytest.raises(ValueError, match="levels 0 and 1"):
        windup.solve(J, Q, R, method="prioritized", levels=[[0, 1, 2], [2, 3, 4, 5]], **kw)
    with pytest.raises(ValueError, match="no priority level"):
        windup.solve(J, Q, R, method="prioritized", levels=[[0, 1, 2]], **kw)
    with pytest.raises(ValueError, match="prioritized"):
        windup.solve(J, Q, R, method="active-set", levels=[[0, 1, 2, 3, 4, 5]], **kw)
    with pytest.raises(ValueError, match="scale"):
        windup.solve(J, Q, R, method="prioritized", levels=[[0, 1, 2, 3, 4, 5]], scale=[True, False], **kw)
    assert windup.solve(J, Q, R, method="active-set", **kw).levels is None
