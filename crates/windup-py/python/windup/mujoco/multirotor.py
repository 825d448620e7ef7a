"""A multirotor in MuJoCo flown by windup's allocators: a geometric SE(3) controller (Lee, Leok
and McClamroch, "Geometric tracking control of a quadrotor UAV on SE(3)", CDC 2010) produces the
wrench setpoint, an allocator turns it into motor thrusts inside this tick's box (range, slew, a
dead motor), first-order motor lags turn commands into thrusts, and MuJoCo integrates.

Every number reported comes from the engine's state (``data.qpos``, ``data.qvel``), never from the
allocator's report.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Optional

import mujoco
import numpy as np

import windup

from ._model import Rotors, custom_numeric, load, rotor_effectiveness

# The four rows the allocators see: τx, τy, τz, thrust (body z).
ROLL, PITCH, YAW, THRUST = 0, 1, 2, 3
#: Priority levels of the prioritised case: [roll, pitch] > [thrust] > [yaw].
LEVELS = [[ROLL, PITCH], [THRUST], [YAW]]
#: The allocation cases, in the order runs report them.
CASES = ["clip", "px4-desaturation", "active-set", "prioritized", "reduced-attitude"]
E3 = np.array([0.0, 0.0, 1.0])


@dataclass
class Gains:
    """Lee et al.'s k_x, k_v (per unit mass) and k_R, k_Ω (per unit inertia, per axis)."""

    position: float = 4.0  # (2 rad/s)²
    velocity: float = 3.6  # 2·0.9·2 rad/s
    attitude: np.ndarray = field(default_factory=lambda: np.array([225.0, 225.0, 25.0]))  # 15, 15, 5 rad/s
    rate: np.ndarray = field(default_factory=lambda: np.array([24.0, 24.0, 8.0]))  # ζ = 0.8
    max_tilt: float = np.radians(30.0)
    #: k_x and k_v along z when they differ from the horizontal ones (None: the same).
    vertical_position: Optional[float] = None
    vertical_velocity: Optional[float] = None


def _vee(m: np.ndarray) -> np.ndarray:
    return np.array([m[2, 1], m[0, 2], m[1, 0]])


def _rotation(quat: np.ndarray) -> np.ndarray:
    out = np.zeros(9)
    mujoco.mju_quat2Mat(out, quat)
    return out.reshape(3, 3)


def force_setpoint(x, v, x_d, mass, gains: Gains, g=9.81) -> np.ndarray:
    """Lee's F_d = −k_x e_x − k_v e_v + m g e3 (z up; m, s, N), its tilt capped at ``max_tilt``.
    Its vertical part is kept at a tenth of the weight or more: the rotors cannot push down, and
    the direction the attitude law steers toward must stay above the horizon for the cap to
    hold."""
    kx = np.full(3, gains.position)
    kv = np.full(3, gains.velocity)
    if gains.vertical_position is not None:
        kx[2] = gains.vertical_position
    if gains.vertical_velocity is not None:
        kv[2] = gains.vertical_velocity
    f = mass * (-kx * (x - x_d) - kv * v + g * E3)
    f[2] = max(f[2], 0.1 * mass * g)
    horizontal = np.hypot(f[0], f[1])
    cap = f[2] * np.tan(gains.max_tilt)
    if horizontal > cap:
        f[:2] *= cap / horizontal
    return f


def se3_wrench(R, omega, f_d, yaw_d, inertia, gains: Gains) -> np.ndarray:
    """Lee et al.'s attitude law: (M, f) with M = −k_R e_R − k_Ω e_Ω + Ω × JΩ, f = F_d·R e3."""
    b3d = f_d / np.linalg.norm(f_d)
    b1c = np.array([np.cos(yaw_d), np.sin(yaw_d), 0.0])
    b2d = np.cross(b3d, b1c)
    b2d /= np.linalg.norm(b2d)
    R_d = np.column_stack([np.cross(b2d, b3d), b2d, b3d])
    e_R = 0.5 * _vee(R_d.T @ R - R.T @ R_d)
    moment = inertia * (-gains.attitude * e_R - gains.rate * omega) + np.cross(omega, inertia * omega)
    return np.array([*moment, f_d @ R[:, 2]])


def _drag_torque(xy: np.ndarray, omega: np.ndarray, f: np.ndarray, kf: float, drag: float) -> np.ndarray:
    """The Gazebo rotor drag's torque about the CoM (body frame) from rotation alone: each rotor
    at (x, y, 0) (rows of ``xy``) moving at Ω × r across its axis pushes back with
    −|ω_rotor|·c·v⊥."""
    tau = np.zeros(3)
    for k, (x, y) in enumerate(xy):
        r = np.array([x, y, 0.0])
        vel = np.cross(omega, r)
        vel[2] = 0.0
        tau += np.cross(r, -np.sqrt(max(f[k], 0.0) / kf) * drag * vel)
    return tau


@dataclass
class ReducedAttitude:
    """Reduced-attitude control of a quad that has lost a rotor, after Mueller and D'Andrea (ICRA
    2014): an axis a, fixed in the body at a given spin rate, is steered along the desired force
    F_d and the spin about it is given up. At their relaxed hover a is n̄, the body spins at ω̄ about it, and the gyroscopic
    torque ω̄²·n̄ × Jn̄ balances what the three rotors cannot cancel; without spin no such balance
    exists, so a moves from body z to n̄ as the measured spin r = Ω·n̄ builds up,
    a ∝ (1 − s)·e3 + s·n̄ with s = clip(r / ω̄, 0, 1)^``schedule``.

    The law inverts the rigid-body equations at the measured rate (not a linearisation about
    one point): the rate across a that turns a toward ñ = Rᵀ F_d/|F_d| is Ω_d = k_a·(a × ñ); the
    angular acceleration across a is α = k_Ω·(Ω_d − Ω⊥) + k_a·(a × ñ̇) with ñ̇ = −Ω × ñ (ñ's turn
    in the body frame; a's own drift with the schedule and F_d's change are not fed forward),
    and the torque τ = Jα + Ω × JΩ − τ_drag(Ω, f), the rotor drag's torque at the thrusts f the
    motors are estimated to give. The rows the allocator gets are the torque across a (two), the
    torque along a and the thrust; [across a, thrust] > [along a]: with three rotors the first
    level fixes every thrust, so the spin gets what is left. (What the along-a row misses turns
    partly into acceleration across a, J not being isotropic; rows of acceleration, J⁻¹ applied,
    were measured to fly the same.)"""

    axis: np.ndarray
    spin: float
    inertia: np.ndarray
    xy: np.ndarray
    kf: float
    drag: float
    attitude: float = 8.0  # k_a, 1/s
    rate: float = 20.0  # k_Ω, 1/s
    schedule: float = 0.25

    #: The levels of the rows `wrench` returns (across a ×2, along a, thrust).
    LEVELS = [[0, 1, 3], [2]]

    @staticmethod
    def position_gains(gains: Gains) -> Gains:
        """The position loop after the loss: the altitude first. Tilt asked of the thrust
        direction capped at 5° (the spin-up has no thrust to spare for it) and z stiffer, k_x =
        16 /s², k_v = 14.4 /s (4 rad/s, ζ = 1.8), to win back what the spin-up loses."""
        return replace(gains, max_tilt=np.radians(5.0), vertical_position=16.0, vertical_velocity=14.4)

    @classmethod
    def design(cls, rotors: Rotors, inertia, relaxed, kf: float, drag: float, **gains) -> "ReducedAttitude":
        """From the relaxed hover (n̄, ω̄, thrusts) of `relaxed_hover`."""
        axis, spin, _ = relaxed
        return cls(axis=np.asarray(axis, dtype=float), spin=float(spin), inertia=np.asarray(inertia, dtype=float),
                   xy=_rotor_positions(rotors), kf=kf, drag=drag, **gains)

    def primary_axis(self, omega) -> np.ndarray:
        """a for the measured body rate (rad/s)."""
        s = np.clip((omega @ self.axis) / self.spin, 0.0, 1.0) ** self.schedule
        a = (1.0 - s) * E3 + s * self.axis
        return a / np.linalg.norm(a)

    def wrench(self, R, omega, f_d, thrusts, rows4) -> tuple[np.ndarray, np.ndarray]:
        """(J, target): the rows (across a, across a, along a, thrust) of the effectiveness
        ``rows4`` (τx, τy, τz, thrust) and their targets (N m, N); ``thrusts`` the motors'
        estimated thrusts (N). The thrust puts |F_d| along F_d: the rotors push along body z,
        at ñ_z to it."""
        a = self.primary_axis(omega)
        n = R.T @ (f_d / np.linalg.norm(f_d))
        across = omega - (omega @ a) * a
        turn = self.attitude * np.cross(a, n)
        alpha = self.rate * (turn - across) + self.attitude * np.cross(a, -np.cross(omega, n))
        drag = _drag_torque(self.xy, omega, thrusts, self.kf, self.drag)
        tau = self.inertia * alpha + np.cross(omega, self.inertia * omega) - drag
        e1 = np.cross([0.0, 1.0, 0.0], a)
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(a, e1)
        basis = np.vstack([e1, e2, a])
        J = np.vstack([basis @ rows4[:3], rows4[3]])
        return J, np.array([*(basis @ tau), np.linalg.norm(f_d) / max(n[2], 0.3)])


class Motors:
    """First-order lags with different rising and falling time constants (the Gazebo motor
    model's timeConstantUp/Down), applied to thrust; a dead motor gives nothing."""

    def __init__(self, tau_up: float, tau_down: float, dt: float, initial: np.ndarray):
        self.up = 1.0 - np.exp(-dt / tau_up)
        self.down = 1.0 - np.exp(-dt / tau_down)
        self.thrust = np.array(initial, dtype=float)

    def step(self, command: np.ndarray, dead: np.ndarray) -> np.ndarray:
        rate = np.where(command > self.thrust, self.up, self.down)
        self.thrust += rate * (command - self.thrust)
        self.thrust[dead] = 0.0
        return self.thrust


def rotor_drag(model, data, rotors: Rotors, thrust: np.ndarray, kf: float, coefficient: float):
    """The Gazebo motor model's rotor drag, −|ω_rotor|·c·v⊥ at each rotor (v⊥ the rotor's
    velocity across its axis), as a force and torque about the CoM in world coordinates. It is
    what bounds the spin after a motor loss: no other yaw damping exists in the model."""
    body = rotors.body
    R = data.xmat[body].reshape(3, 3)
    com = data.xipos[body]
    v = data.qvel[0:3]
    w = R @ data.qvel[3:6]
    force = np.zeros(3)
    torque = np.zeros(3)
    for k, a in enumerate(rotors.actuators):
        site = model.actuator_trnid[a, 0]
        r = data.site_xpos[site] - com
        axis = data.site_xmat[site].reshape(3, 3)[:, 2]
        vel = v + np.cross(w, r)
        across = vel - (vel @ axis) * axis
        f = -np.sqrt(max(thrust[k], 0.0) / kf) * coefficient * across
        force += f
        torque += np.cross(r, f)
    return force, torque


@dataclass
class Run:
    """One case's record: the engine's state each step and the commands."""

    case: str
    t: np.ndarray
    qpos: np.ndarray
    command: np.ndarray
    thrust: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    setpoint: np.ndarray
    fail_time: float
    dead: int
    range_lower: np.ndarray
    range_upper: np.ndarray
    slew: float
    dt: float
    status: str = "ok"


class Allocation:
    """The allocation cases behind one interface: command from a wrench demand and the box."""

    def __init__(self, case: str, rotors: Rotors, Q: np.ndarray, R: np.ndarray):
        self.case = case
        self.rotors = rotors
        self.J = rotors.rows4()
        self.Q, self.R = Q, R
        if case == "clip":
            self.allocator = None
        elif case == "px4-desaturation":
            self.allocator = windup.Allocator(np.ones(6), np.ones(rotors.n), "px4-desaturation")
        elif case == "active-set":
            self.allocator = windup.Allocator(Q, R, "active-set")
        elif case == "prioritized":
            self.allocator = windup.Allocator(Q, R, "prioritized", levels=LEVELS)
        elif case == "reduced-attitude":
            # The prioritised case's allocator until the loss, then one on the reduced rows.
            self.allocator = windup.Allocator(Q, R, "prioritized", levels=LEVELS)
            self.after_loss = windup.Allocator(Q, R, "prioritized", levels=ReducedAttitude.LEVELS)
        else:
            raise ValueError(f"unknown case {case!r}; cases: {CASES}")

    def __call__(self, demand, previous, lower, upper, dead_mask, J=None):
        """``J`` replaces the effectiveness's rows (the reduced-attitude rows after the loss)."""
        if self.case == "clip":
            # The healthy mix with the dead motor's column removed, then clipped to the box.
            J = self.J.copy()
            J[:, dead_mask] = 0.0
            return np.clip(np.linalg.pinv(J) @ demand, lower, upper)
        if self.case == "px4-desaturation":
            # PX4 mixes within the motors' range (a dead motor pinned at 0), then its output
            # stage applies the slew limit: so the range goes in and the slew box is clipped after.
            lo = self.rotors.lower.copy()
            hi = self.rotors.upper.copy()
            lo[dead_mask] = hi[dead_mask] = 0.0
            wrench = np.array([demand[0], -demand[1], -demand[2], 0.0, 0.0, -demand[3]])
            a = self.allocator.allocate(self.rotors.rows_px4(), target=wrench,
                                        preferred=np.zeros(self.rotors.n), lower=lo, upper=hi)
            return np.clip(a.command, lower, upper)
        allocator = self.allocator if J is None else self.after_loss
        J = self.J if J is None else J
        a = allocator.allocate(J, target=demand, preferred=previous, lower=lower, upper=upper)
        return a.command


def _rotor_positions(rotors: Rotors) -> np.ndarray:
    """Each rotor's (x, y) about the CoM, back from its column (τx = y·f, τy = −x·f)."""
    J = rotors.rows4()
    return np.column_stack([-J[PITCH], J[ROLL]])


def _steady_residual(p, rotors: Rotors, inertia, mass, g, f, side, kf, drag):
    """Relaxed-hover residual: (Ω×JΩ − τ_rotors − τ_drag, Σf·n_z − m g) at Ω = ω̄ n."""
    fs, nx, ny, spin = p
    f = f.copy()
    f[side] = fs
    nz = np.sqrt(max(1.0 - nx * nx - ny * ny, 1e-9))
    axis = np.array([nx, ny, nz])
    omega = spin * axis
    tau = rotors.rows4()[:3] @ f + _drag_torque(_rotor_positions(rotors), omega, f, kf, drag)
    gyro = np.cross(omega, inertia * omega)
    return np.array([*(gyro - tau), f.sum() * nz - mass * g])


def relaxed_hover(rotors: Rotors, inertia, mass, dead: int, kf: float, drag: float, g=9.81):
    """Mueller and D'Andrea's relaxed hover after losing motor ``dead`` of a quad: constant
    thrusts, the body spinning at ω̄ about a body-fixed axis n held vertical, so that the steady
    gyroscopic torque ω̄² n × Jn balances what the three rotors cannot cancel, and the mean lift
    Σf·n_z carries the weight. The two rotors beside the dead one get equal thrust (a choice);
    the rotor opposite is scanned and the solution with the lowest largest thrust kept (the most
    margin for control). Newton's method on the four steady equations; the drag torque is the
    Gazebo rotor model's (the only yaw damping in the model). Returns (n, ω̄, thrusts)."""
    if rotors.n != 4:
        raise ValueError("the relaxed hover here is for a quad")
    xy = _rotor_positions(rotors)
    far = int(np.argmax(np.linalg.norm(xy - xy[dead], axis=1)))
    side = [k for k in range(4) if k not in (dead, far)]
    best = None
    for share in np.linspace(0.02, 0.9, 45):
        f = np.zeros(4)
        f[far] = share * rotors.upper[far]
        # Start: side rotors share the weight, n = body z, spinning the way the side rotors' yaw
        # moment turns the body.
        p = np.array([0.5 * mass * g, 0.0, 0.0, 10.0 * np.sign(rotors.yaw_moment[side[0]])])
        for _ in range(60):
            r0 = _steady_residual(p, rotors, inertia, mass, g, f, side, kf, drag)
            if np.linalg.norm(r0) < 1e-10:
                break
            jac = np.empty((4, 4))
            for i in range(4):
                d = np.zeros(4)
                d[i] = 1e-7 * max(1.0, abs(p[i]))
                jac[:, i] = (_steady_residual(p + d, rotors, inertia, mass, g, f, side, kf, drag) - r0) / d[i]
            p = p - np.linalg.lstsq(jac, r0, rcond=None)[0]
        if np.linalg.norm(_steady_residual(p, rotors, inertia, mass, g, f, side, kf, drag)) > 1e-8:
            continue
        f[side] = p[0]
        if np.any(f > rotors.upper) or np.any(f < 0.0) or p[1] ** 2 + p[2] ** 2 >= 1.0:
            continue
        axis = np.array([p[1], p[2], np.sqrt(1.0 - p[1] ** 2 - p[2] ** 2)])
        if best is None or f.max() < best[2].max():
            best = (axis, float(p[3]), f.copy())
    if best is None:
        raise ValueError("no relaxed hover inside the motors' range")
    return best


def fly(
    vehicle: str,
    case: str,
    *,
    duration: float,
    fail_time: float,
    dead: int = 0,
    setpoint=(0.0, 0.0, 2.0),
    yaw_setpoint: float = 0.0,
    gains: Optional[Gains] = None,
    Q=None,
    R=None,
) -> Run:
    """Hover at ``setpoint``; motor ``dead`` stops at ``fail_time``; run ``duration`` s."""
    model = load(vehicle)
    data = mujoco.MjData(model)
    rotors = rotor_effectiveness(model)
    if not 0 <= dead < rotors.n:
        raise ValueError(f"motor {dead} does not exist: {vehicle} has motors 0..{rotors.n - 1}")
    gains = gains or Gains()
    dt = model.opt.timestep
    mass = float(model.body_subtreemass[rotors.body])
    inertia = model.body_inertia[rotors.body].copy()
    g = -model.opt.gravity[2]
    tau_up = float(custom_numeric(model, "motor_tau_up")[0])
    tau_down = float(custom_numeric(model, "motor_tau_down")[0])
    slew = float(custom_numeric(model, "motor_slew")[0])
    kf = float(custom_numeric(model, "motor_constant")[0])
    drag = float(custom_numeric(model, "rotor_drag")[0])
    # Roll and pitch torque errors cost most, then thrust, then yaw (scaled to each row's reach).
    Q = np.asarray(Q if Q is not None else [100.0, 100.0, 10.0, 1.0], dtype=float)
    R = np.asarray(R if R is not None else np.full(rotors.n, 1e-3), dtype=float)
    alloc = Allocation(case, rotors, Q, R)
    J4 = rotors.rows4()
    hover = np.linalg.pinv(J4) @ np.array([0.0, 0.0, 0.0, mass * g])
    x_d = np.asarray(setpoint, dtype=float)
    data.qpos[:3] = x_d
    mujoco.mj_forward(model, data)
    motors = Motors(tau_up, tau_down, dt, hover)
    estimate = Motors(tau_up, tau_down, dt, hover)
    previous = hover.copy()
    steps = int(round(duration / dt))
    n = rotors.n
    log_q = np.zeros((steps + 1, 7))
    log_u = np.zeros((steps + 1, n))
    log_w = np.zeros((steps + 1, n))
    log_lo = np.zeros((steps + 1, n))
    log_hi = np.zeros((steps + 1, n))
    log_q[0] = data.qpos[:7]
    log_u[0] = previous
    log_w[0] = motors.thrust
    log_lo[0], log_hi[0] = rotors.lower, rotors.upper
    reduced = None
    if case == "reduced-attitude":
        relaxed = relaxed_hover(rotors, inertia, mass, dead, kf, drag, g)
        reduced = ReducedAttitude.design(rotors, inertia, relaxed, kf, drag)
        after_loss = ReducedAttitude.position_gains(gains)
    status = "ok"
    last = steps
    for k in range(steps):
        t = k * dt
        failed = t >= fail_time
        dead_mask = np.zeros(n, dtype=bool)
        dead_mask[dead] = failed
        R_b = _rotation(data.qpos[3:7])
        x, v, omega = data.qpos[:3], data.qvel[:3], data.qvel[3:6]
        rows = None
        if reduced is not None and failed:
            f_d = force_setpoint(x, v, x_d, mass, after_loss, g)
            # The controller's estimate of the thrusts: the motor model run on its own commands.
            # It is the simulated motors' own model, so here the estimate is exact.
            rows, demand = reduced.wrench(R_b, omega, f_d, estimate.thrust, J4)
        else:
            f_d = force_setpoint(x, v, x_d, mass, gains, g)
            demand = se3_wrench(R_b, omega, f_d, yaw_setpoint, inertia, gains)
        lower = np.maximum(rotors.lower, previous - slew * dt)
        upper = np.minimum(rotors.upper, previous + slew * dt)
        lower[dead_mask] = upper[dead_mask] = 0.0
        command = alloc(demand, previous, lower, upper, dead_mask, rows)
        thrust = motors.step(command, dead_mask)
        estimate.step(command, dead_mask)
        data.ctrl[rotors.actuators] = thrust
        force, torque = rotor_drag(model, data, rotors, thrust, kf, drag)
        data.xfrc_applied[rotors.body, :3] = force
        data.xfrc_applied[rotors.body, 3:] = torque
        mujoco.mj_step(model, data)
        previous = command
        log_q[k + 1] = data.qpos[:7]
        log_u[k + 1] = command
        log_w[k + 1] = thrust
        log_lo[k + 1], log_hi[k + 1] = lower, upper
        if not np.all(np.isfinite(data.qpos)) or data.qpos[2] < 0.1:
            # Crashed (the floor) or diverged: the record stops here.
            status = "crashed" if np.all(np.isfinite(data.qpos)) else "diverged"
            last = k + 1
            break
    s = slice(0, last + 1)
    return Run(
        case=case,
        t=np.arange(last + 1) * dt,
        qpos=log_q[s],
        command=log_u[s],
        thrust=log_w[s],
        lower=log_lo[s],
        upper=log_hi[s],
        setpoint=x_d,
        fail_time=fail_time,
        dead=dead,
        range_lower=rotors.lower,
        range_upper=rotors.upper,
        slew=slew,
        dt=dt,
        status=status,
    )


def tilt(qpos: np.ndarray) -> np.ndarray:
    """Angle between body z and world z (rad), from the engine's quaternions."""
    x, y = qpos[:, 4], qpos[:, 5]  # the quaternion (w, x, y, z) is qpos[3:7]
    cos = 1.0 - 2.0 * (x * x + y * y)
    return np.arccos(np.clip(cos, -1.0, 1.0))


def yaw_rate_mean(qpos: np.ndarray, dt: float, since: int) -> float:
    """Mean heading rate (rad/s) from ``since`` on, from the engine's quaternions."""
    w, x, y, z = (qpos[since:, i] for i in range(3, 7))
    heading = np.unwrap(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
    return float((heading[-1] - heading[0]) / max(dt * (len(heading) - 1), dt))


def metrics(run: Run) -> dict:
    """The run's figures from the engine's state: after the failure, the largest position error,
    altitude error and tilt; time aloft; commands against range and slew (live motors)."""
    after = run.t >= run.fail_time
    err = run.qpos[:, :3] - run.setpoint
    live = np.ones(run.command.shape[1], dtype=bool)
    live[run.dead] = False
    u = run.command
    tol = 1e-9
    in_range = bool(np.all(u[:, live] >= run.range_lower[live] - tol) and np.all(u[:, live] <= run.range_upper[live] + tol))
    du = np.abs(np.diff(u[:, live], axis=0))
    tilt_deg = np.degrees(tilt(run.qpos))
    first_after = int(np.argmax(after))
    return {
        "case": run.case,
        "status": run.status,
        "flown_s": float(run.t[-1]),
        "max_position_error_m": float(np.max(np.linalg.norm(err[after], axis=1))) if after.any() else None,
        "max_altitude_error_m": float(np.max(np.abs(err[after, 2]))) if after.any() else None,
        "max_tilt_deg": float(np.max(tilt_deg[after])) if after.any() else None,
        "mean_yaw_rate_rad_s": yaw_rate_mean(run.qpos, run.dt, first_after) if after.any() else None,
        "commands_in_range": in_range,
        "max_slew_N_per_s": float(du.max() / run.dt) if du.size else 0.0,
        "commands_in_slew": bool(du.size == 0 or du.max() <= run.slew * run.dt + 1e-9),
        "saturated_share": float(np.mean(np.any((u[:, live] <= run.range_lower[live] + 1e-6) | (u[:, live] >= run.range_upper[live] - 1e-6), axis=1))),
    }
