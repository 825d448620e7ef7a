"""SerialArm.from_urdf: URDF chains of any length, limits from the file, base-frame Jacobian."""

import pathlib

import numpy as np
import pytest

import windup

ROOT = pathlib.Path(__file__).resolve().parents[3]
ROBOTS = ROOT / "crates" / "windup-urdf" / "robots"
PANDA = ROBOTS / "panda.urdf"
UR5E = ROBOTS / "ur5e.urdf"


def panda():
    return windup.SerialArm.from_urdf(PANDA, "panda_link0", "panda_link8")


def test_the_panda_has_its_published_limits():
    arm = panda()
    assert arm.dof == 7
    assert arm.jacobian_frame == "base"
    assert arm.joint_names == [f"panda_joint{i}" for i in range(1, 8)]
    np.testing.assert_array_equal(arm.lower, [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
    np.testing.assert_array_equal(arm.upper, [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
    np.testing.assert_array_equal(arm.max_rate, [2.175] * 4 + [2.61] * 3)
    assert "panda_link0 -> panda_link8" in repr(arm)
    assert windup.SerialArm.elbow().jacobian_frame == "gripper"


def test_the_panda_at_zero_is_straight_up():
    # At q = 0 the flange is at x = a4 + a7 − a5 ... = 0.088 m, z = 0.333 + 0.316 + 0.384 − 0.107.
    T = panda().forward(np.zeros(7))
    assert T.shape == (4, 4)
    np.testing.assert_allclose(T[:3, 3], [0.088, 0.0, 0.333 + 0.316 + 0.384 - 0.107], atol=1e-12)
    np.testing.assert_allclose(T[3], [0, 0, 0, 1])


def skew_part(R):
    return 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])


@pytest.mark.parametrize(
    "path,base,tip,n", [(PANDA, "panda_link0", "panda_hand_tcp", 7), (UR5E, "base_link", "tool0", 6)]
)
def test_the_jacobian_is_the_base_frame_differential_of_forward(path, base, tip, n):
    arm = windup.SerialArm.from_urdf(str(path), base, tip)
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = rng.uniform(np.maximum(arm.lower, -3), np.minimum(arm.upper, 3))
        J = arm.jacobian(q)
        assert J.shape == (6, n)
        dq = rng.normal(size=n) * 1e-6
        T0, T1 = arm.forward(q), arm.forward(q + dq)
        # Base frame: p1 − p0 and R1·R0ᵀ ≈ I + [ω×].
        expect = np.concatenate([T1[:3, 3] - T0[:3, 3], skew_part(T1[:3, :3] @ T0[:3, :3].T)])
        np.testing.assert_allclose(J @ dq, expect, atol=1e-10)


@pytest.mark.parametrize("make", [panda, windup.SerialArm.elbow])
def test_output_error_is_what_the_jacobian_predicts(make):
    arm = make()
    rng = np.random.default_rng(3)
    q = rng.uniform(np.maximum(arm.lower, -2), np.minimum(arm.upper, 2))
    dq = rng.normal(size=arm.dof) * 1e-6
    e = arm.output_error(arm.forward(q + dq), arm.forward(q))
    np.testing.assert_allclose(arm.jacobian(q) @ dq, e, atol=1e-10)
    assert np.all(arm.output_error(arm.forward(q), arm.forward(q)) == 0)
    with pytest.raises(ValueError, match=r"desired has shape \[3, 3\], expected \(4, 4\)"):
        arm.output_error(np.eye(3), np.eye(4))


def test_the_ur5e_matches_its_dh_table_through_from_dh():
    h = np.pi / 2
    table = [[0, h, 0.1625, 0], [-0.425, 0, 0, 0], [-0.3922, 0, 0, 0], [0, h, 0.1333, 0], [0, -h, 0.0997, 0], [0, 0, 0.0996, 0]]
    dh = windup.SerialArm.from_dh(table, [-2 * np.pi] * 6, [2 * np.pi] * 6, [np.pi] * 6)
    urdf = windup.SerialArm.from_urdf(UR5E, "base_link", "tool0")
    np.testing.assert_array_equal(urdf.lower, dh.lower)
    np.testing.assert_array_equal(urdf.max_rate, dh.max_rate)
    rng = np.random.default_rng(2)
    for _ in range(50):
        q = rng.uniform(-np.pi, np.pi, size=6)
        T = dh.forward(q)
        np.testing.assert_allclose(urdf.forward(q), T, atol=1e-12)
        # DH arms report J in gripper coordinates: rotate both halves into the base frame.
        R = T[:3, :3]
        Jt = dh.jacobian(q)
        np.testing.assert_allclose(urdf.jacobian(q), np.vstack([R @ Jt[:3], R @ Jt[3:]]), atol=1e-12)


def test_allocation_on_the_panda_holds_a_joint_and_redistributes():
    arm = panda()
    q = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
    J = arm.jacobian(q)
    dq_ideal = np.linalg.pinv(J) @ np.array([0.01, 0.0, 0.0, 0.0, 0.0, 0.0])
    # Joint 1 is stopped: the other six must produce the gripper motion.
    lower, upper = np.full(7, -0.1), np.full(7, 0.1)
    lower[0] = upper[0] = 0.0
    a = windup.solve(J, Q=[100.0] * 3 + [1.0] * 3, R=[1e-4] * 7, command=dq_ideal, lower=lower, upper=upper)
    assert a.command[0] == 0.0
    assert np.all(a.command >= lower) and np.all(a.command <= upper)
    np.testing.assert_allclose(J @ a.command, J @ dq_ideal, atol=2e-4)


def test_refusals_raise_value_error_naming_the_element(tmp_path):
    with pytest.raises(ValueError, match="tip link `nope` is not in the file"):
        windup.SerialArm.from_urdf(PANDA, "panda_link0", "nope")
    with pytest.raises(ValueError, match="is not below base link"):
        windup.SerialArm.from_urdf(PANDA, "panda_link8", "panda_link0")
    with pytest.raises(ValueError, match="cannot read"):
        windup.SerialArm.from_urdf(tmp_path / "missing.urdf", "a", "b")
    bad = tmp_path / "bad.urdf"
    bad.write_text(PANDA.read_text().replace('<axis xyz="0 0 1"/>', '<axis xyz="0 0 0"/>', 1))
    with pytest.raises(ValueError, match="joint `panda_joint1`: axis has length 0"):
        windup.SerialArm.from_urdf(bad, "panda_link0", "panda_link8")
    truncated = tmp_path / "truncated.urdf"
    truncated.write_text(PANDA.read_text()[:2000])
    with pytest.raises(ValueError, match="malformed URDF"):
        windup.SerialArm.from_urdf(truncated, "panda_link0", "panda_link8")
    with pytest.raises(ValueError, match=r"q has 6 entries, expected 7 \(one per joint\)"):
        panda().forward(np.zeros(6))


def test_a_missing_velocity_limit_needs_a_default(tmp_path):
    f = tmp_path / "slider.urdf"
    f.write_text(
        '<robot name="s"><link name="a"/><link name="b"/><link name="c"/>'
        '<joint name="spin" type="continuous"><parent link="a"/><child link="b"/><axis xyz="1 0 0"/></joint>'
        '<joint name="slide" type="prismatic"><parent link="b"/><child link="c"/><axis xyz="0 0 2"/>'
        '<limit lower="0" upper="0.5" velocity="0.25" effort="1"/></joint></robot>'
    )
    with pytest.raises(ValueError, match="joint `spin` has no velocity limit"):
        windup.SerialArm.from_urdf(f, "a", "c")
    arm = windup.SerialArm.from_urdf(f, "a", "c", default_velocity=3.0)
    np.testing.assert_array_equal(arm.lower, [-np.inf, 0.0])
    np.testing.assert_array_equal(arm.upper, [np.inf, 0.5])
    np.testing.assert_array_equal(arm.max_rate, [3.0, 0.25])
    np.testing.assert_allclose(arm.forward([0.3, 0.2])[:3, 3], [0.0, -0.2 * np.sin(0.3), 0.2 * np.cos(0.3)], atol=1e-15)


def test_the_pose_tracker_reaches_a_pose_inside_the_limits():
    arm = panda()
    q0 = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
    goal = arm.forward(q0 + np.array([0.3, 0.2, -0.2, 0.3, 0.1, -0.2, 0.4]))
    dt = 0.01
    for refine in (0, 2):
        tracker = windup.PoseTracker(arm, Q=[1.0] * 6, R=[1e-6] * 7, refine=refine)
        assert tracker.refine == refine and "dof=7" in repr(tracker)
        q = q0.copy()
        for _ in range(200):
            nxt = tracker.step(q, goal, dt)
            assert np.all(np.abs(nxt - q) <= arm.max_rate * dt * (1 + 1e-12))
            assert np.all(nxt >= arm.lower) and np.all(nxt <= arm.upper)
            q = nxt
        assert np.linalg.norm(arm.output_error(goal, arm.forward(q))) < 1e-6


def test_the_pose_tracker_brings_an_arm_back_inside_its_limits():
    arm = panda()
    q = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 3.2])  # joint 7 past 2.8973
    tracker = windup.PoseTracker(arm, Q=[1.0] * 6, R=[1e-6] * 7)
    goal = arm.forward(q)
    seen = []
    for _ in range(30):
        nxt = tracker.step(q, goal, 0.01)
        assert nxt[6] <= q[6] + 1e-15  # never further out
        q = nxt
        seen.append(q[6])
    assert seen[-1] <= arm.upper[6] + 1e-12


def test_the_pose_tracker_refuses_bad_input():
    arm = panda()
    with pytest.raises(ValueError, match="expected 6 .* and 7"):
        windup.PoseTracker(arm, Q=[1.0] * 3, R=[1.0] * 7)
    t = windup.PoseTracker(arm, Q=[1.0] * 6, R=[1.0] * 7)
    with pytest.raises(ValueError, match="q has 6 entries"):
        t.step(np.zeros(6), np.eye(4), 0.01)
    with pytest.raises(ValueError, match="dt = 0"):
        t.step(np.zeros(7), np.eye(4), 0.0)
    with pytest.raises(ValueError, match=r"desired has shape"):
        t.step(np.zeros(7), np.eye(3), 0.01)
