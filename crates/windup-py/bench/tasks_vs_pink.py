"""The task-priority run of ``tests/test_tasks.py`` through windup.tasks and through pink, side
by side: the Panda's tool along a 0.25 m line that drives the base joint into its stop, the
elbow (joint 4) jammed, position above orientation. windup: strict levels through the exact
prioritised allocator. pink (weighted tasks, one QP per step): position cost 1, orientation
cost 1e-3, the same posture task, its configuration and velocity limits, solver DAQP.

Reported per run: the largest tool position error after a step (m), the largest orientation
error (rad), the largest excursion past a position limit and past a velocity limit in the
commands (rad, rad/s), and the mean time per step.

    pip install ./crates/windup-py pin-pink "qpsolvers[daqp]"
    python crates/windup-py/bench/tasks_vs_pink.py
"""

from __future__ import annotations

import pathlib
import time

import numpy as np
import pinocchio as pin
import pink
from pink.limits import ConfigurationLimit, VelocityLimit
from pink.tasks import FrameTask as PinkFrame
from pink.tasks import PostureTask as PinkPosture

import windup
from windup.tasks import FrameTask, PostureTask, TaskTracker

PANDA = pathlib.Path(__file__).resolve().parents[3] / "crates" / "windup-urdf" / "robots" / "panda.urdf"
DT, TICKS = 0.01, 200
Q0 = np.array([2.75, -0.5, 0.0, -2.0, 0.0, 1.6, 0.8])


def targets(start: np.ndarray):
    tangent = np.cross([0.0, 0.0, 1.0], start[:3, 3])
    tangent /= np.linalg.norm(tangent)
    for k in range(TICKS):
        x = min(1.0, (k + 1) / 150)
        t = start.copy()
        t[:3, 3] += 0.25 * (3 * x * x - 2 * x**3) * tangent
        yield t


def errors(arm, q, target):
    e = arm.output_error(target, arm.forward(q))
    return np.linalg.norm(e[:3]), np.linalg.norm(e[3:])


def run_windup(arm, lo, hi):
    pos = FrameTask.position_only(arm, arm.forward(Q0))
    ori = FrameTask.orientation_only(arm, arm.forward(Q0))
    tracker = TaskTracker(arm, [[pos], [ori], [PostureTask(Q0, 1e-3)]], lower=lo, upper=hi, refine=4)
    q, rows, spent = Q0.copy(), [], 0.0
    for t in targets(arm.forward(Q0)):
        pos.target = ori.target = t
        t0 = time.perf_counter()
        step = tracker.step(q, DT)
        spent += time.perf_counter() - t0
        rows.append((q, step.q, t))
        q = step.q
    return rows, spent / TICKS


def run_pink(arm, lo, hi):
    model = pin.buildModelFromUrdf(str(PANDA))
    # The jammed elbow as a range of 1e-9 rad (an empty range makes pink's QP infeasible).
    model.lowerPositionLimit = np.array(lo, dtype=float)
    model.upperPositionLimit = np.array(hi, dtype=float) + np.where(np.array(hi) == np.array(lo), 1e-9, 0.0)
    data = model.createData()
    config = pink.Configuration(model, data, Q0.copy())
    frame = PinkFrame("panda_link8", position_cost=1.0, orientation_cost=1e-3)
    posture = PinkPosture(cost=1e-3 * 1e-3)
    posture.set_target(Q0)
    limits = [ConfigurationLimit(model), VelocityLimit(model)]
    rows, spent = [], 0.0
    for t in targets(arm.forward(Q0)):
        frame.set_target(pin.SE3(t[:3, :3].copy(), t[:3, 3].copy()))
        t0 = time.perf_counter()
        v = pink.solve_ik(config, [frame, posture], DT, solver="daqp", limits=limits, safety_break=False)
        q_next = config.integrate(v, DT)
        config.update(q_next)
        spent += time.perf_counter() - t0
        rows.append((rows[-1][1] if rows else Q0.copy(), q_next.copy(), t))
    return rows, spent / TICKS


def summary(name, arm, lo, hi, rows, per_step):
    pos = max(errors(arm, q1, t)[0] for _, q1, t in rows)
    ori = max(errors(arm, q1, t)[1] for _, q1, t in rows)
    past_range = max(max(np.max(lo - q1), np.max(q1 - hi), 0.0) for _, q1, _ in rows)
    past_rate = max(max(np.max(np.abs(q1 - q0) / DT - arm.max_rate), 0.0) for q0, q1, _ in rows)
    on_stop = sum(abs(q1[0] - hi[0]) < 1e-6 for _, q1, _ in rows)
    return f"| {name} | {pos:.2e} | {ori:.3f} | {past_range:.1e} | {past_rate:.1e} | {on_stop} | {per_step * 1e3:.3f} ms |"


def main():
    arm = windup.SerialArm.from_urdf(PANDA, "panda_link0", "panda_link8")
    lo, hi = arm.lower.copy(), arm.upper.copy()
    lo[3] = hi[3] = Q0[3]
    print(f"{TICKS} steps of {DT} s, windup {windup.__version__}, pink {pink.__version__}")
    print()
    print("| tracker | max position error (m) | max orientation error (rad) | past a position limit (rad) "
          "| past a velocity limit (rad/s) | steps with the base joint on its stop | time per step |")
    print("|---|---|---|---|---|---|---|")
    print(summary("windup.tasks (levels)", arm, lo, hi, *run_windup(arm, lo, hi)))
    print(summary("pink (weights, DAQP)", arm, lo, hi, *run_pink(arm, lo, hi)))


if __name__ == "__main__":
    main()
