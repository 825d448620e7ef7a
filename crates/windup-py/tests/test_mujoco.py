"""windup.mujoco: allocation problems read from MuJoCo models, and closed loops on the engine.

Every figure asserted here is measured from the engine's state (data.qpos), not from the
allocator's report. Runs are shortened (a few seconds after the failure) to keep the suite fast.
"""

import json

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from windup.mujoco import __main__ as cli  # noqa: E402
from windup.mujoco import arm_problem, fly, load, metrics, rotor_effectiveness  # noqa: E402

FAIL = 1.0


def test_quad_effectiveness_from_rotor_sites():
    r = rotor_effectiveness(load("iris_quad_x"))
    # iris.sdf rotor poses: τx = y·f, τy = −x·f, yaw ±0.06 per newton, thrust along z.
    xy = np.array([[0.13, -0.22], [-0.13, 0.20], [0.13, 0.22], [-0.13, -0.20]])
    np.testing.assert_allclose(r.wrench[0], xy[:, 1])
    np.testing.assert_allclose(r.wrench[1], -xy[:, 0])
    np.testing.assert_allclose(r.wrench[2], [-0.06, -0.06, 0.06, 0.06])
    np.testing.assert_allclose(r.wrench[3:5], 0.0)
    np.testing.assert_allclose(r.wrench[5], 1.0)
    np.testing.assert_allclose(r.upper, 5.84e-6 * 1100.0**2)
    np.testing.assert_allclose(r.yaw_moment, [-0.06, -0.06, 0.06, 0.06])


def test_arm_problem_jacobian_matches_the_engine_by_finite_differences():
    xml = """<mujoco><compiler angle="radian"/><worldbody><body><joint name="a" type="hinge" axis="0 0 1" range="-1 1"/>
      <geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.02"/>
      <body pos="0.5 0 0"><joint name="b" type="hinge" axis="0 1 0" range="-2 0.5"/>
      <geom type="capsule" fromto="0 0 0 0.4 0 0" size="0.02"/><site name="tip" pos="0.4 0 0"/>
      </body></body></worldbody>
      <actuator><position joint="a" ctrlrange="-1 1"/><position joint="b" ctrlrange="-2 0.5"/></actuator></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    data.qpos[:] = [0.3, -0.4]
    mujoco.mj_forward(model, data)
    p = arm_problem(model, data, "tip")
    base = data.site_xpos[0].copy()
    for j in range(2):
        data.qpos[j] += 1e-6
        mujoco.mj_forward(model, data)
        np.testing.assert_allclose((data.site_xpos[0] - base) / 1e-6, p.jacobian[:3, j], atol=1e-5)
        data.qpos[j] -= 1e-6
    np.testing.assert_allclose(p.joint_lower, [-1.0, -2.0])
    np.testing.assert_allclose(p.joint_upper, [1.0, 0.5])
    np.testing.assert_allclose(p.ctrl_upper, [1.0, 0.5])


@pytest.fixture(scope="module")
def hexa():
    return {case: metrics(fly("iris_hexa_x", case, duration=5.0, fail_time=FAIL))
            for case in ["clip", "px4-desaturation", "active-set", "prioritized"]}


@pytest.mark.parametrize("case", ["active-set", "prioritized"])
def test_hexa_motor_loss_exact_and_prioritised_hold_position_and_attitude(hexa, case):
    m = hexa[case]
    assert m["status"] == "ok"
    assert m["max_position_error_m"] < 0.3
    assert m["max_tilt_deg"] < 15.0
    assert m["commands_in_range"] and m["commands_in_slew"]


def test_hexa_motor_loss_baselines_measured_beside(hexa):
    # Measured, not targets: clipping loses altitude, the PX4-style mixer (airmode off) crashes
    # in this run; both keep their commands inside range and slew.
    for case in ["clip", "px4-desaturation"]:
        m = hexa[case]
        assert m["commands_in_range"] and m["commands_in_slew"]
        assert m["max_position_error_m"] > hexa["active-set"]["max_position_error_m"]


@pytest.fixture(scope="module")
def quad_reduced_attitude():
    run = fly("iris_quad_x", "reduced-attitude", duration=FAIL + 10.0, fail_time=FAIL)
    return run, metrics(run)


def test_quad_motor_loss_reduced_attitude_stays_up_spinning_and_returns(quad_reduced_attitude):
    # What holds: aloft the 10 s after the loss, spinning (yaw given up), back at the setpoint.
    run, m = quad_reduced_attitude
    assert m["status"] == "ok" and run.t[-1] >= FAIL + 10.0 - 1e-9
    assert abs(m["mean_yaw_rate_rad_s"]) > 5.0
    assert np.all(np.abs(run.qpos[-400:, :3] - run.setpoint).max(axis=0) < 0.2)  # the last second
    assert m["commands_in_range"] and m["commands_in_slew"]


@pytest.mark.xfail(strict=True, reason="not met for a front rotor: the vehicle drops about 0.7 m while "
                   "it spins up after the loss (see docs/closed-loop.md)")
def test_quad_motor_loss_reduced_attitude_holds_altitude(quad_reduced_attitude):
    assert quad_reduced_attitude[1]["max_altitude_error_m"] < 0.5


@pytest.mark.parametrize("dead", [1, 3])
def test_quad_rear_motor_loss_reduced_attitude_holds_altitude(dead):
    # A rear rotor lost (the Iris's rear arms are shorter): the altitude target holds.
    run = fly("iris_quad_x", "reduced-attitude", duration=FAIL + 10.0, fail_time=FAIL, dead=dead)
    m = metrics(run)
    assert m["status"] == "ok" and run.t[-1] >= FAIL + 10.0 - 1e-9
    assert m["max_altitude_error_m"] < 0.5
    assert abs(m["mean_yaw_rate_rad_s"]) > 5.0
    assert m["commands_in_range"] and m["commands_in_slew"]


def test_fly_refuses_a_motor_the_vehicle_does_not_have():
    with pytest.raises(ValueError, match="motor 4 does not exist"):
        fly("iris_quad_x", "reduced-attitude", duration=0.1, fail_time=0.05, dead=4)


def test_cli_motor_picks_the_motor_that_dies(tmp_path):
    # The run's loss is at 2 s: 0.2 s past it, motor 1's commands are zero, the side rotors' (2, 3) not.
    summary = cli.run("quad-motor-loss", tmp_path, allocator="reduced-attitude", duration=2.2, motor=1)
    assert summary["failure"]["motor"] == 1 and summary["command"].endswith("--motor 1")
    rows = np.loadtxt(tmp_path / "reduced-attitude.csv", delimiter=",", skiprows=1)
    after = rows[rows[:, 0] > 2.0 + 1e-9]
    assert len(after) > 0 and np.all(after[:, 9] == 0.0) and np.all(after[:, 10:12] > 0.0)
    with pytest.raises(SystemExit, match="no motor 4"):
        cli.run("quad-motor-loss", tmp_path, allocator="reduced-attitude", duration=0.1, motor=4)


def test_cli_writes_state_csv_and_summary(tmp_path):
    summary = cli.run("hexa-motor-loss", tmp_path, allocator="active-set", duration=2.5)
    rows = np.loadtxt(tmp_path / "active-set.csv", delimiter=",", skiprows=1)
    header = (tmp_path / "active-set.csv").read_text().splitlines()[0].split(",")
    assert header[:8] == ["t", "x", "y", "z", "qw", "qx", "qy", "qz"] and len(header) == 14
    assert rows.shape[0] == 1001 and rows.shape[1] == 14
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk["limits"]["slew_N_per_s"] == summary["limits"]["slew_N_per_s"] > 0
    assert on_disk["cases"][0]["case"] == "active-set"
    assert (tmp_path / "hexa-motor-loss.png").stat().st_size > 0


# The Panda: the engine's model is the package's panda.urdf, whose kinematics and limits must be
# the project's (crates/windup-urdf/robots/panda.urdf) and whose engine pose must be the chain's.
PROJECT_PANDA = __import__("pathlib").Path(__file__).resolve().parents[3] / "crates" / "windup-urdf" / "robots" / "panda.urdf"


def test_panda_model_is_the_projects_panda_with_inertials_and_the_engine_agrees():
    import windup
    from windup.mujoco import arm

    ours = windup.SerialArm.from_urdf(arm.URDF, "panda_link0", arm.TOOL)
    project = windup.SerialArm.from_urdf(PROJECT_PANDA, "panda_link0", "panda_hand_tcp")
    for name in ("lower", "upper", "max_rate"):
        np.testing.assert_array_equal(getattr(ours, name), getattr(project, name))
    model = arm.panda_model()
    data = mujoco.MjData(model)
    tool = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, arm.TOOL)
    rng = np.random.default_rng(7)
    for _ in range(20):
        q = rng.uniform(ours.lower, ours.upper)
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        pose = project.forward(q)
        np.testing.assert_allclose(ours.forward(q), pose, atol=1e-12)
        np.testing.assert_allclose(data.xpos[tool], pose[:3, 3], atol=1e-12)
        np.testing.assert_allclose(data.xmat[tool].reshape(3, 3), pose[:3, :3], atol=1e-12)
    assert abs(model.body_mass.sum() - 17.4219) < 1e-4  # the links' published masses and the hand
    np.testing.assert_allclose(model.jnt_actfrcrange[:, 1], arm.TORQUE_LIMIT)


@pytest.fixture(scope="module")
def panda_line():
    from windup.mujoco import arm

    return arm.metrics(arm.run_case("panda-line", "windup", duration=1.2))


def test_panda_line_tool_stays_on_the_line_with_the_base_joint_on_its_stop(panda_line):
    m = panda_line
    assert m["time_on_joint1_stop_s"] > 0.3
    assert m["max_distance_to_line_on_stop_m"] < 5e-3
    assert m["max_distance_to_line_m"] < 5e-3
    # In the engine, not only in the commands.
    assert m["max_position_limit_excess_rad"] <= 0.0
    assert m["max_velocity_limit_excess_rad_s"] <= 0.0


def test_panda_line_mink_measured_beside():
    pytest.importorskip("mink")
    from windup.mujoco import arm

    m = arm.metrics(arm.run_case("panda-line", "mink", duration=1.2))
    # mink keeps its configuration limit (with the same margin) in the engine too.
    assert m["max_position_limit_excess_rad"] <= 0.0
    assert m["time_on_joint1_stop_s"] > 0.3 and m["max_distance_to_line_m"] < 5e-3


def test_panda_jam_keeps_the_tool_on_the_line_and_gives_up_orientation():
    from windup.mujoco import arm

    m = arm.metrics(arm.run_case("panda-jam", "windup", duration=1.2))
    assert m["max_distance_to_line_m"] < 5e-3
    assert m["final_orientation_error_deg"] > 1.0  # the jammed elbow leaves five freedoms
    assert m["max_position_limit_excess_rad"] <= 0.0 and m["max_velocity_limit_excess_rad_s"] <= 0.0


def test_cli_writes_the_pandas_state_csv_and_summary(tmp_path):
    summary = cli.run("panda-jam", tmp_path, allocator="windup", duration=0.5)
    header = (tmp_path / "windup.csv").read_text().splitlines()[0].split(",")
    assert header == ["t", "tool_x", "tool_y", "tool_z"] + [f"q{i}" for i in range(1, 8)] + [f"dq{i}" for i in range(1, 8)]
    rows = np.loadtxt(tmp_path / "windup.csv", delimiter=",", skiprows=1)
    assert rows.shape == (500, 18)
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk["limits"]["torque_Nm"] == summary["limits"]["torque_Nm"] == [87.0] * 4 + [12.0] * 3
    assert on_disk["jam"] == {"joint": 4, "time_s": 0.4}
    assert (tmp_path / "panda-jam.png").stat().st_size > 0
