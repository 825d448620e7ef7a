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


READY = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])


LINE_START = np.radians([160.428, -44.977, 0.0, -134.989, 0.0, 90.012, 44.977])
ACCELERATION = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])


def line_targets(arm, line, steps):
    """scenarios/panda-joint-limit.toml's motion: the tool along ``line`` (m) at constant
    orientation, raised-cosine profile over ``steps`` ticks, from the scenario's start."""
    start = arm.forward(LINE_START)
    for k in range(steps):
        target = start.copy()
        target[:3, 3] += 0.5 * (1 - np.cos(np.pi * (k + 1) / steps)) * np.asarray(line)
        yield target


def test_the_pose_tracker_keeps_position_first_when_a_frozen_joint_leaves_too_few():
    # Elbow frozen: the shoulder–wrist distance is fixed, so along the line position and
    # orientation cannot both be met; levels [position] > [orientation] keep the position,
    # the orientation gives way; one level trades some of each.
    arm = panda()
    levels = windup.PoseTracker(arm, Q=[1.0] * 6, R=[1e-9] * 7, method="prioritized", refine=2, levels=[[0, 1, 2], [3, 4, 5]])
    flat = windup.PoseTracker(arm, Q=[1.0] * 6, R=[1e-9] * 7, refine=2)
    worst = {"levels": [0.0, 0.0], "flat": [0.0, 0.0]}
    for name, tracker in (("levels", levels), ("flat", flat)):
        tracker.freeze(3, LINE_START[3])
        q = LINE_START.copy()
        for target in line_targets(arm, [0.0, 0.0, -0.15], 300):
            q = tracker.step(q, target, 0.005)
            assert q[3] == LINE_START[3]
            err = arm.output_error(target, arm.forward(q))
            worst[name] = [max(worst[name][0], np.linalg.norm(err[:3])), max(worst[name][1], np.linalg.norm(err[3:]))]
    assert worst["levels"][0] < 1e-9 and worst["levels"][1] > 1e-2
    assert worst["flat"][0] > 1e-4


def test_the_pose_tracker_keeps_its_acceleration_limit_and_brakes_for_the_stop():
    # Joint 1 runs into its stop a third of the way along the line: with the acceleration
    # limit it must arrive slow enough to stop there (a position box alone would stop it dead).
    arm = windup.SerialArm.from_urdf(PANDA, "panda_link0", "panda_hand_tcp")
    tracker = windup.PoseTracker(arm, Q=[1.0] * 6, R=[1e-9] * 7, method="prioritized", refine=2,
                                 levels=[[0, 1, 2], [3, 4, 5]], max_acceleration=ACCELERATION)
    q, v, dt = LINE_START.copy(), np.zeros(7), 0.001
    on_stop, worst = 0, 0.0
    for target in line_targets(arm, [-0.134, -0.377, 0.0], 1500):
        nxt = tracker.step(q, target, dt)
        v_new = (nxt - q) / dt
        np.testing.assert_allclose(tracker.velocity, v_new, rtol=0, atol=1e-9)
        assert np.all(np.abs(v_new - v) <= ACCELERATION * dt * (1 + 1e-9) + 1e-9)
        assert np.all(nxt <= arm.upper) and np.all(nxt >= arm.lower)
        q, v = nxt, v_new
        on_stop += q[0] > arm.upper[0] - 1e-5  # braking in whole ticks stops it 2e-6 short
        worst = max(worst, np.linalg.norm(arm.output_error(target, arm.forward(q))[:3]))
    assert on_stop > 100 and worst < 1e-9


def test_the_pose_tracker_takes_given_limits_and_a_posture():
    arm = panda()
    # Joint 3's given range stops the posture's pull on it at 0.05 rad (unbound it goes to 0.128).
    lower, upper = arm.lower + 0.1, arm.upper - 0.1
    upper[2] = READY[2] + 0.05
    posture = READY + np.array([0.0, 0.0, 0.6, 0.0, 0.0, 0.0, 0.0])
    tracker = windup.PoseTracker(
        arm, Q=[1.0] * 6, R=[1e-9] * 7, method="prioritized", levels=[[0, 1, 2, 3, 4, 5]],
        posture=posture, lower=lower, upper=upper, max_rate=arm.max_rate / 2,
    )
    goal = arm.forward(READY)
    q = READY.copy()
    for _ in range(400):
        nxt = tracker.step(q, goal, 0.01)
        assert np.all(np.abs(nxt - q) <= arm.max_rate / 2 * 0.01 * (1 + 1e-12))
        assert np.all(nxt >= lower) and np.all(nxt <= upper)
        q = nxt
    # The pose held while the self-motion went toward the posture, as far as joint 3's bound.
    assert np.linalg.norm(arm.output_error(goal, arm.forward(q))) < 1e-9
    assert q[2] == upper[2]
    assert np.linalg.norm(q - posture) < np.linalg.norm(READY - posture) - 0.02


def test_the_pose_tracker_brings_a_joint_outside_its_range_back_at_its_acceleration_limit():
    # 10 mrad past joint 1's stop, at rest: without the acceleration limit the step would jump
    # back at the full rate; with it the velocity grows by at most a·dt a tick.
    arm = windup.SerialArm.from_urdf(PANDA, "panda_link0", "panda_hand_tcp")
    tracker = windup.PoseTracker(arm, Q=[1.0] * 6, R=[1e-9] * 7, max_acceleration=ACCELERATION)
    q = LINE_START.copy()
    q[0] = arm.upper[0] + 0.01
    goal = arm.forward(q)
    v, dt = np.zeros(7), 0.001
    for _ in range(200):
        nxt = tracker.step(q, goal, dt)
        v_new = (nxt - q) / dt
        assert np.all(np.abs(v_new - v) <= ACCELERATION * dt * (1 + 1e-9) + 1e-9)
        assert nxt[0] <= q[0] + 1e-15  # never further out
        q, v = nxt, v_new
    assert q[0] <= arm.upper[0] + 1e-9


def test_a_frozen_joint_goes_to_its_value_at_the_rate_limit_and_unfreezes():
    arm = panda()
    tracker = windup.PoseTracker(arm, Q=[1.0] * 6, R=[1e-9] * 7)
    q = READY.copy()
    tracker.freeze(3, READY[3] - 0.05)
    goal = arm.forward(READY)
    for _ in range(10):
        nxt = tracker.step(q, goal, 0.01)
        assert abs(nxt[3] - q[3]) <= arm.max_rate[3] * 0.01 * (1 + 1e-12)
        q = nxt
    assert q[3] == READY[3] - 0.05
    tracker.unfreeze(3)
    q = tracker.step(q, goal, 0.01)
    assert q[3] != READY[3] - 0.05  # free again: the pose pulls it back


def test_the_pose_tracker_refuses_bad_options():
    arm = panda()
    with pytest.raises(ValueError, match="levels need method"):
        windup.PoseTracker(arm, Q=[1.0] * 6, R=[1.0] * 7, levels=[[0, 1, 2]])
    with pytest.raises(ValueError, match="max_acceleration has 6 entries"):
        windup.PoseTracker(arm, Q=[1.0] * 6, R=[1.0] * 7, max_acceleration=[1.0] * 6)
    with pytest.raises(ValueError, match="must be > 0"):
        windup.PoseTracker(arm, Q=[1.0] * 6, R=[1.0] * 7, max_acceleration=[1.0] * 6 + [0.0])
    with pytest.raises(ValueError, match="joint 0: lower 1 > upper 0"):
        windup.PoseTracker(arm, Q=[1.0] * 6, R=[1.0] * 7, lower=[1.0] * 7, upper=[0.0] * 7)
    with pytest.raises(ValueError, match=r"max_rate\[2\] = 0 must be > 0"):
        windup.PoseTracker(arm, Q=[1.0] * 6, R=[1.0] * 7, max_rate=[1.0, 1.0, 0.0, 1.0, 1.0, 1.0, 1.0])
    with pytest.raises(ValueError, match="posture has 3 entries"):
        windup.PoseTracker(arm, Q=[1.0] * 6, R=[1.0] * 7, posture=[0.0] * 3)
    t = windup.PoseTracker(arm, Q=[1.0] * 6, R=[1.0] * 7)
    with pytest.raises(ValueError, match="joint = 7 must be an index from 0 to 6"):
        t.freeze(7, 0.0)
    with pytest.raises(ValueError, match="joint = -1 must be an index from 0 to 6"):
        t.freeze(-1, 0.0)
    with pytest.raises(ValueError, match="must be finite"):
        t.freeze(1, float("nan"))
    with pytest.raises(ValueError, match=r"in joint 3's range \[-3.0718, -0.0698\]"):
        t.freeze(3, 1.0)
    t.freeze(1, 0.2)
    t.reset()  # a new run: nothing frozen
    q = t.step(READY, arm.forward(READY + 0.1), 0.01)
    assert q[1] != 0.2
