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
    # tick runs the active set, the second factors the kept working set, the next ones reuse
    # the factors, and from their 16th reuse the steps run as their linear map, always with
    # the same answer.
    l, k = 0.25 / np.sqrt(2.0), 0.016
    J = np.array([[-l, l, l, -l], [l, -l, l, -l], [k, k, -k, -k], [0] * 4, [0] * 4, [-1.0] * 4])
    alloc = windup.Allocator(
        [1000, 1000, 100, 0, 0, 100], [1e-3] * 4, "prioritized", levels=[[0, 1], [5], [2, 3, 4]]
    )
    kw = dict(target=[0.1, -0.05, 0.0, 0, 0, -17.2], preferred=[4.3] * 4, lower=[0.0] * 4, upper=[0.0, 8, 8, 8])
    ticks = [alloc.allocate(J, **kw) for _ in range(20)]
    paths = [a.path for a in ticks]
    assert paths[:3] == ["active-set", "kept-factored", "kept-reused"]
    assert paths[17:] == ["kept-mapped"] * 3
    for a in ticks[1:]:
        np.testing.assert_allclose(a.command, ticks[0].command, atol=1e-12)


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
