"""solve_ik: a global IK solve inside the joint limits, and the pose and joint arguments refused
where they are not what they claim to be."""

import pathlib
import re

import numpy as np
import pytest

import windup

ROBOTS = pathlib.Path(__file__).resolve().parents[3] / "crates" / "windup-urdf" / "robots"


def panda():
    return windup.SerialArm.from_urdf(ROBOTS / "panda.urdf", "panda_link0", "panda_link8")


def test_random_reachable_poses_are_solved_inside_the_limits():
    arm = panda()
    rng = np.random.default_rng(3)
    solved = 0
    for k in range(200):
        target = arm.forward(rng.uniform(arm.lower, arm.upper))
        r = windup.solve_ik(arm, target, tolerance=1e-5, timeout=0.5, random_seed=k)
        assert np.all(r.q >= arm.lower) and np.all(r.q <= arm.upper), r.q
        got = arm.forward(r.q)
        if r.success:
            solved += 1
            assert np.linalg.norm(got[:3, 3] - target[:3, 3]) <= 1e-5
            assert r.error[0] <= 1e-5 and r.error[1] <= 1e-5
        assert r.iterations >= 0 and r.restarts >= 0
    assert solved >= 198


def test_an_unreachable_pose_fails_inside_the_limits_and_is_deterministic():
    arm = panda()
    target = np.eye(4)
    target[:3, 3] = [2.0, 0.0, 0.5]  # two metres out: beyond the Panda's reach
    a = windup.solve_ik(arm, target, timeout=1e-3, random_seed=5)
    assert not a.success and a.error[0] > 0.5
    assert np.all(a.q >= arm.lower) and np.all(a.q <= arm.upper)
    # A solve that succeeds before its timeout is the same every time for a given seed.
    reach = arm.forward(0.3 * arm.lower + 0.7 * arm.upper)
    b = windup.solve_ik(arm, reach, timeout=1.0, random_seed=9)
    c = windup.solve_ik(arm, reach, timeout=1.0, random_seed=9)
    assert b.success and np.array_equal(b.q, c.q) and b.iterations == c.iterations
    assert "IkResult(success=True" in repr(b)


def test_position_only_leaves_the_orientation_free():
    arm = panda()
    target = arm.forward(0.5 * (arm.lower + arm.upper))
    rot = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], dtype=float)
    target[:3, :3] = rot @ target[:3, :3]
    r = windup.solve_ik(arm, target, position_only=True, timeout=0.5)
    assert r.success and r.error[0] <= 1e-5


@pytest.mark.parametrize(
    "pose, message",
    [
        (np.diag([2.0, 2.0, 2.0, 2.0]), "bottom row"),
        (np.vstack([np.eye(4)[:3], [1.0, 2.0, 3.0, 4.0]]), "bottom row"),
        (np.diag([2.0, 1.0, 1.0, 1.0]), "not a rotation"),
        (np.diag([-1.0, 1.0, 1.0, 1.0]), "not a rotation"),
        (np.full((4, 4), np.nan), "not finite"),
        (np.eye(3), "expected (4, 4)"),
    ],
)
def test_a_pose_that_is_not_a_pose_is_refused_by_name(pose, message):
    arm = panda()
    with pytest.raises(ValueError, match=re.escape(message)) as e:
        windup.solve_ik(arm, pose)
    assert "pose" in str(e.value)
    with pytest.raises(ValueError, match=re.escape(message)):
        arm.output_error(pose, np.eye(4))


def test_joint_vectors_with_nan_are_blamed_on_themselves():
    arm = panda()
    q = np.zeros(7)
    q[2] = np.nan
    for call in (arm.forward, arm.jacobian):
        with pytest.raises(ValueError, match=r"q\[2\] = NaN is not finite"):
            call(q)
    tracker = windup.PoseTracker(arm, Q=np.ones(6), R=np.ones(7))
    with pytest.raises(ValueError, match=r"q\[2\] = NaN is not finite"):
        tracker.step(q, np.eye(4), 0.01)
    with pytest.raises(ValueError, match=r"seed has 3 entries, expected 7"):
        windup.solve_ik(arm, np.eye(4), seed=[0.0, 0.0, 0.0])


@pytest.mark.parametrize("kw", [{"tolerance": 0.0}, {"tolerance": -1.0}, {"timeout": 0.0}, {"timeout": float("nan")}])
def test_settings_out_of_range_are_refused(kw):
    with pytest.raises(ValueError, match=next(iter(kw))):
        windup.solve_ik(panda(), np.eye(4), **kw)


def test_the_package_says_its_version():
    assert re.fullmatch(r"\d+\.\d+\.\d+", windup.__version__)
    from importlib.metadata import version

    assert version("windup-allocation") == windup.__version__
