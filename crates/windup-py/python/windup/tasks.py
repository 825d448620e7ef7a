"""Task-priority tracking of an arm: frame and posture tasks in priority levels, solved each tick
by the exact prioritised allocator inside hard position, velocity and acceleration limits.

A tick from joint values q (rad; metres for prismatic joints) over ``dt`` seconds:

1. the admissible box of the step Δq from the position range, the velocity limit and, when
   given, the acceleration limit (with the previous tick's velocity);
2. every task's rows and error: a ``FrameTask`` the 6 rows of its frame's Jacobian (the URDF
   base frame: x, y, z in m, rotation x, y, z in rad) weighted per axis, its error the pose
   error to its target; a ``PostureTask`` one row per joint toward a preferred q;
3. the lexicographic optimum over the box: level 0 as well as the box allows, then level 1
   without giving up any of level 0, and so on; ``refine`` Gauss–Newton corrections
   re-linearise at the new point and solve again inside what is left of the box.

Each step returns a ``TaskStep``: the next q, the velocity, the allocator's status, the held
joints and their sides, each task's error before and after, and the first level the limits
limited. Every command is inside the box by construction (not clamped afterwards).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Sequence, Union

import numpy as np

from ._windup import (
    AccelerationLimiter,
    Allocator,
    FrozenLimiter,
    PositionLimiter,
    RateLimiter,
    SerialArm,
    admissible_box,
)

__all__ = ["FrameTask", "PostureTask", "TaskStep", "TaskTracker"]


@dataclass
class FrameTask:
    """Bring a frame of the arm to a pose.

    ``chain`` is the chain from the tracker's base to the task's frame (any link: build it with
    ``SerialArm.from_urdf(path, base, link)``); its joints are the tracker's first
    ``chain.dof`` joints. ``target`` is a 4 × 4 pose in the base frame (metres). ``weight``: one
    per axis (x, y, z, rotation x, y, z), 0 leaves that axis free; ``position_only()`` and
    ``orientation_only()`` build the usual ones.
    """

    chain: SerialArm
    target: np.ndarray
    weight: Sequence[float] = (1.0, 1.0, 1.0, 1.0, 1.0, 1.0)
    name: str = "frame"

    @classmethod
    def position_only(cls, chain: SerialArm, target: np.ndarray, weight: float = 1.0, name: str = "position"):
        return cls(chain, target, (weight,) * 3 + (0.0,) * 3, name)

    @classmethod
    def orientation_only(cls, chain: SerialArm, target: np.ndarray, weight: float = 1.0, name: str = "orientation"):
        return cls(chain, target, (0.0,) * 3 + (weight,) * 3, name)


@dataclass
class PostureTask:
    """Bring the joints toward ``q`` (rad), each row weighted by ``weight`` (one or per joint)."""

    q: np.ndarray
    weight: Union[float, Sequence[float]] = 1.0
    name: str = "posture"


@dataclass
class TaskError:
    """A task's error: for a frame task position (m) and orientation (rad) norms over its
    weighted axes, for a posture task the norm of q − q_preferred (rad) in both."""

    name: str
    level: int
    position: float
    orientation: float


@dataclass
class TaskStep:
    """What a tick did."""

    q: np.ndarray
    velocity: np.ndarray
    status: str
    held: list
    sides: list
    first_limited: Optional[int]
    before: list = field(default_factory=list)
    after: list = field(default_factory=list)


Task = Union[FrameTask, PostureTask]


class TaskTracker:
    """Tracks ``levels`` (a list of lists of tasks, highest priority first) on ``arm``.

    Limits: ``lower``/``upper`` (rad; default the arm's), ``max_rate`` (rad/s; default the
    arm's), ``max_acceleration`` (rad/s², optional); ``damping`` the weight on ‖Δq‖² that
    decides what no task asks for; ``refine`` Gauss–Newton corrections per tick (0–20).
    """

    def __init__(
        self,
        arm: SerialArm,
        levels: Sequence[Sequence[Task]],
        *,
        lower: Optional[Sequence[float]] = None,
        upper: Optional[Sequence[float]] = None,
        max_rate: Optional[Sequence[float]] = None,
        max_acceleration: Optional[Sequence[float]] = None,
        damping: float = 1e-9,
        refine: int = 2,
    ):
        if not levels or any(len(level) == 0 for level in levels):
            raise ValueError("levels must be a non-empty list of non-empty lists of tasks")
        if not (isinstance(refine, int) and 0 <= refine <= 20):
            raise ValueError(f"refine = {refine!r} must be an integer from 0 to 20")
        if not (np.isfinite(damping) and damping > 0):
            raise ValueError(f"damping = {damping!r} must be finite and > 0")
        self.arm = arm
        self.levels = [list(level) for level in levels]
        n = arm.dof
        self.n = n
        lo = np.asarray(arm.lower if lower is None else lower, dtype=float)
        hi = np.asarray(arm.upper if upper is None else upper, dtype=float)
        rate = np.asarray(arm.max_rate if max_rate is None else max_rate, dtype=float)
        for name, v in (("lower", lo), ("upper", hi), ("max_rate", rate)):
            if v.shape != (n,):
                raise ValueError(f"{name} has shape {v.shape}, expected ({n},) (one per joint)")
        self.lower, self.upper = lo, hi
        self.limiters = [PositionLimiter(lo, hi), RateLimiter(rate)]
        # Frozen joints' limiters by joint, added to the others each tick.
        self.frozen = {}
        if max_acceleration is not None:
            acc = np.asarray(max_acceleration, dtype=float)
            if acc.shape != (n,):
                raise ValueError(f"max_acceleration has shape {acc.shape}, expected ({n},)")
            self.limiters.append(AccelerationLimiter(acc, lo, hi))
        self.refine = refine
        # Rows of every task, level by level: (task, level, axes) with their weights.
        self.rows = []
        weights, level_rows = [], []
        for k, level in enumerate(self.levels):
            rows_k = []
            for task in level:
                if isinstance(task, FrameTask):
                    w = np.asarray(task.weight, dtype=float)
                    if w.shape != (6,) or np.any(w < 0) or not np.all(np.isfinite(w)):
                        raise ValueError(f"task {task.name!r}: weight must be 6 finite values >= 0")
                    if task.chain.dof > n:
                        raise ValueError(f"task {task.name!r}: its chain has {task.chain.dof} joints, the arm {n}")
                    if task.chain.jacobian_frame != "base":
                        raise ValueError(f"task {task.name!r}: frame tasks need a URDF chain (base-frame Jacobian)")
                    axes = [a for a in range(6) if w[a] > 0]
                    wr = w[axes]
                else:
                    w = np.broadcast_to(np.asarray(task.weight, dtype=float), (n,))
                    if np.any(w < 0) or not np.all(np.isfinite(w)) or np.asarray(task.q).shape != (n,):
                        raise ValueError(f"task {task.name!r}: q must have {n} entries and weight be >= 0")
                    axes = [a for a in range(n) if w[a] > 0]
                    wr = w[axes]
                if not axes:
                    raise ValueError(f"task {task.name!r} weighs no axis")
                start = sum(len(r[2]) for r in self.rows)
                self.rows.append((task, k, axes))
                rows_k.extend(range(start, start + len(axes)))
                weights.extend(wr)
            level_rows.append(rows_k)
        self.m = len(weights)
        self.level_of_row = np.array([k for k, rows in enumerate(level_rows) for _ in rows])
        self.allocator = Allocator(
            Q=np.asarray(weights), R=np.full(n, damping), method="prioritized", levels=level_rows
        )
        # For the corrections: the first j levels alone, j = 1 … L.
        self.prefix = []
        for j in range(1, len(level_rows) + 1):
            count = sum(len(r) for r in level_rows[:j])
            self.prefix.append(
                Allocator(Q=np.asarray(weights[:count]), R=np.full(n, damping), method="prioritized", levels=level_rows[:j])
            )
        self.velocity = np.zeros(n)

    def _stack(self, q: np.ndarray):
        """J (m × n) and the error e (m) of every task's rows at q, and each task's error."""
        J = np.zeros((self.m, self.n))
        e = np.zeros(self.m)
        errors = []
        r = 0
        # Tasks on one chain (position and orientation of a frame) share its kinematics.
        kinematics = {}
        for task, k, axes in self.rows:
            if isinstance(task, FrameTask):
                d = task.chain.dof
                qc = q[:d]
                if id(task.chain) not in kinematics:
                    kinematics[id(task.chain)] = (task.chain.forward(qc), task.chain.jacobian(qc))
                pose, jac = kinematics[id(task.chain)]
                err = task.chain.output_error(task.target, pose)
                J[r : r + len(axes), :d] = jac[axes]
                e[r : r + len(axes)] = err[axes]
                pos = [a for a in axes if a < 3]
                rot = [a for a in axes if a >= 3]
                errors.append(TaskError(task.name, k, float(np.linalg.norm(err[pos])), float(np.linalg.norm(err[rot]))))
            else:
                diff = np.asarray(task.q, dtype=float) - q
                J[r : r + len(axes)] = np.eye(self.n)[axes]
                e[r : r + len(axes)] = diff[axes]
                norm = float(np.linalg.norm(diff[axes]))
                errors.append(TaskError(task.name, k, norm, norm))
            r += len(axes)
        return J, e, errors

    def step(self, q: Sequence[float], dt: float) -> TaskStep:
        """One tick from ``q`` (rad) over ``dt`` seconds."""
        q = np.asarray(q, dtype=float)
        if q.shape != (self.n,) or not np.all(np.isfinite(q)):
            raise ValueError(f"q must be {self.n} finite joint values, got {q!r}")
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt = {dt!r} must be finite and > 0 (seconds)")
        lo, hi = admissible_box(self.limiters + list(self.frozen.values()), q, previous_velocity=self.velocity, dt=dt)
        step_lo, step_hi = lo - q, hi - q
        dq = np.zeros(self.n)
        J, e, before = self._stack(q)
        first = self.allocator.allocate(J, target=e, preferred=np.zeros(self.n), lower=step_lo, upper=step_hi)
        dq = first.command.copy()
        J, e, after = self._stack(q + dq)
        # The corrections remove the linearisation's error of the levels the box let through,
        # and only theirs (the least change that does): re-deciding the limited level and those
        # below it at every correction moves the arm along their trade-off and undoes the
        # levels above.
        met = max(first.first_limited if first.first_limited is not None else len(self.levels), 1)
        rows = self.level_of_row < met
        for _ in range(self.refine):
            if np.max(np.abs(e[rows])) <= 1e-14:
                break  # the levels met are met to round-off: a correction would change nothing
            a = self.prefix[met - 1].allocate(
                J[rows], target=e[rows], preferred=np.zeros(self.n), lower=step_lo - dq, upper=step_hi - dq
            )
            dq = dq + a.command
            J, e, after = self._stack(q + dq)
        self.velocity = dq / dt
        return TaskStep(
            q=q + dq,
            velocity=self.velocity.copy(),
            status=first.status,
            held=list(first.saturated),
            sides=list(first.sides),
            first_limited=first.first_limited,
            before=before,
            after=after,
        )

    def freeze(self, joint: int, value: float) -> None:
        """Hold ``joint`` at ``value`` (joint units: rad, m for a prismatic joint) from the next
        tick on: a jammed or failed joint. ``value`` must lie in the joint's range. Its velocity
        is taken as 0 (a jammed joint has stopped), so the acceleration limit does not ask it to
        slow down first; the step pins it there (pass a ``q`` at ``value``). ``unfreeze``
        frees it; ``reset`` frees every joint."""
        if isinstance(joint, bool) or not (isinstance(joint, (int, np.integer)) and 0 <= joint < self.n):
            raise ValueError(f"joint = {joint!r} must be an index from 0 to {self.n - 1}")
        lo, hi = self.lower[joint], self.upper[joint]
        if not (np.isfinite(value) and lo <= value <= hi):
            raise ValueError(f"value = {value!r} must be finite and in joint {joint}'s range [{lo}, {hi}]")
        self.frozen[int(joint)] = FrozenLimiter(int(joint), 0.0, float(value))
        self.velocity[joint] = 0.0

    def unfreeze(self, joint: int) -> None:
        """Free a joint ``freeze`` held (nothing if it was not frozen)."""
        self.frozen.pop(int(joint), None)

    def reset(self) -> None:
        """Start a new run: the previous velocity back to 0, the allocator's warm start
        forgotten, no joint frozen."""
        self.velocity = np.zeros(self.n)
        self.frozen.clear()
        self.allocator.reset()
        for a in self.prefix:
            a.reset()
