"""MuJoCo models as allocation problems: a multirotor's effectiveness from its rotor sites, an
arm's site Jacobian with its joint and actuator limits."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

MODELS = Path(__file__).parent / "models"


def model_path(name: str) -> Path:
    """A model shipped with the package (``iris_quad_x``, ``iris_hexa_x``)."""
    path = MODELS / f"{name}.xml"
    if not path.is_file():
        known = sorted(p.stem for p in MODELS.glob("*.xml"))
        raise ValueError(f"no model {name!r}; shipped: {known}")
    return path


def load(name: str) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(model_path(name)))


def custom_numeric(model: mujoco.MjModel, name: str) -> np.ndarray:
    """A ``<custom><numeric>`` entry of the model."""
    i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, name)
    if i < 0:
        raise KeyError(f"model has no custom numeric {name!r}")
    start, size = model.numeric_adr[i], model.numeric_size[i]
    return np.array(model.numeric_data[start : start + size])


@dataclass
class Rotors:
    """A multirotor's allocation problem, read from the model.

    ``wrench`` (6 × n) maps the actuators' controls to (τx, τy, τz, fx, fy, fz) about the body's
    centre of mass in body coordinates (x forward, y left, z up); ``lower``/``upper`` are the
    actuators' ``ctrlrange``; ``yaw_moment`` each thruster's yaw moment per unit thrust."""

    body: int
    actuators: np.ndarray
    wrench: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    yaw_moment: np.ndarray
    names: list

    @property
    def n(self) -> int:
        return len(self.actuators)

    def rows4(self) -> np.ndarray:
        """(τx, τy, τz, thrust along body z): the rows a coplanar multirotor can act on."""
        return self.wrench[[0, 1, 2, 5]]

    def rows_px4(self) -> np.ndarray:
        """PX4's six rows in its body frame (forward, right, down): y and z axes flip sign."""
        return np.diag([1.0, -1.0, -1.0, 1.0, -1.0, -1.0]) @ self.wrench


def _quat_to_mat(q: np.ndarray) -> np.ndarray:
    m = np.zeros(9)
    mujoco.mju_quat2Mat(m, np.asarray(q, dtype=float))
    return m.reshape(3, 3)


def rotor_effectiveness(model: mujoco.MjModel, body: str = "vehicle") -> Rotors:
    """The effectiveness of every site actuator on ``body``.

    A site actuator with gear (g_f, g_τ) applies force R_s·g_f·u and torque R_s·g_τ·u at the
    site; about the centre of mass that is the force and r × force + torque, r the site's offset
    from the body's CoM. Only plain force actuators (gain × ctrl, no bias, no dynamics) are
    accepted: anything else would not be linear in ctrl."""
    b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
    if b < 0:
        raise ValueError(f"model has no body {body!r}")
    if np.any(model.body_iquat[b] != [1.0, 0.0, 0.0, 0.0]):
        raise ValueError("body's inertial frame must be aligned with the body frame")
    cols, acts, names, km = [], [], [], []
    for a in range(model.nu):
        if model.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_SITE:
            continue
        site = model.actuator_trnid[a, 0]
        if model.site_bodyid[site] != b:
            continue
        if (model.actuator_dyntype[a] != mujoco.mjtDyn.mjDYN_NONE
                or model.actuator_biastype[a] != mujoco.mjtBias.mjBIAS_NONE
                or model.actuator_gaintype[a] != mujoco.mjtGain.mjGAIN_FIXED):
            raise ValueError(f"actuator {a} is not a plain force source (gain × ctrl)")
        if not model.actuator_ctrllimited[a]:
            raise ValueError(f"actuator {a} has no ctrlrange: a thruster needs its limits")
        gain = model.actuator_gainprm[a, 0]
        rot = _quat_to_mat(model.site_quat[site])
        force = rot @ model.actuator_gear[a, :3] * gain
        moment = rot @ model.actuator_gear[a, 3:] * gain
        arm = model.site_pos[site] - model.body_ipos[b]
        cols.append(np.concatenate([np.cross(arm, force) + moment, force]))
        acts.append(a)
        axis = force / np.linalg.norm(force)
        km.append(float(moment @ axis) / np.linalg.norm(force))
        names.append(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a))
    if not cols:
        raise ValueError(f"no site actuators on body {body!r}")
    acts = np.array(acts)
    return Rotors(
        body=b,
        actuators=acts,
        wrench=np.array(cols).T,
        lower=model.actuator_ctrlrange[acts, 0].copy(),
        upper=model.actuator_ctrlrange[acts, 1].copy(),
        yaw_moment=np.array(km),
        names=names,
    )


@dataclass
class ArmProblem:
    """One tick of an arm's allocation problem at the current state: J (6 × nv rows v, ω in the
    world frame, from ``mj_jacSite``), the joint ranges and the actuators' control ranges."""

    jacobian: np.ndarray
    joint_lower: np.ndarray
    joint_upper: np.ndarray
    ctrl_lower: np.ndarray
    ctrl_upper: np.ndarray


def arm_problem(model: mujoco.MjModel, data: mujoco.MjData, site: str) -> ArmProblem:
    """The site's Jacobian (needs ``mj_forward`` or a step on ``data``) and the limits of the
    model's hinge and slide joints (unlimited joints get ±inf)."""
    s = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
    if s < 0:
        raise ValueError(f"model has no site {site!r}")
    jacp = np.zeros((3, model.nv))
    jacr = np.zeros((3, model.nv))
    mujoco.mj_jacSite(model, data, jacp, jacr, s)
    lo = np.full(model.njnt, -np.inf)
    hi = np.full(model.njnt, np.inf)
    limited = model.jnt_limited.astype(bool)
    lo[limited] = model.jnt_range[limited, 0]
    hi[limited] = model.jnt_range[limited, 1]
    clo = np.where(model.actuator_ctrllimited.astype(bool), model.actuator_ctrlrange[:, 0], -np.inf)
    chi = np.where(model.actuator_ctrllimited.astype(bool), model.actuator_ctrlrange[:, 1], np.inf)
    return ArmProblem(np.vstack([jacp, jacr]), lo, hi, clo, chi)
