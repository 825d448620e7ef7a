"""The Franka Panda in MuJoCo, its tool on a line, tracked by windup's ``PoseTracker`` and by
mink on the same model in the same run.

The model is ``models/panda.urdf`` (Franka's kinematics and limits with its links' inertials)
loaded by MuJoCo's URDF importer, with what a URDF cannot say added here: gravity compensation
counted against each joint's torque limit (the Panda's controller compensates gravity; MuJoCo's
``actuatorgravcomp``), the joint torque limits τ_max as the actuator force range, and a
position servo per joint with libfranka's default joint stiffness. No rotor inertia (armature)
is modelled: the real Panda's reflected motor inertia is larger, its servo slower. Every step, a tracker moves
its joint reference q_ref by one differential-IK step of the model's timestep and the servo
follows it, torque ``k_p (q_ref − q) + k_v (q̇_ref − q̇)`` (the velocity feed-forward enters as
``ctrl = q_ref + k_v/k_p · q̇_ref``), saturated at τ_max by the engine.

Every figure comes from the engine's state (``data.qpos``, ``data.qvel``, ``data.xpos``).
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field
from typing import Optional

import mujoco
import numpy as np

import windup

from ._model import MODELS

URDF = MODELS / "panda.urdf"
TOOL = "panda_hand_tcp"
JOINTS = [f"panda_joint{i}" for i in range(1, 8)]
#: τ_max (N m), Franka's "Robot and interface specifications".
TORQUE_LIMIT = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
#: q̈_max (rad/s²), same source.
ACCELERATION_LIMIT = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])
#: Joint stiffness k_p (N m/rad): libfranka's default joint impedance (its examples'
#: ``setDefaultBehavior``: 3000, 3000, 3000, 2500, 2500, 2000, 2000).
STIFFNESS = np.array([3000.0, 3000.0, 3000.0, 2500.0, 2500.0, 2000.0, 2000.0])
#: The servo's damping ratio (this project's choice; k_v from the start posture's mass matrix).
DAMPING_RATIO = 1.0
#: The engine's step and the trackers' tick (s): the Panda's 1 kHz control interface.
TIMESTEP = 0.001
#: What the trackers are given of the published limits: the range shrunk by 1 mrad a side and
#: 95 % of the velocity limit, so that the engine's joints (not only the commands) stay inside
#: the published limits despite the servo's tracking error (this project's margins, the same
#: for both trackers).
POSITION_MARGIN = 1e-3
VELOCITY_FRACTION = 0.95
CASES = ["windup", "mink"]


def panda_model(timestep: float = TIMESTEP) -> mujoco.MjModel:
    """The Panda with gravity compensation, torque limits, position servos (damping set by
    ``set_servo_damping``) and an inactive joint lock on the elbow (``jam``)."""
    spec = mujoco.MjSpec.from_file(str(URDF))
    spec.compiler.fusestatic = False  # keep the tool frame a body of its own
    spec.option.timestep = timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    for body in spec.bodies:
        body.gravcomp = 1.0
    for name, tau, kp in zip(JOINTS, TORQUE_LIMIT, STIFFNESS):
        joint = spec.joint(name)
        joint.actgravcomp = True
        joint.actfrclimited = True
        joint.actfrcrange = [-tau, tau]
        spec.add_actuator(
            name=name,
            target=name,
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
            gaintype=mujoco.mjtGain.mjGAIN_FIXED,
            gainprm=[kp] + [0.0] * 9,
            biastype=mujoco.mjtBias.mjBIAS_AFFINE,
            biasprm=[0.0, -kp, 0.0] + [0.0] * 7,
        )
    # A jam is rigid: the lock's time constant is two steps, the stiffest the engine resolves.
    spec.add_equality(
        type=mujoco.mjtEq.mjEQ_JOINT, name1=JOINTS[3], active=False, name="elbow_jam", solref=[2 * timestep, 1.0]
    )
    return spec.compile()


def set_servo_damping(model: mujoco.MjModel, q: np.ndarray) -> np.ndarray:
    """k_v = 2 ζ √(k_p M_ii) with M the joint-space mass matrix at q; returns k_v."""
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_forward(model, data)
    diagonal = np.zeros(model.nv)
    column = np.zeros(model.nv)
    for i in range(model.nv):
        unit = np.zeros(model.nv)
        unit[i] = 1.0
        mujoco.mj_mulM(model, data, column, unit)
        diagonal[i] = column[i]
    kv = 2.0 * DAMPING_RATIO * np.sqrt(STIFFNESS * diagonal)
    model.actuator_biasprm[:, 2] = -kv
    return kv


@dataclass
class Task:
    """A tool-line task: from ``start`` (rad) the tool moves by ``line`` (m, world frame) at
    constant orientation over ``duration`` s (raised-cosine profile), then holds for ``hold`` s;
    ``jam_time`` (s) locks the elbow (joint 4) where it is, in the engine and in the trackers."""

    start: np.ndarray
    line: np.ndarray
    duration: float
    hold: float = 0.5
    jam_time: Optional[float] = None

    def displacement(self, t: float) -> float:
        s = min(max(t / self.duration, 0.0), 1.0)
        return 0.5 * (1.0 - np.cos(np.pi * s))


#: The runs: ``panda-line`` is scenarios/panda-joint-limit.toml's motion (joint 1 starts 5.6°
#: below its 166° stop and reaches it a third of the way along); ``panda-jam`` moves from
#: Franka's ready posture 0.3 m sideways and 0.1 m down, the elbow jamming 0.4 s in.
TASKS = {
    "panda-line": Task(
        start=np.radians([160.428, -44.977, 0.0, -134.989, 0.0, 90.012, 44.977]),
        line=np.array([-0.134, -0.377, 0.0]),
        duration=1.5,
    ),
    "panda-jam": Task(
        start=np.array([0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4]),
        line=np.array([0.0, 0.3, -0.1]),
        duration=1.5,
        jam_time=0.4,
    ),
}


class WindupTracker:
    """windup's ``PoseTracker``: tool position > tool orientation (the prioritised allocator),
    the rest of the freedom toward the start posture, inside the position, velocity and
    acceleration limits, one Gauss–Newton correction per tick."""

    def __init__(self, task: Task, limits: "Limits"):
        arm = windup.SerialArm.from_urdf(URDF, "panda_link0", TOOL)
        self.tracker = windup.PoseTracker(
            arm,
            Q=np.ones(6),
            R=np.full(7, 1e-9),
            method="prioritized",
            refine=1,
            levels=[[0, 1, 2], [3, 4, 5]],
            max_acceleration=ACCELERATION_LIMIT,
            posture=task.start,
            lower=limits.lower,
            upper=limits.upper,
            max_rate=limits.velocity,
        )

    def step(self, q_ref: np.ndarray, target: np.ndarray, dt: float):
        q = self.tracker.step(q_ref, target, dt)
        return q, self.tracker.velocity

    def jam(self, joint: int, value: float) -> None:
        self.tracker.freeze(joint, value)


class MinkTracker:
    """mink on the same model: a frame task on the tool (position and orientation cost 1), a
    posture task (cost 1e-3) toward the start, its configuration limit (the same margin) and
    velocity limit, DAQP, damping 1e-3 (mink's arm examples' value)."""

    def __init__(self, model: mujoco.MjModel, task: Task, limits: "Limits"):
        import mink

        self.mink = mink
        self.model = model
        self.configuration = mink.Configuration(model)
        self.frame = mink.FrameTask(TOOL, "body", position_cost=1.0, orientation_cost=1.0)
        posture = mink.PostureTask(model, cost=1e-3)
        posture.set_target(task.start)
        self.tasks = [self.frame, posture]
        velocity = {name: v for name, v in zip(JOINTS, limits.velocity)}
        self.limits = [
            mink.ConfigurationLimit(model, min_distance_from_limits=POSITION_MARGIN),
            mink.VelocityLimit(model, velocity),
        ]

    def step(self, q_ref: np.ndarray, target: np.ndarray, dt: float):
        mink = self.mink
        self.frame.set_target(mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(target[:3, :3]), target[:3, 3]))
        self.configuration.update(q_ref)
        velocity = mink.solve_ik(self.configuration, self.tasks, dt, solver="daqp", damping=1e-3, limits=self.limits)
        return q_ref + velocity * dt, velocity

    def jam(self, joint: int, value: float) -> None:
        # mink is told as a configuration limit: the joint's range shrunk to its value.
        model = copy.copy(self.model)
        model.jnt_range[joint] = [value - POSITION_MARGIN - 1e-9, value + POSITION_MARGIN + 1e-9]
        self.limits[0] = self.mink.ConfigurationLimit(model, min_distance_from_limits=POSITION_MARGIN)


@dataclass
class Limits:
    """The limits the trackers are given (rad, rad/s): the published ones with the margins."""

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray

    @classmethod
    def of(cls, arm: windup.SerialArm) -> "Limits":
        return cls(arm.lower + POSITION_MARGIN, arm.upper - POSITION_MARGIN, VELOCITY_FRACTION * arm.max_rate)


@dataclass
class ArmRun:
    """One case's record, every row from the engine after its step."""

    case: str
    t: np.ndarray
    tool: np.ndarray  # tool position (m, world), data.xpos
    orientation_error: np.ndarray  # angle (rad) from the tool's start orientation, data.xmat
    tool_target: np.ndarray
    line_start: np.ndarray
    line: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    q_ref: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    velocity_limit: np.ndarray
    tick_seconds: np.ndarray
    jam_time: Optional[float] = None
    extra: dict = field(default_factory=dict)


def run_case(name: str, case: str, duration: Optional[float] = None) -> ArmRun:
    """One tracker on one task; ``duration`` (s) shortens the run."""
    task = TASKS[name]
    model = panda_model()
    set_servo_damping(model, task.start)
    data = mujoco.MjData(model)
    data.qpos[:] = task.start
    mujoco.mj_forward(model, data)
    tool = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, TOOL)
    arm = windup.SerialArm.from_urdf(URDF, "panda_link0", TOOL)
    start_pose = arm.forward(task.start)
    if not np.allclose(start_pose[:3, 3], data.xpos[tool], atol=1e-9):
        raise RuntimeError("the URDF chain and the engine disagree on the tool's position")
    velocity_limit = arm.max_rate
    limits = Limits.of(arm)
    tracker = WindupTracker(task, limits) if case == "windup" else MinkTracker(model, task, limits)
    kp = STIFFNESS
    kv = -model.actuator_biasprm[:, 2]
    dt = model.opt.timestep
    steps = int(round((duration or task.duration + task.hold) / dt))
    jam_step = None if task.jam_time is None else int(round(task.jam_time / dt))
    jam_eq = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_EQUALITY, "elbow_jam")
    q_ref = task.start.copy()
    rec = {k: [] for k in ("t", "tool", "tilt", "target", "qpos", "qvel", "q_ref", "tick")}
    start_rotation = start_pose[:3, :3]
    for k in range(steps):
        if k == jam_step:
            value = float(data.qpos[3])
            model.eq_data[jam_eq, 0] = value
            model.eq_data[jam_eq, 1:] = 0.0
            data.eq_active[jam_eq] = 1
            q_ref[3] = value
            tracker.jam(3, value)
        t_next = (k + 1) * dt
        target = start_pose.copy()
        target[:3, 3] += task.displacement(t_next) * task.line
        began = time.perf_counter()
        q_ref, v_ref = tracker.step(q_ref, target, dt)
        rec["tick"].append(time.perf_counter() - began)
        data.ctrl[:] = q_ref + kv / kp * v_ref
        mujoco.mj_step(model, data)
        rec["t"].append(data.time)
        rec["tool"].append(data.xpos[tool].copy())
        cos = 0.5 * (np.trace(start_rotation.T @ data.xmat[tool].reshape(3, 3)) - 1.0)
        rec["tilt"].append(np.arccos(np.clip(cos, -1.0, 1.0)))
        rec["target"].append(target[:3, 3].copy())
        rec["qpos"].append(data.qpos.copy())
        rec["qvel"].append(data.qvel.copy())
        rec["q_ref"].append(q_ref.copy())
    return ArmRun(
        case=case,
        t=np.array(rec["t"]),
        tool=np.array(rec["tool"]),
        orientation_error=np.array(rec["tilt"]),
        tool_target=np.array(rec["target"]),
        line_start=start_pose[:3, 3].copy(),
        line=task.line.copy(),
        qpos=np.array(rec["qpos"]),
        qvel=np.array(rec["qvel"]),
        q_ref=np.array(rec["q_ref"]),
        lower=arm.lower,
        upper=arm.upper,
        velocity_limit=velocity_limit,
        tick_seconds=np.array(rec["tick"]),
        jam_time=task.jam_time,
    )


def distance_to_line(run: ArmRun) -> np.ndarray:
    """The tool's distance (m) from the segment it is to travel."""
    d = run.line
    s = np.clip((run.tool - run.line_start) @ d / (d @ d), 0.0, 1.0)
    return np.linalg.norm(run.tool - run.line_start - np.outer(s, d), axis=1)


def metrics(run: ArmRun) -> dict:
    off_line = distance_to_line(run)
    lag = np.linalg.norm(run.tool - run.tool_target, axis=1)
    over = np.maximum(run.qpos - run.upper, run.lower - run.qpos).max(axis=0)
    fast = (np.abs(run.qvel) - run.velocity_limit).max(axis=0)
    # The engine's joint accelerations against q̈_max, by differences of data.qvel.
    accel = np.abs(np.diff(run.qvel, axis=0)) / (run.t[1] - run.t[0])
    # On the stop: within twice the trackers' margin of the published limit.
    on_stop = run.qpos[:, 0] >= run.upper[0] - 2 * POSITION_MARGIN
    return {
        "case": run.case,
        "max_distance_to_line_m": float(off_line.max()),
        "max_distance_to_line_on_stop_m": float(off_line[on_stop].max()) if on_stop.any() else None,
        "max_distance_to_target_m": float(lag.max()),
        "final_distance_to_target_m": float(lag[-1]),
        "max_orientation_error_deg": float(np.degrees(run.orientation_error.max())),
        "final_orientation_error_deg": float(np.degrees(run.orientation_error[-1])),
        "time_on_joint1_stop_s": float(on_stop.sum() * (run.t[1] - run.t[0])),
        "max_position_limit_excess_rad": float(over.max()),
        "max_velocity_limit_excess_rad_s": float(fast.max()),
        "max_acceleration_over_limit": float((accel / ACCELERATION_LIMIT).max()),
        "median_tick_us": float(np.median(run.tick_seconds) * 1e6),
        "p99_tick_us": float(np.percentile(run.tick_seconds, 99) * 1e6),
    }


def write_csv(run: ArmRun, path) -> None:
    """``t,tool_x,tool_y,tool_z,q1..q7,dq1..dq7``: the engine's state after every step."""
    header = ",".join(["t", "tool_x", "tool_y", "tool_z"] + [f"q{i}" for i in range(1, 8)] + [f"dq{i}" for i in range(1, 8)])
    np.savetxt(path, np.column_stack([run.t, run.tool, run.qpos, run.qvel]), delimiter=",", header=header, comments="", fmt="%.9g")


def figure(name: str, runs: list, path) -> None:
    """The tool's path against the line (top view), its distance from the line, each joint
    against its range and its velocity against its limit (fraction of the published limit)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(12, 8))
    ax = axes[0, 0]
    r0 = runs[0]
    end = r0.line_start + r0.line
    ax.plot([r0.line_start[0], end[0]], [r0.line_start[1], end[1]], "k--", lw=1, label="line")
    for run in runs:
        ax.plot(run.tool[:, 0], run.tool[:, 1], label=run.case)
    ax.set_xlabel("tool x (m)")
    ax.set_ylabel("tool y (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=8)
    ax.set_title("tool path, top view (engine)")
    ax = axes[0, 1]
    for run in runs:
        ax.plot(run.t, np.maximum(distance_to_line(run), 1e-7) * 1e3, label=run.case)
    ax.set_yscale("log")
    ax.set_ylabel("distance from the line (mm)")
    ax.set_xlabel("time (s)")
    ax.legend(fontsize=8)
    for col, (ax, label) in enumerate(zip(axes[1], ["position in its range", "|velocity| / limit"])):
        for run, style in zip(runs, ["-", ":"]):
            if col == 0:
                y = (run.qpos - run.lower) / (run.upper - run.lower)
            else:
                y = np.abs(run.qvel) / run.velocity_limit
            for j in range(y.shape[1]):
                ax.plot(run.t, y[:, j], style, lw=0.9, color=f"C{j}", label=f"q{j + 1} {run.case}" if col == 0 else None)
        ax.axhline(1.0, color="k", lw=0.8)
        if col == 0:
            ax.axhline(0.0, color="k", lw=0.8)
            ax.legend(fontsize=6, ncol=2)
        ax.set_ylabel(label + " (solid windup, dotted mink)")
        ax.set_xlabel("time (s)")
    for ax in axes.flat[1:]:
        if r0.jam_time is not None:
            ax.axvline(r0.jam_time, color="r", lw=0.8, alpha=0.6)
    fig.suptitle(f"{name}: the Panda in MuJoCo" + ("" if r0.jam_time is None else f", elbow jams at {r0.jam_time} s (red)"))
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def summary(name: str, runs: list, duration: Optional[float]) -> dict:
    task = TASKS[name]
    arm = windup.SerialArm.from_urdf(URDF, "panda_link0", TOOL)
    given = Limits.of(arm)
    return {
        "run": name,
        "model": "panda.urdf (windup.mujoco models) + gravity compensation, torque limits, position servos",
        "timestep_s": TIMESTEP,
        "duration_s": duration or task.duration + task.hold,
        "line_m": task.line.tolist(),
        "start_rad": task.start.tolist(),
        "jam": None if task.jam_time is None else {"joint": 4, "time_s": task.jam_time},
        "limits": {
            "position_rad": [arm.lower.tolist(), arm.upper.tolist()],
            "velocity_rad_s": arm.max_rate.tolist(),
            "acceleration_rad_s2": ACCELERATION_LIMIT.tolist(),
            "torque_Nm": TORQUE_LIMIT.tolist(),
            "given_to_trackers": {
                "position_rad": [given.lower.tolist(), given.upper.tolist()],
                "velocity_rad_s": given.velocity.tolist(),
            },
        },
        "servo": {"stiffness_Nm_per_rad": STIFFNESS.tolist(), "damping_ratio": DAMPING_RATIO},
        "cases": [metrics(r) for r in runs],
    }
