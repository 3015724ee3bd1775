"""The sliding task (5.5) for the UR5 (``data/robots/ur5.urdf``): the tool wipes a table.

The same problem as the thesis's, on six joints and a 3-D contact point (the tool flange's
centre, frame ``"ee"``); only the start, the target and the table are chosen here:

* ``start = (0.7, -1.0, 1.5, -pi/2 - 0.5, -pi/2, 0)`` [rad]: the arm turned 0.7 rad to one
  side (shoulder pan), elbow up, the wrist keeping the flange level and facing down; the
  tool at about ``(0.44, 0.51, 0.18)`` m.
* ``target``: the same pose turned to ``-0.7`` rad, the tool at about ``(0.58, -0.35, 0.18)``
  m (the shoulder's 0.136 m offset makes the two sides asymmetric).
* ``table_height = 0.05`` m: the tool's height limit, 0.13 m below the start and the target.
  Nothing blocks a straight swing at 0.18 m: the pull-to-table term ``xi D_c^2`` brings the
  tool down, and the table's inequality holds it on the surface while it crosses (the plan
  with the thesis's ``xi = 0.025`` slides over about half of its 50 steps).

``T`` and ``xi`` are the thesis's; the period is the wipe's, ``WIPE_TAU = 0.025`` s (the 50
steps take 1.25 s). The positions of a plan do not depend on ``tau`` (only its torques do): at
the thesis's ``tau = 0.01`` s the 0.5 s swing asks 296 N m of the shoulder lift, twice the
UR5's 150 N m rating, while at 0.025 s every planned torque stays within its rating
(:func:`acmpc_lib.studies.wipe.torque_use`; chapter 12's Exercise 12.2 finds the shortest
such period). Pass ``tau=0.01`` for the thesis's period. Every angle of the start, the target
and the plan lies inside the joint limits (the tests check the plan).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from acmpc_lib.arm.model import ArmModel
from acmpc_lib.tasks.sliding import TaskConfig, chosen_task

#: The closed-loop wipe of chapter 12 (:mod:`acmpc_lib.studies.wipe`): the control period
#: [s] (the 50 steps take 1.25 s; the plan's and the closed loops' torques fit the UR5's
#: ratings), the torque noise per joint as a fraction of its rated torque, and the push on
#: the tool [N] (against the wipe's motion along the table) during a window [s] (the
#: thesis's 0.07-0.08 s).
WIPE_TAU = 0.025
NOISE_FRACTION = 0.005
PUSH_FORCE = (0.0, 300.0, 0.0)
PUSH_WINDOW = (0.07, 0.08)
#: The wipe's start and target [rad] and table height [m] (module docstring).
_ELBOW_UP = (-1.0, 1.5, -math.pi / 2 + 1.0 - 1.5, -math.pi / 2, 0.0)
START = (0.7, *_ELBOW_UP)
TARGET = (-0.7, *_ELBOW_UP)
TABLE_HEIGHT = 0.05


def ur5_wipe_task(arm: ArmModel | None = None, **overrides: Any) -> TaskConfig:
    """The UR5's wipe (module docstring) as a :class:`~acmpc_lib.tasks.sliding.TaskConfig`.

    Parameters
    ----------
    arm: a model with ``n = 6`` and ``dim = 3``; default a fresh ``course_robot("ur5")``
        (needs pinocchio). The caller owns it.
    overrides: any other :class:`TaskConfig` field (``xi``, ``T``, ``tau``, ``start``...);
        ``tau`` defaults to ``WIPE_TAU`` (module docstring), the others to the thesis's.

    Raises
    ------
    ProblemDefinitionError: the arm is not a six-joint arm with a 3-D contact point, or the
        start or the target puts the tool below the table or outside the joint limits.
    """
    fields: dict[str, Any] = {"start": START, "target": TARGET, "table_height": TABLE_HEIGHT,
                              "tau": WIPE_TAU}
    fields.update(overrides)
    return chosen_task(arm, "ur5", 6, 3, "a six-joint arm with a 3-D contact point", fields,
                       "ur5_wipe_task")


def tool_tilt(arm: Any, q: np.ndarray) -> np.ndarray:
    """How far the tool leans from pointing straight down [rad], ``(..., n) -> (...)``: the
    angle between the contact frame's axis 2 (out of the UR5's flange, ``"ee"``) and the
    world's ``-z`` (the table's inward normal). ``arm``: a :class:`PinocchioArm` (it needs
    :meth:`~acmpc_lib.arm.pinocchio_arm.PinocchioArm.contact_rotation`)."""
    axis = np.asarray(arm.contact_rotation(q))[..., :, 2]
    # atan2 of the sine and cosine: accurate near zero, where arccos(cos) loses half the digits
    return np.arctan2(np.linalg.norm(axis[..., :2], axis=-1), -axis[..., 2])
