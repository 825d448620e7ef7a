"""Inverse kinematics in TRAC-IK's benchmark protocol, windup's ``solve_ik`` beside TRAC-IK.

For each robot: N random joint vectors drawn uniformly inside the joint limits (continuous
joints in [-pi, pi]), their tool poses as targets, every solve seeded at the middle of the
limits (0 for continuous joints), tolerance 1e-5, timeout 5 ms. Reported: the solve rate and the
mean wall time per solve (Python call included). Pinocchio is the judge: it computes the target
poses and checks every returned q (inside its limits, pose within the tolerance); a solve counts
only if the judge agrees.

Needs (PyPI): the windup package, ``pin`` (Pinocchio), ``example-robot-data`` (the URDFs) and,
for the peer column, ``pytracik``:

    pip install ./crates/windup-py pin example-robot-data pytracik
    python crates/windup-urdf/bench/ik_protocol.py [--poses 10000] [--seed 1]
"""

from __future__ import annotations

import argparse
import glob
import os
import platform
import sys
import time

import numpy as np

import windup

try:
    import pinocchio as pin
except ImportError:  # pragma: no cover - the judge is required
    sys.exit("needs Pinocchio: pip install pin")

try:
    from trac_ik import TracIK
except ImportError:
    TracIK = None

try:  # Debian's python3-pykdl, for Debian's Python (a venv with --system-site-packages)
    import PyKDL as kdl
except ImportError:
    kdl = None

# (name, URDF inside example-robot-data, base link, tip link)
ROBOTS = [
    ("Panda", "panda_description/urdf/panda.urdf", "panda_link0", "panda_link8"),
    ("UR5", "ur_description/urdf/ur5_robot.urdf", "base_link", "tool0"),
    ("xArm7", "xarm_description/urdf/xarm7.urdf", "link_base", "link7"),
    ("Kinova Jaco 2 (j2s6s200)", "kinova_description/robots/kinova.urdf", "j2s6s200_link_base", "j2s6s200_end_effector"),
    ("Unitree Z1", "z1_description/urdf/z1.urdf", "link00", "link06"),
    ("Baxter right arm", "baxter_description/urdf/baxter.urdf", "base", "right_gripper"),
    ("PR2 right arm", "pr2_description/urdf/pr2.urdf", "torso_lift_link", "r_wrist_roll_link"),
]

TOLERANCE = 1e-5
TIMEOUT = 5e-3


def robots_dir() -> str:
    hits = glob.glob(os.path.join(sys.prefix, "**", "example-robot-data", "robots"), recursive=True)
    if not hits:
        sys.exit("needs example-robot-data's URDFs: pip install example-robot-data")
    return hits[0]


class Judge:
    """Pinocchio's forward kinematics of the chain base -> tip at the chain's joint values."""

    def __init__(self, path: str, base: str, tip: str, joint_names: list[str]):
        self.model = pin.buildModelFromUrdf(path)
        self.data = self.model.createData()
        self.base = self.model.getFrameId(base)
        self.tip = self.model.getFrameId(tip)
        self.slots = []
        for name in joint_names:
            j = self.model.joints[self.model.getJointId(name)]
            self.slots.append((j.idx_q, j.nq))
        self.q = pin.neutral(self.model)

    def pose(self, q: np.ndarray) -> np.ndarray:
        for (i, nq), v in zip(self.slots, q):
            if nq == 2:  # continuous joint: (cos, sin)
                self.q[i], self.q[i + 1] = np.cos(v), np.sin(v)
            else:
                self.q[i] = v
        pin.framesForwardKinematics(self.model, self.data, self.q)
        return (self.data.oMf[self.base].inverse() * self.data.oMf[self.tip]).homogeneous


def kdl_chain(path: str, base: str, tip: str):
    """The KDL chain base -> tip of a URDF file, built as kdl_parser builds it: each joint's
    origin as its segment's tip frame, its axis turned into the parent's frame."""
    import xml.etree.ElementTree as ET

    root = ET.parse(path).getroot()
    by_child = {j.find("child").get("link"): j for j in root.findall("joint")}
    joints, link = [], tip
    while link != base:
        j = by_child[link]
        joints.append(j)
        link = j.find("parent").get("link")
    chain = kdl.Chain()
    for j in reversed(joints):
        o = j.find("origin")
        xyz = [float(v) for v in (o.get("xyz", "0 0 0") if o is not None else "0 0 0").split()]
        rpy = [float(v) for v in (o.get("rpy", "0 0 0") if o is not None else "0 0 0").split()]
        frame = kdl.Frame(kdl.Rotation.RPY(*rpy), kdl.Vector(*xyz))
        kind = j.get("type")
        if kind in ("revolute", "continuous", "prismatic"):
            a = j.find("axis")
            axis = [float(v) for v in (a.get("xyz") if a is not None else "1 0 0").split()]
            axis = frame.M * kdl.Vector(*axis)
            jtype = kdl.Joint.TransAxis if kind == "prismatic" else kdl.Joint.RotAxis
            joint = kdl.Joint(j.get("name"), frame.p, axis, jtype)
        else:
            joint = kdl.Joint(j.get("name"), kdl.Joint.Fixed)
        chain.addSegment(kdl.Segment(j.find("child").get("link"), joint, frame))
    return chain


def kdl_solver(path, base, tip, lo, hi):
    """KDL's Newton–Raphson solver with joint limits, and a solve with random restarts inside the
    limits until the timeout (TRAC-IK's protocol for KDL)."""
    chain = kdl_chain(path, base, tip)
    n = chain.getNrOfJoints()
    big = 1e6
    qmin, qmax = kdl.JntArray(n), kdl.JntArray(n)
    for i in range(n):
        qmin[i], qmax[i] = max(lo[i], -big), min(hi[i], big)
    fk = kdl.ChainFkSolverPos_recursive(chain)
    vel = kdl.ChainIkSolverVel_pinv(chain)
    ik = kdl.ChainIkSolverPos_NR_JL(chain, qmin, qmax, fk, vel, 100, TOLERANCE)
    # KDL's solvers hold references to these: they must outlive this function.
    alive = (chain, qmin, qmax, fk, vel)
    draw_lo, draw_hi = np.maximum(lo, -np.pi), np.minimum(hi, np.pi)

    def solve(t: np.ndarray, seed: np.ndarray, rng) -> np.ndarray | None:
        rot = kdl.Rotation(*[float(v) for v in t[:3, :3].ravel()])
        target = kdl.Frame(rot, kdl.Vector(*[float(v) for v in t[:3, 3]]))
        assert alive
        start, out = kdl.JntArray(n), kdl.JntArray(n)
        q0 = seed
        deadline = time.perf_counter() + TIMEOUT
        while True:
            for i in range(n):
                start[i] = q0[i]
            if ik.CartToJnt(start, target, out) >= 0:
                return np.array([out[i] for i in range(n)])
            if time.perf_counter() >= deadline:
                return None
            q0 = rng.uniform(draw_lo, draw_hi)

    return solve


def pose_error(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """Position (m) and rotation angle (rad) between two poses."""
    p = float(np.linalg.norm(a[:3, 3] - b[:3, 3]))
    c = (np.trace(a[:3, :3].T @ b[:3, :3]) - 1.0) / 2.0
    return p, float(np.arccos(np.clip(c, -1.0, 1.0)))


def inside(q, lo, hi) -> bool:
    return bool(np.all(q >= lo - 1e-12) and np.all(q <= hi + 1e-12))


def run(poses: int, seed: int) -> list[dict]:
    root = robots_dir()
    rng = np.random.default_rng(seed)
    rows = []
    for name, rel, base, tip in ROBOTS:
        path = os.path.join(root, rel)
        arm = windup.SerialArm.from_urdf(path, base, tip, default_velocity=1.0)
        lo, hi = arm.lower, arm.upper
        judge = Judge(path, base, tip, arm.joint_names)
        draw_lo, draw_hi = np.maximum(lo, -np.pi), np.minimum(hi, np.pi)
        bounded = np.isfinite(lo) & np.isfinite(hi)
        mid = np.where(bounded, 0.5 * np.where(bounded, lo + hi, 0.0), 0.0)
        qs = rng.uniform(draw_lo, draw_hi, size=(poses, arm.dof))
        targets = [judge.pose(q) for q in qs]
        # The two kinematics agree on the chain (a check of the file reading, not of the solve).
        fk_gap = max(pose_error(arm.forward(q), t)[0] for q, t in zip(qs[:100], targets[:100]))

        row = {"robot": name, "dof": arm.dof, "fk_gap": fk_gap}
        ok, total, iters, restarts = 0, 0.0, 0, 0
        for k, t in enumerate(targets):
            t0 = time.perf_counter()
            r = windup.solve_ik(arm, t, seed=mid, tolerance=TOLERANCE, timeout=TIMEOUT, random_seed=k)
            total += time.perf_counter() - t0
            iters += r.iterations
            restarts += r.restarts
            if not inside(r.q, lo, hi):
                raise AssertionError(f"{name}: pose {k}: q outside its limits: {r.q}")
            p, o = pose_error(judge.pose(r.q), t)
            # TRAC-IK's tolerance is on the error twist's entries; the judge's distance is a norm.
            if r.success and p <= np.sqrt(3) * TOLERANCE and o <= np.sqrt(3) * TOLERANCE:
                ok += 1
        row["windup"] = (ok / poses, total / poses, iters / poses, restarts / poses)

        if TracIK is not None:
            try:
                solver = TracIK(base, tip, path, timeout=TIMEOUT, epsilon=TOLERANCE, solver_type="Speed")
                # pytracik reads some files' limits as [0, 0] (the Panda's, the PR2's): give it
                # the file's limits as windup reads them (continuous joints: float's range).
                big = np.finfo(np.float32).max
                solver.joint_limits = (np.clip(lo, -big, big), np.clip(hi, -big, big))
                ok, total = 0, 0.0
                for t in targets:
                    t0 = time.perf_counter()
                    q = solver.ik(t[:3, 3], t[:3, :3], mid)
                    total += time.perf_counter() - t0
                    if q is None:
                        continue
                    q = np.asarray(q, dtype=float)
                    p, o = pose_error(judge.pose(q), t)
                    if inside(q, lo, hi) and p <= np.sqrt(3) * TOLERANCE and o <= np.sqrt(3) * TOLERANCE:
                        ok += 1
                row["trac_ik"] = (ok / poses, total / poses)
            except Exception as e:  # a chain TRAC-IK's URDF reader refuses
                row["trac_ik_error"] = f"{type(e).__name__}: {e}"
        if kdl is not None:
            solve = kdl_solver(path, base, tip, lo, hi)
            kdl_rng = np.random.default_rng(seed + 1)
            ok, total = 0, 0.0
            for t in targets:
                t0 = time.perf_counter()
                q = solve(t, mid, kdl_rng)
                total += time.perf_counter() - t0
                if q is None:
                    continue
                p, o = pose_error(judge.pose(q), t)
                if inside(q, lo, hi) and p <= np.sqrt(3) * TOLERANCE and o <= np.sqrt(3) * TOLERANCE:
                    ok += 1
            row["kdl"] = (ok / poses, total / poses)
        rows.append(row)
        print(f"{name}: done", file=sys.stderr, flush=True)
    return rows


def table(rows: list[dict], poses: int) -> str:
    out = [
        f"{poses} poses per robot, tolerance {TOLERANCE:g}, timeout {TIMEOUT * 1e3:g} ms, "
        f"{platform.processor() or platform.machine()}, windup {windup.__version__}",
        "",
        "| robot | joints | windup solve rate | windup mean time | iterations / restarts per solve | TRAC-IK solve rate | TRAC-IK mean time | KDL solve rate | KDL mean time |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        rate, t, it, rs = r["windup"]
        if "trac_ik" in r:
            tr, tt = r["trac_ik"]
            peer = f"{100 * tr:.2f} % | {tt * 1e3:.3f} ms"
        else:
            peer = f"{r.get('trac_ik_error', 'not installed')} | –"
        if "kdl" in r:
            kr, kt = r["kdl"]
            kdl_cols = f"{100 * kr:.2f} % | {kt * 1e3:.3f} ms"
        else:
            kdl_cols = "not installed | –"
        out.append(
            f"| {r['robot']} | {r['dof']} | {100 * rate:.2f} % | {t * 1e3:.3f} ms | {it:.1f} / {rs:.2f} | {peer} | {kdl_cols} |"
        )
    gap = max(r["fk_gap"] for r in rows)
    out.append("")
    out.append(f"windup's and Pinocchio's forward kinematics agree to {gap:.1e} m on the sampled poses.")
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--poses", type=int, default=10_000)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    print(table(run(args.poses, args.seed), args.poses))


if __name__ == "__main__":
    main()
