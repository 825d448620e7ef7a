"""solve_batch equals one call of solve per problem."""

import numpy as np
import pytest

import windup


def batch(k, m, n, seed=0):
    rng = np.random.default_rng(seed)
    return {
        "J": rng.normal(size=(k, m, n)),
        "Q": rng.uniform(0.5, 5.0, size=(k, m)),
        "R": rng.uniform(0.05, 1.0, size=(k, n)),
        "command": rng.normal(size=(k, n)) * 1.5,
        "target": rng.normal(size=(k, m)),
        "preferred": rng.normal(size=(k, n)) * 0.2,
        "lower": -rng.uniform(0.3, 1.5, size=(k, n)),
        "upper": rng.uniform(0.3, 1.5, size=(k, n)),
    }


@pytest.mark.parametrize("method", ["active-set", "windup", "masked"])
@pytest.mark.parametrize("form", ["command", "target"])
@pytest.mark.parametrize("shared", [True, False])
def test_batch_equals_one_by_one(method, form, shared):
    k, m, n = 300, 4, 6
    b = batch(k, m, n, seed=11)
    pick = (lambda a, i: a[0]) if shared else (lambda a, i: a[i])
    weights = {key: (b[key][0] if shared else b[key]) for key in ["Q", "R", "lower", "upper"]}
    given = {"command": b["command"]} if form == "command" else {"target": b["target"], "preferred": b["preferred"]}
    res = windup.solve_batch(b["J"], weights["Q"], weights["R"], lower=weights["lower"], upper=weights["upper"],
                             method=method, **given)
    assert len(res) == k
    assert res.command.shape == (k, n) and res.unmet.shape == (k, m) and res.cost.shape == (k,)
    for i in range(k):
        one = windup.solve(b["J"][i], pick(b["Q"], i), pick(b["R"], i), lower=pick(b["lower"], i),
                           upper=pick(b["upper"], i), method=method, **{key: v[i] for key, v in given.items()})
        np.testing.assert_array_equal(res.command[i], one.command)
        np.testing.assert_array_equal(res.supplemental[i], one.supplemental)
        np.testing.assert_array_equal(res.unmet[i], one.unmet)
        assert res.cost[i] == one.cost
        assert res.iterations[i] == one.iterations
        assert windup.STATUS[res.status[i]] == one.status
        held = np.flatnonzero(res.saturated[i])
        assert sorted(held.tolist()) == sorted(one.saturated)
        for j, side in zip(one.saturated, one.sides):
            assert res.sides[i, j] == (1 if side == "upper" else -1)


def test_batch_accepts_any_memory_order():
    b = batch(50, 6, 6, seed=2)
    base = windup.solve_batch(b["J"], b["Q"][0], b["R"][0], command=b["command"], lower=b["lower"], upper=b["upper"])
    fortran = windup.solve_batch(np.asfortranarray(b["J"]), b["Q"][0], b["R"][0],
                                 command=np.asfortranarray(b["command"]), lower=np.asfortranarray(b["lower"]),
                                 upper=b["upper"])
    np.testing.assert_array_equal(base.command, fortran.command)


def test_an_empty_batch_is_empty():
    res = windup.solve_batch(np.zeros((0, 3, 4)), np.ones(3), np.ones(4), command=np.zeros((0, 4)),
                             lower=-np.ones(4), upper=np.ones(4))
    assert len(res) == 0 and res.command.shape == (0, 4)


def test_a_bad_problem_is_named_by_its_index():
    b = batch(100, 3, 4, seed=4)
    b["command"][57, 2] = np.nan
    b["command"][80, 1] = np.inf
    with pytest.raises(ValueError, match="problem 57: command has a non-finite entry"):
        windup.solve_batch(b["J"], b["Q"][0], b["R"][0], command=b["command"], lower=b["lower"], upper=b["upper"])


@pytest.mark.parametrize(
    "change, message",
    [
        ({"Q": np.ones(5)}, "Q and R give 5 outputs"),
        ({"lower": np.ones((7, 4))}, "lower has shape"),
        ({"command": np.ones(4)}, "command has shape"),
        ({"command": None}, "give"),
        ({"R": np.array([[1.0, 1.0, 1.0, -1.0]] * 10)}, r"problem 0: .*R\[3\]"),
    ],
)
def test_bad_batches_raise_value_error(change, message):
    b = batch(10, 3, 4, seed=6)
    args = {"J": b["J"], "Q": b["Q"][0], "R": b["R"][0], "command": b["command"], "lower": b["lower"][0],
            "upper": b["upper"][0]}
    args.update(change)
    J, Q, R = args.pop("J"), args.pop("Q"), args.pop("R")
    with pytest.raises(ValueError, match=message):
        windup.solve_batch(J, Q, R, **args)


def test_the_gil_is_released_while_a_batch_solves():
    import threading
    import time

    b = batch(400_000, 6, 6, seed=9)
    # How fast this thread spins on its own.
    spins, start = 0, time.perf_counter()
    while time.perf_counter() - start < 0.02:
        spins += 1
    rate = spins / (time.perf_counter() - start)

    done = threading.Event()

    def work():
        windup.solve_batch(b["J"], b["Q"][0], b["R"][0], command=b["command"], lower=b["lower"], upper=b["upper"])
        done.set()

    worker = threading.Thread(target=work)
    spins, start = 0, time.perf_counter()
    worker.start()
    while not done.is_set():
        spins += 1
    elapsed = time.perf_counter() - start
    worker.join()
    # With the GIL held for the batch, this loop would run only around it (a few switch
    # intervals of 5 ms); released, it keeps a good share of a core for the whole batch.
    assert spins > 0.25 * rate * elapsed, (spins, rate * elapsed)
