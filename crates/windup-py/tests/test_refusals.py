"""Arguments that would be silently misread are refused with a ValueError naming the argument
and, where it helps, listing what is valid."""

import pathlib

import numpy as np
import pytest

import windup

PANDA = pathlib.Path(__file__).resolve().parents[3] / "crates" / "windup-urdf" / "robots" / "panda.urdf"


def panda():
    return windup.SerialArm.from_urdf(PANDA, "panda_link0", "panda_link8")


@pytest.mark.parametrize("v", [-1.0, 0.0, float("nan")])
def test_a_default_velocity_that_is_not_a_speed_is_refused_even_when_unused(v):
    with pytest.raises(ValueError, match=r"default_velocity = .* must be > 0"):
        windup.SerialArm.from_urdf(PANDA, "panda_link0", "panda_link8", default_velocity=v)


def test_an_explicit_zero_velocity_is_refused_unless_asked_to_replace_it(tmp_path):
    # urdf-rs reads velocity="0" as it reads no velocity; the file's text tells them apart, and
    # a 0 the file states is never replaced by the default unasked.
    text = PANDA.read_text().replace('velocity="2.1750"', 'velocity="0"', 1)
    path = tmp_path / "zero_velocity.urdf"
    path.write_text(text)
    for kwargs in ({}, {"default_velocity": 1.5}):
        with pytest.raises(ValueError, match=r'panda_joint1.*velocity="0".*replace_zero_velocity=True'):
            windup.SerialArm.from_urdf(path, "panda_link0", "panda_link8", **kwargs)
    arm = windup.SerialArm.from_urdf(
        path, "panda_link0", "panda_link8", default_velocity=1.5, replace_zero_velocity=True
    )
    assert arm.max_rate[0] == 1.5


def test_a_wrong_link_name_lists_the_links_there_are():
    with pytest.raises(ValueError) as e:
        windup.SerialArm.from_urdf(PANDA, "panda_link0", "panda_hnad")
    message = str(e.value)
    assert "`panda_hnad` is not in the file" in message
    assert "panda_hand" in message and "panda_link8" in message


def test_prioritized_without_levels_is_refused():
    J = np.eye(2)
    with pytest.raises(ValueError, match=r"prioritized.*needs levels="):
        windup.solve(J, Q=[1, 1], R=[1, 1], command=[0, 0], lower=[-1, -1], upper=[1, 1], method="prioritized")
    with pytest.raises(ValueError, match=r"prioritized.*needs levels="):
        windup.Allocator(Q=[1, 1], R=[1, 1], method="prioritized")
    # With levels it runs.
    a = windup.solve(J, Q=[1, 1], R=[1, 1], command=[0, 0], lower=[-1, -1], upper=[1, 1],
                     method="prioritized", levels=[[0], [1]])
    assert a.status == "unsaturated"


def test_the_tracker_takes_only_methods_that_track_an_arm():
    with pytest.raises(ValueError, match=r'"px4-desaturation" does not track an arm; one of active-set'):
        windup.PoseTracker(panda(), Q=[1] * 6, R=[1] * 7, method="px4-desaturation")


@pytest.mark.parametrize("refine", [-1, 21])
def test_refine_out_of_range_is_a_value_error(refine):
    with pytest.raises(ValueError, match=rf"refine = {refine} must be 0 to 20"):
        windup.PoseTracker(panda(), Q=[1] * 6, R=[1] * 7, refine=refine)


def test_methods_lists_what_this_build_runs():
    # Six rows, as the PX4 baseline's roll, pitch, yaw, x, y, z.
    J = np.eye(6)
    for method in windup.METHODS:
        kw = {"levels": [[0, 1, 2], [3, 4, 5]]} if method == "prioritized" else {}
        windup.solve(J, Q=[1] * 6, R=[1] * 6, command=[0] * 6, lower=[-1] * 6, upper=[1] * 6, method=method, **kw)


def test_one_status_vocabulary_across_solve_and_solve_batch():
    J = np.array([[1.0, 1.0]])
    one = windup.solve(J, Q=[1], R=[0.1, 0.1], command=[3, 0], lower=[-1, -1], upper=[1, 1])
    batch = windup.solve_batch(J[None], [1], [0.1, 0.1], command=np.array([[3.0, 0.0]]),
                               lower=[-1, -1], upper=[1, 1])
    assert windup.STATUS[batch.status[0]] == one.status
    assert set(windup.STATUS) >= {"unsaturated", "compensated", "exhausted", "clipped", "iteration-limit"}


@pytest.mark.parametrize("J, ndim", [([1.0, 2.0], 1), (np.ones((1, 1, 2)), 3)])
def test_a_jacobian_of_the_wrong_dimension_is_named(J, ndim):
    kw = dict(Q=[1], R=[1, 1], command=[0, 0], lower=[-1, -1], upper=[1, 1])
    message = rf"J must be a 2-D array \(rows × columns\), got {ndim}-D"
    with pytest.raises(TypeError, match=message):
        windup.solve(J, **kw)
    with pytest.raises(TypeError, match=message):
        windup.Allocator(Q=[1], R=[1, 1]).allocate(J, command=[0, 0], lower=[-1, -1], upper=[1, 1])
    with pytest.raises(TypeError, match=message):
        windup.HorizonAllocator(J, [1], [1, 1], 0.02, [-1, -1], [1, 1])
