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

``T``, ``tau`` and ``xi`` are the thesis's. The positions of a plan do not depend on ``tau``
(only its torques do): at ``tau = 0.01`` s the 0.5 s swing asks 296 N m of the shoulder lift
(the plan's torques, ``acmpc plan --robot ur5``), twice the UR5's 150 N m rating and more
in a closed loop's first periods; a real wipe takes longer (at ``tau = 0.04`` s, 2 s, the
plan's largest torque is 47 N m, gravity included). Every angle of the start, the target
and the plan lies inside the joint limits (the tests check the plan).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from acmpc_lib.arm.model import ArmModel
from acmpc_lib.errors import ProblemDefinitionError
from acmpc_lib.tasks.sliding import TaskConfig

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
    overrides: any other :class:`TaskConfig` field (``xi``, ``T``, ``tau``, ``start``...).

    Raises
    ------
    ProblemDefinitionError: the arm is not a six-joint arm with a 3-D contact point, or the
        start or the target puts the tool below the table or outside the joint limits.
    """
    if arm is None:
        from acmpc_lib.arm.pinocchio_arm import course_robot

        arm = course_robot("ur5")
    if int(arm.n) != 6 or int(arm.dim) != 3:
        raise ProblemDefinitionError(
            f"the UR5 wipe needs a six-joint arm with a 3-D contact point, got n = {arm.n}, "
            f"dim = {arm.dim} ({arm!r}).", term="ur5_wipe_task",
            hint="pass course_robot('ur5'), or build your own TaskConfig.")
    fields: dict[str, Any] = {"start": START, "target": TARGET, "table_height": TABLE_HEIGHT}
    fields.update(overrides)
    config = TaskConfig(arm=arm, **fields)
    limits = arm.joint_limits
    for name in ("start", "target"):
        q = np.asarray(getattr(config, name), float)
        gap = float(np.asarray(arm.table_distance(q, config.table_height)))
        if gap < 0:
            raise ProblemDefinitionError(
                f"the {name} {np.round(q, 4).tolist()} rad puts the tool {-gap:.3f} m below "
                f"the table (height {config.table_height} m).", term="ur5_wipe_task",
                hint=f"choose another {name} or a lower table.")
        if np.any(limits.violation(q) > 0):
            raise ProblemDefinitionError(
                f"the {name} {np.round(q, 4).tolist()} rad is outside the joint limits.",
                term="ur5_wipe_task", hint=f"choose a {name} inside the limits.")
    return config
