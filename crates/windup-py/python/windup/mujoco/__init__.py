"""windup on a physics engine: MuJoCo models as allocation problems, and closed-loop runs.

Needs the ``mujoco`` extra (``pip install windup-allocation[mujoco]``). ``rotor_effectiveness``
reads a multirotor's effectiveness matrix from its site actuators (positions, axes, the gear's
yaw moment, ``ctrlrange``); ``arm_problem`` an arm's site Jacobian (``mj_jacSite``), joint ranges
and actuator limits; ``multirotor.fly`` runs one allocation case in a MuJoCo loop at the model's
timestep. ``python -m windup.mujoco RUN --out DIR`` writes a run's CSVs, summary and figure.
"""

from ._model import ArmProblem, Rotors, arm_problem, load, model_path, rotor_effectiveness
from .multirotor import CASES, LEVELS, fly, metrics

__all__ = ["ArmProblem", "Rotors", "arm_problem", "load", "model_path", "rotor_effectiveness", "CASES", "LEVELS", "fly", "metrics"]
