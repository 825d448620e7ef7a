"""The paper's position-limit example from Python.

The elbow arm of NASA TM-107330 follows a path on which joint 3 runs into its -90 deg stop.
This script runs the closed loop itself -- limiters -> box -> Jacobian -> allocator, 50 Hz --
with the package's SerialArm, PositionLimiter, RateLimiter and Allocator, once without
compensation (plain clipping) and once with Windup Feedback, checks the compensated run against
the Rust scenario run (`windup.run_scenario`), and plots the gripper position error of the ideal,
uncompensated and compensated cases.

    pip install ./crates/windup-py matplotlib
    python examples/python/paper_example.py            # writes out/python/paper_example.png
    python examples/python/paper_example.py --show     # and opens a window
"""

import argparse
import pathlib

import numpy as np

import windup

ROOT = pathlib.Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "scenarios" / "position-limit.toml"
DT = 0.02  # s: the paper's 50 Hz
Q = [100.0, 100.0, 100.0, 1.0, 1.0, 1.0]  # position rows (inches), orientation rows (radians)
R = [10.0] * 6  # joint commands (radians)


def ideal_path(run):
    """The ideal joint commands of the scenario, one row per tick (radians)."""
    return np.radians(np.column_stack([run["columns"][f"ideal_q{i}"] for i in range(1, 7)]))


def closed_loop(path, compensate):
    """Run `path` through the arm's position and rate limits; returns the commands (radians)."""
    arm = windup.SerialArm.elbow()
    limiters = [windup.PositionLimiter(arm.lower, arm.upper), windup.RateLimiter(arm.max_rate)]
    allocator = windup.Allocator(Q, R, method="windup", order="stable")
    previous, velocity = path[0].copy(), np.zeros(6)
    commands = []
    for k, q in enumerate(path):
        lower, upper = windup.admissible_box(limiters, previous, previous_velocity=velocity, time=k * DT, dt=DT)
        if compensate:
            # J at the ideal command, as the paper's Figure 2 (and the scenario) does.
            u = allocator.allocate(arm.jacobian(q), command=q, lower=lower, upper=upper).command
        else:
            u = np.clip(q, lower, upper)
        velocity, previous = (u - previous) / DT, u
        commands.append(u)
    return np.array(commands)


def gripper_error(path, commands):
    """Gripper position error per tick (inches)."""
    arm = windup.SerialArm.elbow()
    return np.array([np.linalg.norm(arm.forward(q)[:3, 3] - arm.forward(u)[:3, 3]) for q, u in zip(path, commands)])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=pathlib.Path, default=ROOT / "out" / "python")
    parser.add_argument("--show", action="store_true", help="open a window as well")
    args = parser.parse_args()

    run = windup.run_scenario(SCENARIO)
    path = ideal_path(run)
    errors = {
        "ideal": np.zeros(len(path)),
        "uncompensated (clipped)": gripper_error(path, closed_loop(path, compensate=False)),
        "compensated (Windup Feedback)": gripper_error(path, closed_loop(path, compensate=True)),
    }
    rust = run["columns"]["compensated_position_error"]
    gap = np.max(np.abs(errors["compensated (Windup Feedback)"] - rust))
    print(f"max gripper error: uncompensated {errors['uncompensated (clipped)'].max():.4f} in, "
          f"compensated {errors['compensated (Windup Feedback)'].max():.4f} in "
          f"(the Rust scenario run: {rust.max():.4f} in; largest difference {gap:.1e} in)")

    import matplotlib

    if not args.show:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.arange(len(path)) * DT
    fig, ax = plt.subplots(figsize=(8, 4.5))
    styles = {"ideal": ("black", "-"), "uncompensated (clipped)": ("tab:red", "--"),
              "compensated (Windup Feedback)": ("tab:blue", "-")}
    for name, e in errors.items():
        color, line = styles[name]
        ax.plot(t, e, line, color=color, label=name, linewidth=2)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("gripper position error (in)")
    ax.set_title("Position-limit example (NASA TM-107330): joint 3 at its -90 deg stop")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    args.out.mkdir(parents=True, exist_ok=True)
    png = args.out / "paper_example.png"
    fig.savefig(png, dpi=120)
    print(f"wrote {png}")
    if args.show:
        plt.show()


if __name__ == "__main__":
    main()
