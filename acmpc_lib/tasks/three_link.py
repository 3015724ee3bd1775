"""The sliding task (5.5) for the course's three-link planar arm (issue 27's n-joint check).

The two-link task (:class:`~acmpc_lib.tasks.sliding.TaskConfig`'s defaults) is left as it
is; this module chooses a start, a target and a table that the three-link arm
(``data/robots/three_link_planar.urdf``: links 0.40, 0.35, 0.25 m, reach 1.0 m like the
thesis's arm, joint limits +-170 degrees, ``q = 0`` hanging straight down) can reach, as the
same kind of motion:

* ``start = (pi/2, 0, 0)`` [rad]: the arm stretched horizontally to the right, the contact
  point at ``(1.0, 0.0)`` m (the two-link task's start).
* ``target = (-pi/2, pi/2, 0)`` [rad]: link 1 pointing left, links 2 and 3 hanging straight
  down, the contact point at ``(-0.40, -0.60)`` m (the two-link target's "link 1 left, the
  rest down").
* ``table_height = -0.65`` m for the contact point (the two-link task's table): 0.35 m above
  the lowest point the arm can reach, 5 cm below the target. Swinging from start to target
  needs link 1 to pass straight down, where the stretched arm would be 0.35 m into the
  table: the plan bends the arm and slides along the table, as on the two-link arm.

Every angle of the start and target lies inside the joint limits, and so does the plan the
multistart finds (the tests check it). ``T``, ``tau`` and ``xi`` are the thesis's.
"""

from __future__ import annotations

import math
from typing import Any

from acmpc_lib.arm.model import ArmModel
from acmpc_lib.errors import ProblemDefinitionError
from acmpc_lib.tasks.sliding import TaskConfig, chosen_task

#: The three-link task's start and target [rad] and table height [m] (module docstring).
START = (math.pi / 2, 0.0, 0.0)
TARGET = (-math.pi / 2, math.pi / 2, 0.0)
TABLE_HEIGHT = -0.65


def three_link_task(arm: ArmModel | None = None, **overrides: Any) -> TaskConfig:
    """The sliding task for a three-joint planar arm (module docstring), as a
    :class:`~acmpc_lib.tasks.sliding.TaskConfig`.

    Parameters
    ----------
    arm: a model with ``n = 3`` and ``dim = 2``; default a fresh
        ``course_robot("three-link-planar")`` (needs pinocchio). The caller owns it.
    overrides: any other :class:`TaskConfig` field (``xi``, ``T``, ``tau``, ``start``...).

    Raises
    ------
    ProblemDefinitionError: the arm is not a planar three-joint arm, or the start or the
        target puts the contact point below the table or outside the joint limits.
    """
    fields: dict[str, Any] = {"start": START, "target": TARGET, "table_height": TABLE_HEIGHT}
    fields.update(overrides)
    return chosen_task(arm, "three-link-planar", 3, 2, "a planar arm of three joints", fields,
                       "three_link_task")


def course_task(arm: ArmModel, **overrides: Any) -> TaskConfig:
    """The sliding task for ``arm``: the thesis's task (:class:`TaskConfig`'s defaults) on a
    planar arm of two joints, :func:`three_link_task` on one of three, the UR5's wipe
    (:func:`acmpc_lib.tasks.ur5.ur5_wipe_task`) on a six-joint arm with a 3-D contact point
    (its start and target are the UR5's: another such arm is checked against them).

    Raises
    ------
    ProblemDefinitionError: for any other arm (no start, target and table are chosen for it).
    """
    n, dim = int(arm.n), int(arm.dim)
    if dim == 2 and n == 2:
        return TaskConfig(arm=arm, **overrides)
    if dim == 2 and n == 3:
        return three_link_task(arm, **overrides)
    if dim == 3 and n == 6:
        from acmpc_lib.tasks.ur5 import ur5_wipe_task

        return ur5_wipe_task(arm, **overrides)
    raise ProblemDefinitionError(
        f"no sliding task is chosen for {arm!r} ({n} joints, a {dim}-D contact point): the "
        "course has tasks for planar arms of 2 and 3 joints and for the UR5 (6 joints, "
        "3-D).", term="robot",
        hint="use two-link, three-link-planar, ur5 or a URDF of such an arm, or build a "
        "TaskConfig with your own start, target and table.")
