"""Instructions per tracker step on the Panda, windup's PoseTracker against mink, for callgrind.

    python crates/windup-py/bench/panda_step_vs_mink.py TRACKER STEPS

runs STEPS ticks of TRACKER (``windup`` or ``mink``, the trackers of ``windup.mujoco.arm``; ``none``
builds the targets only) along the panda-line task kinematically (the reference fed back, no
engine step), so that under ``valgrind --tool=callgrind``

    (Ir(TRACKER, 1500) − Ir(TRACKER, 500) − Ir(none, 1500) + Ir(none, 500)) / 1000

is one step's instruction count, set-up, first calls and the targets excluded; without valgrind
it prints the median step time. The run the docs report is in docs/closed-loop.md.
"""

import sys
import time

import numpy as np

import windup
from windup.mujoco import arm

tracker_name, steps = sys.argv[1], int(sys.argv[2])
task = arm.TASKS["panda-line"]
model = arm.panda_model()
chain = windup.SerialArm.from_urdf(arm.URDF, "panda_link0", arm.TOOL)
limits = arm.Limits.of(chain)
trackers = {"windup": lambda: arm.WindupTracker(task, limits), "mink": lambda: arm.MinkTracker(model, task, limits)}
tracker = trackers[tracker_name]() if tracker_name != "none" else None
start = chain.forward(task.start)
dt = arm.TIMESTEP
total = int(round(task.duration / dt))
targets = []
for k in range(steps):
    target = start.copy()
    target[:3, 3] += task.displacement(((k % total) + 1) * dt) * task.line
    targets.append(target)
q = task.start.copy()
times = []
for target in targets if tracker is not None else []:
    began = time.perf_counter()
    q, _ = tracker.step(q, target, dt)
    times.append(time.perf_counter() - began)
if times:
    print(f"{tracker_name}: {steps} steps, median {np.median(times) * 1e6:.1f} us")
