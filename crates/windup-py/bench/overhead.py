"""Time the Python binding against its own Rust side, in one run (not part of CI).

    python crates/windup-py/bench/overhead.py

Per-call overhead: `windup.solve` on a seeded 6 x 6 problem (two actuators outside their box)
against `windup.rust_solve_seconds`, which runs the same solver on the same arrays without
Python. Each figure is the median over 21 repeats of the mean of 3000 calls. Throughput:
`windup.solve_batch` on 10^5 seeded 6 x 6 problems, median of 9 calls.
"""

import os
import time
import timeit

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # numpy's BLAS threads would spin on our cores

import numpy as np  # noqa: E402

import windup  # noqa: E402


def median(values):
    values = sorted(values)
    return values[len(values) // 2]


def family(k, violators, seed):
    """k random 6 x 6 problems in which `violators` actuators ask for 1.2-2x their bound."""
    rng = np.random.default_rng(seed)
    J = rng.normal(size=(k, 6, 6))
    command = rng.uniform(-0.8, 0.8, size=(k, 6))
    for i in range(k):
        idx = rng.choice(6, size=violators, replace=False)
        command[i, idx] = rng.choice([-1.0, 1.0], size=violators) * rng.uniform(1.2, 2.0, size=violators)
    return J, command


def main():
    Q, R, lo, hi = np.ones(6), np.full(6, 0.1), -np.ones(6), np.ones(6)
    J, c = family(1, 2, seed=7)
    J, c = J[0], c[0]
    a = windup.solve(J, Q, R, command=c, lower=lo, upper=hi)
    python = median(timeit.timeit(lambda: windup.solve(J, Q, R, command=c, lower=lo, upper=hi), number=3000) / 3000
                    for _ in range(21))
    rust = median(windup.rust_solve_seconds(J, Q, R, c, lo, hi, repeats=3000) for _ in range(21))
    alloc = windup.Allocator(Q, R)
    stateful = median(timeit.timeit(lambda: alloc.allocate(J, command=c, lower=lo, upper=hi), number=3000) / 3000
                      for _ in range(21))
    print(f"6x6, {len(a.saturated)} saturated, {a.iterations} iterations")
    print(f"windup.solve            {python * 1e6:7.3f} us")
    print(f"Allocator.allocate      {stateful * 1e6:7.3f} us")
    print(f"Rust side of the solve  {rust * 1e6:7.3f} us")
    print(f"overhead of solve       {(python - rust) * 1e6:7.3f} us  (solve / Rust = {python / rust:.2f}x)")
    k = 100_000
    for name, violators, seed in [("2 violators", 2, 1), ("4 violators", 4, 2)]:
        Jb, cb = family(k, violators, seed)
        rates = []
        for _ in range(9):
            t = time.perf_counter()
            res = windup.solve_batch(Jb, Q, R, command=cb, lower=lo, upper=hi)
            rates.append(k / (time.perf_counter() - t))
        print(f"solve_batch 1e5 x 6x6, {name}: {median(rates) / 1e6:.2f} M problems/s "
              f"(min {min(rates) / 1e6:.2f}, max {max(rates) / 1e6:.2f}; mean iterations {res.iterations.mean():.2f}, "
              f"{os.cpu_count()} cores)")


if __name__ == "__main__":
    main()
