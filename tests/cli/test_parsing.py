"""How the ``acmpc`` parser reads what a user types (issue 25.5): negative numbers in every
float form are values, never options; abbreviated options are refused."""

from __future__ import annotations

import pytest

from acmpc_lib.cli import NEGATIVE_NUMBER, build_parser, main


@pytest.mark.parametrize("text", ["-5", "-5.", "-.5", "-0.5", "-1e-3", "-1E+2", "-2.5e0",
                                  "-inf", "-nan", "-Infinity"])
def test_negative_numbers_in_every_form_are_values(text):
    assert NEGATIVE_NUMBER.match(text)


@pytest.mark.parametrize("text", ["-", "--", "-e3", "-1e", "-x", "--q", "-1-2", "-.", "-1e3x"])
def test_words_that_are_not_numbers_stay_options(text):
    assert not NEGATIVE_NUMBER.match(text)


def test_negative_floats_after_an_option_parse_as_typed():
    args = build_parser().parse_args(["model", "--q", "-5.", "-1e-3", "--dq", "-.5", "-1E-3"])
    assert args.q == [-5.0, -1e-3] and args.dq == [-0.5, -1e-3]
    args = build_parser().parse_args(["oned", "--target", "-1e-3"])
    assert args.target == -1e-3
    args = build_parser().parse_args(["scenario", "4", "--table-offset", "-3e-2"])
    assert args.table_offset == -0.03


def test_a_negative_non_finite_value_is_rejected_by_the_option_not_taken_for_one(capsys):
    assert main(["oned", "--target", "-inf"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["acmpc: error: argument --target: target must be a finite number, got "
                   "'-inf'"]


@pytest.mark.parametrize("argv", [["scenario", "1", "--noise", "0"],
                                  ["plan", "--table", "-0.6"],
                                  ["oned", "--ta", "2"]])
def test_abbreviated_options_are_refused(argv, capsys):
    assert main([*argv, "--json"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unrecognized arguments" in err[0]


def test_a_huge_duration_is_a_cap_error_not_an_overflow(capsys):
    assert main(["simulate", "--duration", "1e308", "--json"]) == 2
    err = capsys.readouterr().err
    assert "above the cap" in err and "OverflowError" not in err
