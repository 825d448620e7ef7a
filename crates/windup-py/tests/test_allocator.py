"""The stateful Allocator: warm start, stable order, reset, settings."""

import numpy as np
import pytest

import windup


def trajectory(ticks=40, seed=1):
    rng = np.random.default_rng(seed)
    J = rng.normal(size=(4, 6))
    base = rng.normal(size=6)
    return J, [base * (1.0 + 0.8 * np.sin(0.1 * t)) * 1.5 for t in range(ticks)]


def test_warm_start_needs_fewer_iterations_and_gives_the_same_answers():
    J, path = trajectory()
    Q, R, lo, hi = np.ones(4), np.full(6, 0.1), -np.ones(6), np.ones(6)
    warm = windup.Allocator(Q, R)
    cold = windup.Allocator(Q, R, warm_start="cold")
    wi = ci = 0
    for q in path:
        a = warm.allocate(J, command=q, lower=lo, upper=hi)
        b = cold.allocate(J, command=q, lower=lo, upper=hi)
        np.testing.assert_allclose(a.command, b.command, atol=1e-12)
        wi, ci = wi + a.iterations, ci + b.iterations
    assert wi < ci, (wi, ci)
    warm.reset()
    again = warm.allocate(J, command=path[0], lower=lo, upper=hi)
    first = windup.solve(J, Q, R, command=path[0], lower=lo, upper=hi)
    np.testing.assert_array_equal(again.command, first.command)


def test_windup_keeps_its_saturation_order():
    J, path = trajectory(seed=3)
    a = windup.Allocator(np.ones(4), np.full(6, 0.1), method="windup", order="stable")
    orders = [a.allocate(J, command=q, lower=-np.ones(6), upper=np.ones(6)).saturated for q in path]
    held = [o for o in orders if len(o) >= 2]
    assert held, "the trajectory saturates two actuators somewhere"
    for prev, cur in zip(orders, orders[1:]):
        kept = [i for i in prev if i in cur]
        assert cur[: len(kept)] == kept, (prev, cur)


def test_properties_and_repr():
    a = windup.Allocator(np.ones(2), np.ones(3), method="masked")
    assert (a.method, a.outputs, a.actuators) == ("masked", 2, 3)
    assert "masked" in repr(a)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"method": "windup", "warm_start": "cold"}, 'setting "warm_start" is not used by method "windup"'),
        ({"order": "stable"}, 'setting "order" is not used by method "active-set"'),
        ({"warm_start": "lukewarm"}, "expected previous, violators or cold"),
        ({"max_iterations": 0}, "max"),
        ({"kkt_tolerance": -1.0}, "tolerance"),
        ({"method": "windup", "order": "random"}, "expected stable or by-overshoot"),
        ({"method": "masked", "boundary_tolerance": 1e-9}, "boundary_tolerance"),
    ],
)
def test_bad_settings_raise_value_error(kwargs, message):
    with pytest.raises(ValueError, match=message):
        windup.Allocator(np.ones(2), np.ones(3), **kwargs)


def test_allocate_checks_the_size():
    a = windup.Allocator(np.ones(2), np.ones(3))
    with pytest.raises(ValueError, match=r"J has shape \(3, 3\), expected \(2, 3\)"):
        a.allocate(np.eye(3), command=np.zeros(3), lower=-np.ones(3), upper=np.ones(3))


@pytest.mark.parametrize("method, extra", [("active-set", {}), ("windup", {}), ("prioritized", {"levels": [[0, 1], [2, 3]]})])
def test_a_failed_tick_changes_nothing(method, extra):
    # After a good tick, ticks whose finite data overflow (J·1e200 inside the solver; a
    # preferred command of 1e160 whose cost overflows when the answer is priced) raise, and the
    # next tick answers, bit for bit, what an allocator that never saw them answers.
    J, path = trajectory(seed=5)
    Q, R, lo, hi = np.ones(4), np.full(6, 0.1), -np.ones(6), np.ones(6)
    a, twin = windup.Allocator(Q, R, method, **extra), windup.Allocator(Q, R, method, **extra)
    v = J @ path[3]
    kw = dict(lower=lo, upper=hi)
    good = a.allocate(J, target=v, preferred=np.zeros(6), **kw)
    twin.allocate(J, target=v, preferred=np.zeros(6), **kw)
    assert good.saturated
    with pytest.raises(ValueError, match="overflow"):
        a.allocate(J * 1e200, target=v, preferred=np.zeros(6), **kw)
    with pytest.raises(ValueError, match="overflow"):
        a.allocate(J, target=v, preferred=np.full(6, 1e160), **kw)
    v = J @ path[4]
    x, y = a.allocate(J, target=v, preferred=np.zeros(6), **kw), twin.allocate(J, target=v, preferred=np.zeros(6), **kw)
    np.testing.assert_array_equal(x.command, y.command)
    assert (x.iterations, x.saturated, x.cost) == (y.iterations, y.saturated, y.cost)
