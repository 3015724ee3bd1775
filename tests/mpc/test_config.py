"""``MPCConfig`` turns wrong types and absurd scales into named errors (issue 25.6)."""

from __future__ import annotations

import numpy as np
import pytest

from acmpc_lib.cli.validation import RHO_MAX as CLI_RHO_MAX
from acmpc_lib.errors import ProblemDefinitionError
from acmpc_lib.mpc import MPCConfig
from acmpc_lib.mpc.config import RHO_MAX


@pytest.mark.parametrize("kwargs, words", [
    ({"H": "5"}, r"H must be a number, got '5' \(str\)"),
    ({"H": 5.5}, "H must be a whole number, got 5.5"),
    ({"H": float("nan")}, "whole number, got nan"),
    ({"H": True}, r"got True \(bool\)"),
    ({"H": None}, r"got None \(NoneType\)"),
    ({"H": 5, "rho": "1"}, r"rho must be a number, got '1' \(str\)"),
    ({"H": 5, "rho": 1e300}, "above the cap 1e\\+06"),
    ({"H": 5, "rho": float("inf")}, "rho must be finite"),
    ({"H": 5, "rho": float("nan")}, ">= 0, got nan"),
    ({"H": 5, "tolerance": "1e-9"}, "tolerance must be a number"),
    ({"H": 5, "sqp_iterations": "2"}, "sqp_iterations must be a number"),
    ({"H": 5, "sqp_iterations": 1.5}, "whole number"),
    ({"H": 5, "slack_weight": "1"}, "slack_weight must be a number"),
    ({"H": 5, "slack_quadratic": [1e-6]}, "slack_quadratic must be a number"),
    ({"H": 5, "linearization": 3}, "linearization must be a string"),
    ({"H": 5, "backend": None}, "backend must be a string"),
])
def test_wrong_types_and_scales_are_named_errors(kwargs, words):
    with pytest.raises(ProblemDefinitionError, match=words) as info:
        MPCConfig(**kwargs)
    assert info.value.term in kwargs and info.value.hint


def test_numbers_of_every_numeric_type_are_accepted_and_normalised():
    cfg = MPCConfig(H=np.int64(5), rho=np.float32(2.0), sqp_iterations=2.0, tolerance=1e-9)
    assert (cfg.H, cfg.sqp_iterations) == (5, 2) and type(cfg.H) is int
    assert cfg.rho == 2.0 and type(cfg.rho) is float
    assert MPCConfig(H=5, rho=RHO_MAX).rho == RHO_MAX


def test_the_library_and_the_cli_share_the_rho_cap():
    assert RHO_MAX == CLI_RHO_MAX
