"""Exercise checks of chapter 2 fed a correct and a typical wrong answer."""

from __future__ import annotations

from acmpc_lib.exercises.ch02 import check_end_eigenvalue, end_eigenvalue


def test_end_eigenvalue_check():
    nu = 1e4
    assert not check_end_eigenvalue(nu, None).solved          # the unchanged notebook
    wrong = check_end_eigenvalue(nu, nu)                       # forgot the factor 1/2
    assert not wrong.solved and "nu/2" in wrong.message
    assert check_end_eigenvalue(nu, nu / 2).solved             # the leading-order answer
    assert check_end_eigenvalue(nu, end_eigenvalue(nu)).solved
    assert not check_end_eigenvalue(-1.0, 5.0).solved
