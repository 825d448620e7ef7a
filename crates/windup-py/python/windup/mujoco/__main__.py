"""``python -m windup.mujoco RUN --out DIR [--allocator NAME] [--motor K]``: one closed-loop run on
MuJoCo (``--motor``: which motor of a vehicle dies, PX4's order; 0 by default).

Writes DIR/<case>.csv (the engine's state every step; vehicles: t, x, y, z, qw, qx, qy, qz, then
each motor's command; the Panda: t, tool_x, tool_y, tool_z, q1..q7, dq1..dq7), DIR/summary.json
(the limits used and each case's figures, all from the engine's state) and DIR/<run>.png
(vehicles: position, tilt, motor commands against their limits; the Panda: the tool's path,
its distance from the line, joints against their ranges and velocity limits).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from . import arm
from . import multirotor as mr

RUNS = {
    # name: vehicle, cases, duration (s), failure time (s)
    "hexa-motor-loss": ("iris_hexa_x", ["clip", "px4-desaturation", "active-set", "prioritized"], 10.0, 2.0),
    "quad-motor-loss": ("iris_quad_x", ["clip", "px4-desaturation", "active-set", "prioritized", "reduced-attitude"], 12.0, 2.0),
}


def write_csv(run: mr.Run, path: Path) -> None:
    n = run.command.shape[1]
    header = "t,x,y,z,qw,qx,qy,qz," + ",".join(f"u{i}" for i in range(n))
    np.savetxt(path, np.column_stack([run.t, run.qpos, run.command]), delimiter=",", header=header, comments="", fmt="%.9g")


def figure(name: str, runs: list, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2 + len(runs), 1, figsize=(9, 3.0 + 2.0 * (2 + len(runs))), sharex=True)
    for run in runs:
        err = np.linalg.norm(run.qpos[:, :3] - run.setpoint, axis=1)
        label = run.case + ("" if run.status == "ok" else f" ({run.status} at {run.t[-1]:.2f} s)")
        axes[0].plot(run.t, err, label=label)
        axes[1].plot(run.t, np.degrees(mr.tilt(run.qpos)), label=run.case)
    axes[0].set_ylabel("position error (m)")
    axes[0].set_yscale("log")
    axes[0].legend(fontsize=8)
    axes[1].set_ylabel("tilt (deg)")
    for ax, run in zip(axes[2:], runs):
        for i in range(run.command.shape[1]):
            ax.plot(run.t, run.command[:, i], lw=0.8, label=f"motor {i}" + (" (dies)" if i == run.dead else ""))
        ax.axhline(run.range_upper.max(), color="k", ls="--", lw=0.8)
        ax.axhline(run.range_lower.min(), color="k", ls="--", lw=0.8)
        ax.set_ylabel(f"{run.case}\ncommand (N)")
        ax.legend(fontsize=7, ncol=3, loc="upper right")
    for ax in axes:
        ax.axvline(runs[0].fail_time, color="r", lw=0.8, alpha=0.6)
    axes[-1].set_xlabel("time (s); red line: motor dies; dashed: motor range")
    fig.suptitle(f"{name}: engine state (MuJoCo)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_arm(name: str, out: Path, allocator: str | None = None, duration: float | None = None) -> dict:
    cases = arm.CASES
    if allocator is not None:
        if allocator not in cases:
            raise SystemExit(f"{name}: no case {allocator!r}; cases: {cases}")
        cases = [allocator]
    out.mkdir(parents=True, exist_ok=True)
    runs = [arm.run_case(name, case, duration) for case in cases]
    for r in runs:
        arm.write_csv(r, out / f"{r.case}.csv")
    summary = arm.summary(name, runs, duration)
    summary["command"] = f"python -m windup.mujoco {name} --out {out}" + (f" --allocator {allocator}" if allocator else "")
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    arm.figure(name, runs, out / f"{name}.png")
    return summary


def run(name: str, out: Path, allocator: str | None = None, duration: float | None = None, motor: int = 0) -> dict:
    if name in arm.TASKS:
        return run_arm(name, out, allocator, duration)
    vehicle, cases, full, fail = RUNS[name]
    if allocator is not None:
        if allocator not in cases:
            raise SystemExit(f"{name}: no case {allocator!r}; cases: {cases}")
        cases = [allocator]
    motors = mr.rotor_effectiveness(mr.load(vehicle)).n
    if not 0 <= motor < motors:
        raise SystemExit(f"{name}: no motor {motor}; {vehicle} has motors 0..{motors - 1}")
    out.mkdir(parents=True, exist_ok=True)
    runs, figures = [], []
    for case in cases:
        r = mr.fly(vehicle, case, duration=duration or full, fail_time=fail, dead=motor)
        write_csv(r, out / f"{case}.csv")
        runs.append(r)
        figures.append(mr.metrics(r))
    first = runs[0]
    summary = {
        "run": name,
        "model": vehicle,
        "timestep_s": first.dt,
        "duration_s": duration or full,
        "failure": {"motor": first.dead, "time_s": fail},
        "setpoint_m": first.setpoint.tolist(),
        "limits": {
            "range_N": [first.range_lower.tolist(), first.range_upper.tolist()],
            "slew_N_per_s": first.slew,
            "dead_motor_box": [0.0, 0.0],
        },
        "levels": {"prioritized": "[roll, pitch] > [thrust] > [yaw]",
                   "reduced-attitude": "as prioritized until the loss, then [torque across the primary axis, "
                                       "thrust] > [torque along it]"},
        "cases": figures,
        "command": f"python -m windup.mujoco {name} --out {out}" + (f" --allocator {allocator}" if allocator else "")
        + (f" --motor {motor}" if motor else ""),
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    figure(name, runs, out / f"{name}.png")
    return summary


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python -m windup.mujoco", description=__doc__)
    p.add_argument("run", choices=sorted(RUNS) + sorted(arm.TASKS))
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--allocator", help="one case: " + ", ".join(mr.CASES) + " (vehicles); " + ", ".join(arm.CASES) + " (the Panda)")
    p.add_argument("--duration", type=float, help="seconds (default: the run's)")
    p.add_argument("--motor", type=int, default=0, help="the motor that dies (vehicles; PX4's order; default 0)")
    a = p.parse_args(argv)
    if a.run in arm.TASKS and a.motor:
        p.error("--motor is for the vehicle runs")
    summary = run(a.run, a.out, a.allocator, a.duration, a.motor)
    if a.run in arm.TASKS:
        for c in summary["cases"]:
            print(f"{c['case']:8s} max distance from the line {c['max_distance_to_line_m'] * 1e3:7.3f} mm  "
                  f"past a position limit {max(c['max_position_limit_excess_rad'], 0.0):.2e} rad  "
                  f"past a velocity limit {max(c['max_velocity_limit_excess_rad_s'], 0.0):.2e} rad/s  "
                  f"tracker step median {c['median_tick_us']:.1f} us")
        return
    for c in summary["cases"]:
        print(f"{c['case']:18s} {c['status']:8s} flown {c['flown_s']:5.2f} s  max |e_x| {c['max_position_error_m']:.3f} m  "
              f"max |e_z| {c['max_altitude_error_m']:.3f} m  max tilt {c['max_tilt_deg']:6.1f} deg  "
              f"range {c['commands_in_range']} slew {c['commands_in_slew']}")


if __name__ == "__main__":
    main()
