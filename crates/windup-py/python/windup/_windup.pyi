"""Type stubs of the extension module (the Rust side of ``windup``).

Arrays are numpy float64 (anything numpy converts is accepted, in any memory order). Units are the
caller's: actuator units for commands and boxes, output units for targets; the paper's arm is in
inches and radians, the PUMA 560 in metres and radians.
"""

from os import PathLike
from typing import Any, Literal, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

ArrayLike = npt.ArrayLike
FloatArray = npt.NDArray[np.float64]

Method = Literal["active-set", "windup", "masked", "px4-desaturation", "qp-box", "qp-active", "prioritized"]
Status = Literal["unsaturated", "compensated", "exhausted", "clipped", "iteration-limit"]

#: Every method name ``solve`` accepts (``qp-*`` need a build with the ``qp`` feature).
METHODS: list[str]
#: Outcome names, indexed by ``BatchResult.status`` codes.
STATUS: list[str]

class Allocation:
    """The answer to one problem."""

    @property
    def command(self) -> FloatArray:
        """The admissible command u (n), inside the box."""
    @property
    def supplemental(self) -> FloatArray:
        """q* = u − clamp(q) (n): what compensation added to plain clipping."""
    @property
    def saturated(self) -> list[int]:
        """0-based actuators held at a bound, in order of holding."""
    @property
    def sides(self) -> list[Literal["lower", "upper"]]:
        """Which bound holds each entry of ``saturated``."""
    @property
    def multipliers(self) -> list[Optional[float]]:
        """Price λ ≥ 0 of each held bound (None where the method does not compute it)."""
    @property
    def redistributed(self) -> list[Optional[float]]:
        """Demand each held actuator's working command left to redistribute (the sequential
        scheme's Δq, the PX4-style excess; None where the method solves the held set at once)."""
    @property
    def unmet(self) -> FloatArray:
        """Unmet output demand J·u − v (m); J(u − q) in the paper's form."""
    @property
    def cost(self) -> Optional[float]:
        """½‖J·u − v‖²_Q + ½‖u − u_p‖²_R (v = J·q, u_p = clamp(q) in the paper's form); None for
        px4-desaturation, which has no weighted criterion."""
    @property
    def status(self) -> Status: ...
    @property
    def iterations(self) -> int:
        """Linear solves: active-set iterations, or Windup Feedback columns."""
    @property
    def final_clamp(self) -> float:
        """Largest move of the final clamp into the box (round-off only)."""
    @property
    def levels(self) -> Optional[list[dict[str, Any]]]:
        """Per priority level, highest first (``prioritized`` only, else None): ``rows``,
        ``cost`` ½‖J_k·u − v_k‖²_{Q_k}, ``residual`` ‖J_k·u − v_k‖_{Q_k}, ``alpha`` (the scale of a
        direction-preserving level, else None) and ``limited`` (its demand not met)."""
    @property
    def first_limited(self) -> Optional[int]:
        """The first priority level (0-based) whose demand was not met (``prioritized`` only)."""
    @property
    def path(self) -> Optional[str]:
        """How the tick was solved (``prioritized`` only): ``active-set``, or ``kept`` (the
        previous tick's working set, solved in one pass and proven optimal); both give the same
        optimum."""
    @property
    def rank_margin(self) -> Optional[float]:
        """How close the tick's rank decisions came to the rank tolerance, as a factor >= 1
        (``prioritized`` only; inf when none was made). Below 10 a pivot sat on the rule and
        round-off decided the answer: a warm and a cold solve may then differ."""

# Twin of solve_batch below (the problem keywords): kept apart because a stub must spell out
# each function's signature for type checkers; both mirror windup-py/src/solve.rs.
def solve(
    J: ArrayLike,
    Q: ArrayLike,
    R: ArrayLike,
    *,
    command: Optional[ArrayLike] = None,
    target: Optional[ArrayLike] = None,
    preferred: Optional[ArrayLike] = None,
    lower: ArrayLike,
    upper: ArrayLike,
    method: Method = "active-set",
    airmode: Optional[Literal["off", "roll-pitch", "full"]] = None,
    saturated: Optional[Sequence[int]] = None,
    levels: Optional[Sequence[Sequence[int]]] = None,
    scale: Optional[Sequence[bool]] = None,
) -> Allocation:
    """Solve one allocation problem.

    J is m × n (output sensitivity to each actuator), Q (m, ≥ 0) and R (n, > 0) the diagonal
    weights. Give either the paper's ideal ``command`` q (n), or the control-allocation form's
    ``target`` v (m) with ``preferred`` u_p (n). The box is [``lower``, ``upper``] (n).
    ``active-set`` (default) is the exact box-constrained optimum, ``windup`` the paper's
    sequential scheme, ``masked`` its one-shot eq. 3, ``px4-desaturation`` PX4's mixer
    (J with six rows: roll, pitch, yaw, x, y, z). ``qp-box`` and ``qp-active`` (with its held set
    ``saturated``, 0-based) need a build with the ``qp`` feature. ``prioritized`` is the exact
    lexicographic optimum of the priority ``levels`` (lists of 0-based output rows, highest
    first, every row in one level; ``scale`` one flag per level: keep that level's direction and
    scale its magnitude). Raises ValueError on bad input.
    """

def rust_solve_seconds(
    J: ArrayLike,
    Q: ArrayLike,
    R: ArrayLike,
    command: ArrayLike,
    lower: ArrayLike,
    upper: ArrayLike,
    method: Method = "active-set",
    repeats: int = 1000,
) -> float:
    """Median seconds of the Rust side of ``solve`` on these arrays (to measure the binding)."""

class Allocator:
    """A stateful allocator for one size: warm start and stable order carry from call to call."""

    def __init__(
        self,
        Q: ArrayLike,
        R: ArrayLike,
        method: Method = "active-set",
        *,
        airmode: Optional[Literal["off", "roll-pitch", "full"]] = None,
        max_iterations: Optional[int] = None,
        kkt_tolerance: Optional[float] = None,
        boundary_tolerance: Optional[float] = None,
        warm_start: Optional[Literal["previous", "violators", "cold"]] = None,
        order: Optional[Literal["stable", "by-overshoot"]] = None,
        levels: Optional[Sequence[Sequence[int]]] = None,
        scale: Optional[Sequence[bool]] = None,
    ) -> None: ...
    def allocate(
        self,
        J: ArrayLike,
        *,
        command: Optional[ArrayLike] = None,
        target: Optional[ArrayLike] = None,
        preferred: Optional[ArrayLike] = None,
        lower: ArrayLike,
        upper: ArrayLike,
    ) -> Allocation: ...
    def reset(self) -> None:
        """Forget the warm start and the saturation order."""
    @property
    def method(self) -> str: ...
    @property
    def outputs(self) -> int: ...
    @property
    def actuators(self) -> int: ...

class HorizonAllocator:
    """Receding-horizon allocation on a linear plant y = J·u, streaming form: each tick plans
    `horizon` commands against the position range and the rate (and acceleration) limits between
    consecutive planned commands, starting from the applied one, and applies the first."""

    def __init__(
        self,
        J: ArrayLike,
        Q: ArrayLike,
        R: ArrayLike,
        dt: float,
        lower: ArrayLike,
        upper: ArrayLike,
        *,
        rate: Optional[ArrayLike] = None,
        acceleration: Optional[ArrayLike] = None,
        horizon: int = 10,
        max_iterations: Optional[int] = None,
    ) -> None: ...
    def start(self, initial: ArrayLike) -> None:
        """Start a run at rest at `initial` (n): forget the plan."""
    def tick(self, preview: ArrayLike, lower: ArrayLike, upper: ArrayLike) -> Allocation:
        """`preview` (k × n): this tick's ideal command, then the next ones; `lower`, `upper`:
        this tick's box. Returns the applied command's allocation."""
    @property
    def plan(self) -> FloatArray:
        """(h × n): the last plan, row 0 applied."""
    @property
    def planned_unmet(self) -> FloatArray:
        """(h × m): J·u_t − J·q_t along the last plan."""
    @property
    def report(self) -> dict[str, Any]:
        """planned, iterations, converged, active, rows_off, planned_cost."""
    @property
    def horizon(self) -> int: ...

class BatchResult:
    """The answers to a batch, one row per problem."""

    @property
    def command(self) -> FloatArray:
        """(k, n)."""
    @property
    def supplemental(self) -> FloatArray:
        """(k, n)."""
    @property
    def unmet(self) -> FloatArray:
        """(k, m)."""
    @property
    def sides(self) -> npt.NDArray[np.int8]:
        """(k, n): −1 held at the lower bound, +1 at the upper, 0 free."""
    @property
    def saturated(self) -> npt.NDArray[np.bool_]:
        """(k, n): held at a bound."""
    @property
    def cost(self) -> FloatArray:
        """(k,)."""
    @property
    def iterations(self) -> npt.NDArray[np.uint32]:
        """(k,)."""
    @property
    def status(self) -> npt.NDArray[np.int8]:
        """(k,): index into ``STATUS``."""
    def __len__(self) -> int: ...

# Twin of solve above (the problem keywords): see there.
def solve_batch(
    J: ArrayLike,
    Q: ArrayLike,
    R: ArrayLike,
    *,
    command: Optional[ArrayLike] = None,
    target: Optional[ArrayLike] = None,
    preferred: Optional[ArrayLike] = None,
    lower: ArrayLike,
    upper: ArrayLike,
    method: Method = "active-set",
) -> BatchResult:
    """Solve k independent problems in parallel: J is (k, m, n); ``command`` (k, n), or ``target``
    (k, m) with ``preferred`` (k, n); Q, R, lower and upper are one vector shared by all problems
    or one row per problem. Each problem is solved from scratch, as ``solve`` would."""

class SerialArm:
    """A serial arm from a standard DH table (1 to 8 joints) or a URDF chain (any length), with joint limits."""

    @staticmethod
    def elbow() -> SerialArm:
        """The elbow arm of NASA TM-107330 (inches, radians)."""
    @staticmethod
    def puma560(rates: ArrayLike) -> SerialArm:
        """The PUMA 560 (metres, radians); ``rates`` in degrees per second."""
    @staticmethod
    def from_dh(
        table: ArrayLike,
        lower: ArrayLike,
        upper: ArrayLike,
        rates: ArrayLike,
        prismatic: Optional[Sequence[bool]] = None,
    ) -> SerialArm:
        """Rows (a, alpha, d, theta) per joint; limits in joint units (rates per second)."""
    @staticmethod
    def from_urdf(
        path: Union[str, "PathLike[str]"],
        base_link: str,
        tip_link: str,
        default_velocity: Optional[float] = None,
        replace_zero_velocity: bool = False,
    ) -> SerialArm:
        """The chain base_link → tip_link of a URDF file (metres, radians); limits from the file.

        A joint without a velocity limit needs `default_velocity`; an explicit velocity="0"
        is refused unless `replace_zero_velocity=True` lets the default replace it."""
    @property
    def dof(self) -> int: ...
    @property
    def lower(self) -> FloatArray: ...
    @property
    def upper(self) -> FloatArray: ...
    @property
    def max_rate(self) -> FloatArray: ...
    @property
    def joint_names(self) -> list[str]: ...
    @property
    def jacobian_frame(self) -> Literal["gripper", "base"]:
        """The frame of ``jacobian``'s rows: gripper (DH arms) or base (URDF arms)."""
    def forward(self, q: ArrayLike) -> FloatArray:
        """The gripper (DH) or tip link (URDF) pose in the base frame, 4 × 4."""
    def output_error(self, desired: ArrayLike, actual: ArrayLike) -> FloatArray:
        """The displacement (6) from pose ``actual`` to ``desired`` in the rows' frame: J·dq ≈ it."""
    def jacobian(self, q: ArrayLike) -> FloatArray:
        """J (6 × n): DH arms dx, dy, dz, δx, δy, δz in gripper coordinates; URDF arms v, ω in the base frame."""

class PoseTracker:
    """Differential IK toward a pose, one tick per ``step``, inside the arm's position and rate limits.

    Each step: the box Δq ∈ [lower − q, upper − q] ∩ ±max_rate·dt (clamped, so an arm outside
    its limits moves back toward them); e = ``arm.output_error(desired, arm.forward(q))``;
    min ½‖J·Δq − e‖²_Q + ½‖Δq‖²_R over the box by ``method``; ``refine`` re-linearised
    corrections inside the rest of the box. Q has 6 entries (the rows of ``arm.jacobian``), R one
    per joint.
    """

    def __init__(
        self,
        arm: SerialArm,
        Q: ArrayLike,
        R: ArrayLike,
        method: Method = "active-set",
        refine: int = 0,
        *,
        levels: Optional[Sequence[Sequence[int]]] = None,
        max_acceleration: Optional[ArrayLike] = None,
        posture: Optional[ArrayLike] = None,
        lower: Optional[ArrayLike] = None,
        upper: Optional[ArrayLike] = None,
        max_rate: Optional[ArrayLike] = None,
    ) -> None:
        """Joint units are rad (m for a prismatic joint). ``levels``: rows of ``arm.jacobian``
        per priority level, highest first (needs ``method="prioritized"``).
        ``max_acceleration`` (per s²): each step also keeps |Δq/dt − last velocity| ≤ a·dt and
        brakes in time for the position range; a joint outside its range returns at that
        acceleration. ``posture``: the step R prefers is posture − q, so the freedom the pose
        leaves goes toward it (with ``prioritized``; a single-level method trades some pose
        error for it, by R's weight). ``lower``/``upper`` and ``max_rate`` (finite) replace the
        arm's limits."""
    def step(self, q: ArrayLike, desired: ArrayLike, dt: float) -> FloatArray:
        """The next joint variables from ``q`` toward the 4 × 4 pose ``desired`` over ``dt`` s."""
    def freeze(self, joint: int, value: float) -> None:
        """Hold ``joint`` (0-based) at ``value`` (joint units, in its range) from the next step
        on (a jammed joint): its velocity is taken as 0, and a q away from ``value`` moves
        there at the rate limit."""
    def unfreeze(self, joint: int) -> None:
        """Free a joint ``freeze`` held."""
    @property
    def velocity(self) -> FloatArray:
        """The last step's commanded Δq/dt (joint units per second), which the next step's
        acceleration limit starts from."""
    def reset(self) -> None:
        """Start a new run: the warm start forgotten, the velocity 0, no joint frozen."""
    @property
    def refine(self) -> int: ...

class Limiter:
    """Base class of the limiters."""

    def tighten(
        self,
        previous: ArrayLike,
        *,
        previous_velocity: Optional[ArrayLike] = None,
        time: float = 0.0,
        dt: float = 0.02,
        lower: Optional[ArrayLike] = None,
        upper: Optional[ArrayLike] = None,
    ) -> Tuple[FloatArray, FloatArray]:
        """This tick's box (lower, upper) from the previous command, starting from [lower, upper]."""
    def reset(self) -> None: ...

class PositionLimiter(Limiter):
    def __init__(self, lower: ArrayLike, upper: ArrayLike) -> None: ...

class RateLimiter(Limiter):
    def __init__(self, max_rate: ArrayLike) -> None: ...

class AccelerationLimiter(Limiter):
    def __init__(
        self, max_acceleration: ArrayLike, lower: Optional[ArrayLike] = None, upper: Optional[ArrayLike] = None
    ) -> None: ...

class FrozenLimiter(Limiter):
    def __init__(self, actuator: int, time: float, value: Optional[float] = None) -> None: ...

class KeepOutInterval(Limiter):
    def __init__(self, actuator: int, lower: float, upper: float) -> None: ...

def admissible_box(
    limiters: Sequence[Limiter],
    previous: ArrayLike,
    *,
    previous_velocity: Optional[ArrayLike] = None,
    time: float = 0.0,
    dt: float = 0.02,
    lower: Optional[ArrayLike] = None,
    upper: Optional[ArrayLike] = None,
) -> Tuple[FloatArray, FloatArray]:
    """The intersection of every limiter's box this tick."""

def run_scenario(path: Union[str, PathLike[str]]) -> dict[str, Any]:
    """Run a scenario file; returns name, plant, columns (name → per-tick array), saturated,
    summary (as in summary.json) and text."""

#: The package's version (the Rust workspace's).
__version__: str

class IkResult:
    """What ``solve_ik`` found."""

    #: The joint vector, inside every joint limit (continuous joints wrapped to (−π, π]).
    q: FloatArray
    #: Whether the position and orientation errors are both within the tolerance.
    success: bool
    #: (position error in the arm's length unit — metres for URDF arms —, orientation error in rad).
    error: Tuple[float, float]
    #: Levenberg–Marquardt steps over all attempts.
    iterations: int
    #: Random restarts after the first attempt.
    restarts: int

def solve_ik(
    arm: SerialArm,
    pose: ArrayLike,
    *,
    seed: Optional[ArrayLike] = None,
    tolerance: float = 1e-5,
    timeout: float = 5e-3,
    position_only: bool = False,
    random_seed: int = 0,
) -> IkResult:
    """Joint values of ``arm`` whose tool pose is ``pose`` (4 × 4), inside every joint limit.

    Levenberg–Marquardt steps solved by the exact box-constrained allocator; random restarts
    inside the limits until ``tolerance`` (length unit and rad) is met or ``timeout`` seconds are
    spent. ``seed`` is the first start (default: the middle of the limits).
    """
