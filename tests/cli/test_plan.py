"""``acmpc plan``: --tau changes the times and the torques, not the positions (issue 17.6)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from acmpc_lib.arm.robot import TwoLinkArm
from acmpc_lib.cli import main
from acmpc_lib.tasks.sliding import TaskConfig


def _plan(capsys, *args: str) -> dict:
    assert main(["plan", "--json", *args]) == 0
    return json.loads(capsys.readouterr().out)


def test_tau_scales_the_inertial_torques_by_one_over_tau_squared(capsys):
    """The positions x do not depend on tau; velocities scale with 1/tau and accelerations
    with 1/tau^2, so u - g(m) = M(m) a + C(m, v) v scales exactly by (tau1 / tau2)^-2 (m: the
    midpoints where the centred transcription evaluates the model)."""
    a, b = _plan(capsys, "--tau", "0.01"), _plan(capsys, "--tau", "0.02")
    x = np.array(a["x"])
    assert np.array_equal(x, np.array(b["x"]))
    prev = np.vstack([TaskConfig().start, x[:-1]])
    g = TwoLinkArm().gravity(0.5 * (prev + x))
    ua, ub = np.array(a["u"]) - g, np.array(b["u"]) - g
    assert np.allclose(ua, 4.0 * ub, rtol=1e-9, atol=1e-9 * np.abs(ua).max())
    assert np.allclose(b["times_s"], 2 * np.array(a["times_s"]))
    assert b["sliding_time_s"] == 2 * a["sliding_time_s"] and b["tau"] == 0.02


def test_no_contact_step_is_null_with_a_reason(capsys):
    out = _plan(capsys, "--table-height", "-1.5")
    assert out["first_contact_step"] is None
    assert out["first_contact_step_reason"] == "the plan never touches the table"


def test_tau_defaults_to_the_robots_task(capsys):
    """Without ``--tau`` the plan takes the robot's own period (the UR5's wipe: 25 ms, where
    its torques fit the ratings); ``--tau`` replaces it."""
    pytest.importorskip("pinocchio", reason="pin is pinned in environment.txt")
    from acmpc_lib.tasks.ur5 import WIPE_TAU

    assert _plan(capsys, "--robot", "ur5")["tau"] == WIPE_TAU
    assert _plan(capsys, "--robot", "ur5", "--tau", "0.01")["tau"] == 0.01
    assert _plan(capsys)["tau"] == 0.01


@pytest.mark.parametrize("method", ["al_sqp", "auto"])
def test_a_library_fallback_is_one_warning_line(method):
    """xi = 1e-9 at T = 200: the SQP phase of al_sqp cycles on a degenerate contact row and
    the AL answers from the start. The CLI (a real process: pytest records warnings itself)
    says so in one line per fallback, no source line, no traceback, and still prints the
    plan: the AL's."""
    import subprocess
    import sys

    def plan(m: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "acmpc_lib", "plan", "--json", "--xi", "1e-9",
                               "--T", "200", "--method", m], capture_output=True, text=True,
                              timeout=120, check=False)

    got, al = plan(method), plan("al")
    assert got.returncode == 0 == al.returncode
    lines = got.stderr.splitlines()  # one per start of the multistart that fell back
    assert lines and all(line.startswith("acmpc plan: warning: SQP from the augmented "
                                         "Lagrangian's iterate") for line in lines)
    assert all("the augmented Lagrangian solved the problem from the start" in line
               for line in lines)
    assert al.stderr == ""
    assert json.loads(got.stdout)["x"] == json.loads(al.stdout)["x"]
