"""windup.tasks: frame and posture tasks in priority levels on the Panda, inside hard limits."""

import pathlib

import numpy as np
import pytest

import windup
from windup.tasks import FrameTask, PostureTask, TaskTracker

PANDA = pathlib.Path(__file__).resolve().parents[3] / "crates" / "windup-urdf" / "robots" / "panda.urdf"
DT = 0.01
# Franka's published joint acceleration limits (rad/s², Franka Control Interface documentation).
PANDA_ACCELERATION = [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]


def line_run(max_acceleration=None, ticks=200):
    """The tool moves 0.25 m along the direction the base joint would turn it, from a posture
    with the base joint 0.15 rad from its stop and the elbow (joint 4) jammed: the base joint runs
    into its stop, position (level 0) above orientation (level 1) above the posture."""
    arm = windup.SerialArm.from_urdf(PANDA, "panda_link0", "panda_link8")
    q0 = np.array([2.75, -0.5, 0.0, -2.0, 0.0, 1.6, 0.8])
    start = arm.forward(q0)
    tangent = np.cross([0.0, 0.0, 1.0], start[:3, 3])
    tangent /= np.linalg.norm(tangent)
    lo, hi = arm.lower.copy(), arm.upper.copy()
    lo[3] = hi[3] = q0[3]
    position = FrameTask.position_only(arm, start.copy())
    orientation = FrameTask.orientation_only(arm, start.copy())
    tracker = TaskTracker(
        arm, [[position], [orientation], [PostureTask(q0, 1e-3)]], lower=lo, upper=hi,
        max_acceleration=max_acceleration, refine=4,
    )
    q, steps = q0.copy(), []
    for k in range(ticks):
        x = min(1.0, (k + 1) / 150)
        target = start.copy()
        target[:3, 3] += 0.25 * (3 * x * x - 2 * x**3) * tangent
        position.target = orientation.target = target
        step = tracker.step(q, DT)
        steps.append((q, step))
        q = step.q
    return arm, lo, hi, steps


def test_position_holds_while_orientation_gives_way_with_the_base_joint_on_its_stop():
    arm, lo, hi, steps = line_run()
    on_stop = [s for _, s in steps if s.q[0] == hi[0]]
    assert len(on_stop) >= 30, "the base joint reaches its stop"
    for s in on_stop:
        assert s.after[0].position <= 1e-9, s.after[0]
        assert s.first_limited == 1
    assert max(s.after[1].orientation for s in on_stop) > 0.05
    for q, s in steps:
        assert np.all(s.q >= lo) and np.all(s.q <= hi)
        assert np.all(np.abs(s.q - q) <= arm.max_rate * DT * (1 + 1e-12))
        assert s.after[0].position <= 1e-4
        assert {e.name for e in s.before} == {"position", "orientation", "posture"}
        assert s.status in windup.STATUS and len(s.held) == len(s.sides)


def test_acceleration_limits_hold_on_every_step():
    arm, lo, hi, steps = line_run(PANDA_ACCELERATION, ticks=120)
    previous = np.zeros(7)
    for q, s in steps:
        assert np.all(np.abs(s.velocity - previous) <= np.array(PANDA_ACCELERATION) * DT * (1 + 1e-9) + 1e-12)
        previous = s.velocity


def test_bad_tasks_are_refused():
    arm = windup.SerialArm.from_urdf(PANDA, "panda_link0", "panda_link8")
    with pytest.raises(ValueError, match="non-empty"):
        TaskTracker(arm, [])
    with pytest.raises(ValueError, match="weighs no axis"):
        TaskTracker(arm, [[FrameTask(arm, np.eye(4), weight=(0,) * 6)]])
    with pytest.raises(ValueError, match="refine"):
        TaskTracker(arm, [[PostureTask(np.zeros(7))]], refine=-1)
    tracker = TaskTracker(arm, [[PostureTask(np.zeros(7))]])
    with pytest.raises(ValueError, match="finite"):
        tracker.step([np.nan] * 7, DT)


def test_a_joint_frozen_mid_run_stays_where_it_froze_and_the_others_take_over():
    arm = windup.SerialArm.from_urdf(PANDA, "panda_link0", "panda_link8")
    q = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
    goal = arm.forward(q + np.array([0.2, 0.2, -0.1, 0.2, 0.1, -0.1, 0.2]))
    position = FrameTask.position_only(arm, goal)
    tracker = TaskTracker(arm, [[position], [PostureTask(q, 1e-3)]], max_acceleration=PANDA_ACCELERATION)
    for k in range(300):
        if k == 20:
            frozen_at = q[3]
            tracker.freeze(3, frozen_at)
            assert tracker.velocity[3] == 0.0
        step = tracker.step(q, DT)
        if k >= 20:
            assert step.q[3] == frozen_at
        q = step.q
    assert np.linalg.norm(arm.output_error(goal, arm.forward(q))[:3]) < 1e-9
    with pytest.raises(ValueError, match="joint = 7"):
        tracker.freeze(7, 0.0)
    with pytest.raises(ValueError, match="joint = True"):
        tracker.freeze(True, 0.0)
    with pytest.raises(ValueError, match="range"):
        tracker.freeze(3, 1.0)
    # Freezing again replaces; unfreeze and reset free it.
    tracker.freeze(3, q[3] - 0.01)
    tracker.freeze(3, q[3])
    assert len(tracker.frozen) == 1
    tracker.unfreeze(3)
    assert not tracker.frozen
    tracker.freeze(3, q[3])
    tracker.reset()
    assert not tracker.frozen
