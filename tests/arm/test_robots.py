"""Robots by name or URDF path (``--robot``): the contact frame and the planar/3-D choice."""

from __future__ import annotations

import pytest

pytest.importorskip("pinocchio", reason="pin is pinned in environment.txt")

from acmpc_lib.arm.pinocchio_arm import ROBOTS_DIR, PinocchioArm  # noqa: E402
from acmpc_lib.arm.robot import TwoLinkArm  # noqa: E402
from acmpc_lib.arm.robots import check_robot_spec, robot_model, urdf_robot  # noqa: E402
from acmpc_lib.errors import ProblemDefinitionError  # noqa: E402


def test_names_and_paths_give_the_models_they_say():
    assert isinstance(robot_model("two-link"), TwoLinkArm)
    three = robot_model("three-link-planar")
    assert isinstance(three, PinocchioArm) and (three.n, three.dim) == (3, 2)
    path = robot_model(str(ROBOTS_DIR / "two_link.urdf"))
    assert (path.n, path.dim, path.contact_frame) == (2, 2, "ee")
    for bad, why in (("bogus", "unknown robot"), ("", "unknown robot"),
                     (str(ROBOTS_DIR / "nothing.urdf"), "no URDF file")):
        with pytest.raises(ProblemDefinitionError, match=why):
            check_robot_spec(bad)


def test_a_urdf_without_ee_and_out_of_plane_is_read_at_its_tip_in_3d(tmp_path):
    """No frame "ee": the last frame is the contact point; a wrist turning about x moves the
    tip out of the x-z plane, so the contact point is 3-D."""
    text = (ROBOTS_DIR / "three_link_planar.urdf").read_text()
    text = text.replace('link="ee"', 'link="tool"').replace('name="ee"', 'name="tool"')
    wrist = text.index('<joint name="wrist"')
    text = text[:wrist] + text[wrist:].replace('<axis xyz="0 -1 0"/>', '<axis xyz="1 0 0"/>', 1)
    (tmp_path / "spatial.urdf").write_text(text)
    arm = urdf_robot(tmp_path / "spatial.urdf")
    assert (arm.n, arm.dim, arm.contact_frame) == (3, 3, "tool")


def test_a_broken_urdf_says_what_the_parser_found(tmp_path):
    (tmp_path / "bad.urdf").write_text('<robot name="r"><link name="a"/><joint name="j" '
                                       'type="revolute"><parent link="a"/><child link="b"/>'
                                       '<limit lower="-1" upper="1" effort="1" velocity="1"/>'
                                       "</joint></robot>")
    with pytest.raises(ProblemDefinitionError, match=r"child link \[b\] of joint \[j\]"):
        robot_model(str(tmp_path / "bad.urdf"))
