"""HorizonAllocator: the streaming receding-horizon allocator on a linear plant."""

import numpy as np
import pytest

import windup


def ramp_problem():
    # Two actuators on one output; actuator 0 is slow (rate 1/s), actuator 1 fast but costly.
    J = np.array([[1.0, 1.0]])
    dt = 0.1
    t = np.arange(40) * dt
    # The ideal commands: actuator 0 does all the work along a ramp it cannot follow.
    ideal = np.stack([np.minimum(3.0 * t, 2.0), np.zeros_like(t)], axis=1)
    return J, dt, ideal


def run(horizon):
    J, dt, ideal = ramp_problem()
    lower, upper, rate = np.array([-5.0, -5.0]), np.array([5.0, 5.0]), np.array([1.0, 4.0])
    h = windup.HorizonAllocator(J, [1.0], [1.0, 1.0], dt, lower, upper, rate=rate, horizon=horizon)
    h.start(ideal[0])
    previous = ideal[0].copy()
    commands, errors = [], []
    for k in range(len(ideal)):
        box_lo = np.maximum(lower, previous - rate * dt)
        box_hi = np.minimum(upper, previous + rate * dt)
        a = h.tick(ideal[k:], box_lo, box_hi)
        u = a.command
        assert np.all(u >= box_lo - 1e-12) and np.all(u <= box_hi + 1e-12)
        plan = h.plan
        assert plan.shape == (min(horizon, len(ideal) - k), 2)
        # Row 0 is the QP's answer; the applied command is it settled into the box (round-off).
        np.testing.assert_allclose(plan[0], u, rtol=0, atol=1e-9)
        # The plan keeps the rate limits between its commands too.
        steps = np.abs(np.diff(np.vstack([previous, plan]), axis=0))
        assert np.all(steps <= rate * dt + 1e-12)
        np.testing.assert_allclose(a.unmet, J @ (u - ideal[k]), atol=1e-12)
        commands.append(u)
        errors.append(abs(a.unmet[0]))
        previous = u
    return np.array(commands), np.array(errors), h


def test_planning_ahead_tracks_a_ramp_the_slow_actuator_cannot_follow_better_than_one_tick():
    _, one, _ = run(1)
    _, ahead, h = run(20)
    assert h.report["converged"] and h.report["rows_off"] == 0
    # Summed squared output error: the plan starts the fast actuator early.
    assert np.sum(ahead**2) < 0.9 * np.sum(one**2), (np.sum(ahead**2), np.sum(one**2))
    assert h.planned_unmet.shape[1] == 1


def test_the_applied_command_keeps_the_rate_limit_whatever_box_is_passed():
    # Issue 37's case: the caller passes the range only; the allocator applies its own rate
    # limit (1/s, 0.02 s ticks: 0.02 per tick) from the command it applied last.
    for acceleration in (None, [100.0, 100.0]):
        h = windup.HorizonAllocator(
            [[1.0, 1.0]], [1.0], [0.01, 0.01], 0.02, [-5.0, -5.0], [5.0, 5.0], rate=[1.0, 1.0],
            acceleration=acceleration, horizon=1,
        )
        h.start([0.0, 0.0])
        previous = np.zeros(2)
        for target in [[0.0, 2.4], [0.0, 2.4], [-3.0, 1.0], [4.0, 4.0]]:
            u = h.tick([target], [-5.0, -5.0], [5.0, 5.0]).command
            assert np.all(np.abs(u - previous) <= 1.0 * 0.02 + 1e-12), (target, u, previous)
            previous = u


def test_a_failed_tick_changes_nothing():
    J, dt, ideal = ramp_problem()
    h = windup.HorizonAllocator(J, [1.0], [1.0, 1.0], dt, [-5, -5], [5, 5], rate=[1.0, 4.0], horizon=5)
    twin = windup.HorizonAllocator(J, [1.0], [1.0, 1.0], dt, [-5, -5], [5, 5], rate=[1.0, 4.0], horizon=5)
    h.start(ideal[0])
    twin.start(ideal[0])
    first = h.tick(ideal[3:], [-5, -5], [5, 5]).command
    twin.tick(ideal[3:], [-5, -5], [5, 5])
    plan, report = h.plan.copy(), h.report
    with pytest.raises(ValueError):
        h.tick(np.full((5, 2), np.nan), [-5, -5], [5, 5])
    with pytest.raises(ValueError):
        h.tick(ideal[3:], [1, -5], [0, 5])
    np.testing.assert_array_equal(h.plan, plan)
    assert h.report == report
    a, b = h.tick(ideal[4:], [-5, -5], [5, 5]), twin.tick(ideal[4:], [-5, -5], [5, 5])
    np.testing.assert_array_equal(a.command, b.command)
    assert np.all(np.abs(a.command - first) <= np.array([1.0, 4.0]) * dt + 1e-12)


def test_bad_input_raises_value_error():
    J, dt, ideal = ramp_problem()
    with pytest.raises(ValueError, match="horizon"):
        windup.HorizonAllocator(J, [1.0], [1.0, 1.0], dt, [-1, -1], [1, 1], horizon=0)
    with pytest.raises(ValueError, match="dt"):
        windup.HorizonAllocator(J, [1.0], [1.0, 1.0], -0.1, [-1, -1], [1, 1])
    h = windup.HorizonAllocator(J, [1.0], [1.0, 1.0], dt, [-1, -1], [1, 1], horizon=3)
    with pytest.raises(ValueError, match="columns"):
        h.tick(np.zeros((3, 3)), [-1, -1], [1, 1])
    with pytest.raises(ValueError, match="expected 1"):
        h.tick(np.zeros((0, 2)), [-1, -1], [1, 1])


def test_a_scenario_with_a_horizon_reports_its_case(scenarios, tmp_path):
    text = (scenarios / "rate-limit.toml").read_text().replace("[solver]", "[solver]\nhorizon = 20")
    f = tmp_path / "rate-limit.toml"
    f.write_text(text)
    run = windup.run_scenario(f)
    h = run["summary"]["horizon"]
    assert h["horizon"] == 20 and h["admissible"] is True
    assert h["max_error"] <= 0.0005
    assert np.max(run["columns"]["horizon_position_error"]) == h["max_error"]
