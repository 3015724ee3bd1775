"""Robots by name or by URDF path: what the command line's ``--robot`` accepts.

* ``"two-link"``: the exact two-link model of the thesis (:class:`TwoLinkArm`, no pinocchio
  needed). Its URDF twin, ``course_robot("two-link")``, gives the same numbers to ~1e-13.
* ``"three-link-planar"``: ``course_robot("three-link-planar")`` (pinocchio).
* ``"ur5"``: ``course_robot("ur5")`` (pinocchio; six joints, a 3-D contact point; its task is
  :func:`acmpc_lib.tasks.ur5.ur5_wipe_task`).
* the path of a ``.urdf`` file: :func:`urdf_robot`.
"""

from __future__ import annotations

from pathlib import Path

from acmpc_lib.arm.model import ArmModel
from acmpc_lib.errors import ProblemDefinitionError

#: The robots known by name (every other spec must be a ``.urdf`` path).
ROBOT_NAMES = ("two-link", "three-link-planar", "ur5")
#: The URDF frame used as the contact point when the file has it (the course's URDFs do).
CONTACT_FRAME = "ee"


def check_robot_spec(spec: str) -> str:
    """``spec`` if it names a robot of :data:`ROBOT_NAMES` or an existing ``.urdf`` file
    (cheap: the file is not read); else :class:`ProblemDefinitionError` saying what to pass."""
    text = str(spec).strip()
    if text in ROBOT_NAMES:
        return text
    if not text.lower().endswith(".urdf"):
        raise ProblemDefinitionError(
            f"unknown robot {text[:80]!r}.", term="robot",
            hint=f"use one of {', '.join(ROBOT_NAMES)} or the path of a .urdf file.")
    if not Path(text).is_file():
        raise ProblemDefinitionError(f"no URDF file at {text[:200]!r}.", term="robot",
                                     hint="pass the path of an existing .urdf file.")
    return text


def urdf_robot(path: str | Path):
    """The :class:`~acmpc_lib.arm.pinocchio_arm.PinocchioArm` of any URDF of a serial arm.

    Contact point: the origin of the frame ``"ee"`` when the URDF has one, else of its last
    frame (the tip of the chain in URDF order). Contact space: the course's planar picture
    ``(x, z)`` (``plane_axes = (0, 2)``, ``dim = 2``) when the arm moves in the world's x-z
    plane, else the 3-D point (``dim = 3``). Gravity along -z in both.
    """
    from acmpc_lib.arm.pinocchio_arm import PinocchioArm, read_urdf

    path = Path(path)
    model = read_urdf(path)
    frame = CONTACT_FRAME if model.existFrame(CONTACT_FRAME) else model.frames[-1].name
    spatial = PinocchioArm(model, frame, plane_axes=None, name=path.stem)  # the other checks
    try:
        return PinocchioArm(model, frame, plane_axes=(0, 2), name=path.stem)
    except ProblemDefinitionError:  # only the planarity check is left to fail
        return spatial


def robot_model(spec: str) -> ArmModel:
    """The arm model of ``spec`` (module docstring); a fresh instance the caller owns."""
    text = check_robot_spec(spec)
    if text == "two-link":
        from acmpc_lib.arm.robot import TwoLinkArm

        return TwoLinkArm()
    if text in ROBOT_NAMES:
        from acmpc_lib.arm.pinocchio_arm import course_robot

        return course_robot(text)
    return urdf_robot(text)
