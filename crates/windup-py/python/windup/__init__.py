"""windup: Windup Feedback control allocation (NASA TM-107330) from numpy.

When actuators saturate, redistribute the unmet demand over the actuators that still have room so
that the output keeps tracking. ``solve`` answers one problem, ``Allocator`` keeps state from tick
to tick, ``solve_batch`` answers thousands in parallel; ``SerialArm``, ``solve_ik``, the limiters
and ``run_scenario`` bring the rest of the Rust workspace. Arrays are float64, any memory order.
"""

from ._windup import (
    METHODS,
    STATUS,
    AccelerationLimiter,
    Allocation,
    Allocator,
    BatchResult,
    FrozenLimiter,
    HorizonAllocator,
    IkResult,
    KeepOutInterval,
    Limiter,
    PoseTracker,
    PositionLimiter,
    RateLimiter,
    SerialArm,
    admissible_box,
    run_scenario,
    rust_solve_seconds,
    __version__,
    solve,
    solve_batch,
    solve_ik,
)

__all__ = [
    "METHODS",
    "STATUS",
    "AccelerationLimiter",
    "Allocation",
    "Allocator",
    "BatchResult",
    "FrozenLimiter",
    "HorizonAllocator",
    "IkResult",
    "KeepOutInterval",
    "Limiter",
    "PoseTracker",
    "PositionLimiter",
    "RateLimiter",
    "SerialArm",
    "admissible_box",
    "run_scenario",
    "rust_solve_seconds",
    "solve",
    "solve_batch",
    "solve_ik",
    "__version__",
]
