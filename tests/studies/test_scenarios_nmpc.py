"""Controller names of chapter 11 in the scenarios and the CLI: nmpc_h<H>, acmpc_exact_h<H>."""

from __future__ import annotations

import json

import pytest

from acmpc_lib.cli import main
from acmpc_lib.errors import ProblemDefinitionError
from acmpc_lib.mpc import ACMPC
from acmpc_lib.mpc.nmpc import NMPC
from acmpc_lib.studies.scenarios import (
    is_horizon_controller,
    make_controller,
    planned_task,
    scenario_config,
)


@pytest.fixture(scope="module")
def planned():
    return planned_task(0.025)


@pytest.mark.parametrize(("name", "cls", "mode", "H"), [
    ("nmpc_h3", NMPC, "penalised", 3), ("acmpc_exact_h4", ACMPC, "exact", 4),
    ("acmpc_h2", ACMPC, "penalised", 2)])
def test_names_build_the_right_step(planned, name, cls, mode, H):
    ctrl = make_controller(name, planned, scenario_config(3))
    assert type(ctrl.mpc) is cls and ctrl.mpc.H == H
    assert ctrl.mpc.cost_to_go.mode == mode and ctrl.name == name


def test_unknown_names_are_rejected(planned):
    assert not is_horizon_controller("nmpc_hx") and is_horizon_controller("nmpc_h50")
    with pytest.raises(ProblemDefinitionError, match="nmpc_h"):
        make_controller("nmpc_hx", planned, scenario_config(3))


def test_cli_reports_acmpc_and_nmpc_side_by_side(capsys):
    assert main(["scenario", "3", "--json", "--controllers", "acmpc_h2,nmpc_h2",
                 "--jobs", "1"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["controllers"]) == {"acmpc_h2", "nmpc_h2"}
    for metrics in out["controllers"].values():
        assert metrics["fallbacks"] == 0 and metrics["cost"] > 0
