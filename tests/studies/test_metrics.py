"""Metrics on synthetic trajectories whose answer is known by construction."""

from __future__ import annotations

import numpy as np
import pytest

from acmpc_lib.errors import ProblemDefinitionError
from acmpc_lib.komo import KOMOProblem, acceleration, cost, equality, position
from acmpc_lib.studies.metrics import (
    closed_loop_cost,
    compliance,
    contact_stats,
    explain_undefined,
    first_contact_time,
    measured_prefix,
    settling_time,
    tracking_error,
)

TAU = 0.01


def _bump_error(t: np.ndarray, t0: float, t1: float, height: float) -> np.ndarray:
    """An error that is ``height`` on [t0, t1) and decays linearly to 0 at 2 t1 - t0."""
    e = np.zeros_like(t)
    e[(t >= t0) & (t < t1)] = height
    tail = t >= t1
    e[tail] = np.maximum(height * (1 - (t[tail] - t1) / (t1 - t0)), 0.0)
    return e


def test_settling_time_of_a_linear_decay_matches_its_crossing():
    t = np.arange(51) * TAU
    t0, t1, h = 0.07, 0.17, 1.0
    e = _bump_error(t, t0, t1, h)
    for tol in (0.27, 0.52, 0.73):  # off the sampling grid
        # the decay crosses tol at t1 + (1 - tol/h)(t1 - t0), between the samples; a linear
        # error is interpolated exactly
        crossing = t1 + (1 - tol / h) * (t1 - t0)
        assert settling_time(t, e, tol, t0) == pytest.approx(crossing - t0, rel=1e-12)
        assert not np.any(np.isclose(t, crossing))  # really off the grid
    # larger tolerance: shorter t_b
    tbs = [settling_time(t, e, tol, t0) for tol in (0.1, 0.3, 0.6, 0.9)]
    assert all(a >= b for a, b in zip(tbs, tbs[1:], strict=False))


def test_settling_time_edge_cases_and_a_late_excursion():
    t = np.arange(51) * TAU
    assert settling_time(t, np.zeros_like(t), 0.1, 0.07) == 0.0
    e = np.zeros_like(t)
    e[-1] = 1.0
    assert settling_time(t, e, 0.1, 0.07) == np.inf
    e = np.zeros_like(t)
    e[10] = 1.0
    e[30] = 1.0  # leaves the band again later: t_b counts to after the last excursion
    # ... crossing the band 0.9 of the way from t[30] (e = 1) to t[31] (e = 0)
    assert settling_time(t, e, 0.1, 0.07) == pytest.approx(t[30] + 0.9 * TAU - 0.07)
    with pytest.raises(ProblemDefinitionError):
        settling_time(t, e, 0.0, 0.07)


def test_compliance_is_the_inverse_settling_time():
    assert compliance(0.25) == pytest.approx(4.0)
    assert compliance(0.0) == np.inf
    assert compliance(np.inf) == 0.0


def test_tracking_error_is_euclidean_and_checks_shapes():
    a = np.array([[3.0, 4.0], [0.0, 0.0]])
    np.testing.assert_allclose(tracking_error(a, np.zeros((2, 2))), [5.0, 0.0])
    with pytest.raises(ProblemDefinitionError):
        tracking_error(a, np.zeros((3, 2)))


def test_first_contact_time():
    t = np.arange(11) * 0.1
    gap = np.ones(11)
    gap[4:7] = -0.01
    assert first_contact_time(t, gap) == pytest.approx(0.4)
    assert np.isnan(first_contact_time(t, np.ones(11)))


def test_contact_stats_on_a_square_force_pulse():
    T, sub = 10, 10
    tf = np.arange(T * sub + 1) * (TAU / sub)
    gap_f = np.full_like(tf, 0.02)
    force = np.zeros_like(tf)
    pulse = (tf >= 0.03 - 1e-12) & (tf < 0.05 - 1e-12)  # in contact during periods 3 and 4
    gap_f[pulse] = -0.001
    force[pulse] = np.linspace(100.0, 300.0, pulse.sum())
    gap_i = gap_f[::sub]
    steps = np.arange(2, 6)  # planned phase: periods 2..5, instants 3..6 at their ends
    st = contact_stats(steps, TAU, gap_i, tf, gap_f, force)
    # instants 3 tau and 4 tau are inside the pulse -> periods 2 and 3 end in contact
    assert st.sliding_fraction == pytest.approx(2 / 4)
    assert st.force_mean == pytest.approx(200.0)
    assert st.force_max == pytest.approx(300.0)
    none = contact_stats(steps, TAU, np.ones(T + 1), tf, np.ones_like(tf), force)
    assert (none.sliding_fraction, none.force_mean, none.force_max) == (0.0, 0.0, 0.0)


def _line_problem(T: int = 20, n: int = 2) -> KOMOProblem:
    prefix = np.zeros((2, n))
    target = np.ones(n)
    return KOMOProblem(T, prefix, [
        cost("acc", acceleration(n), range(T)),
        cost("pos", position(n), range(T), weight=0.5, target=target),
        equality("end", position(n), [T - 1], target=target),
    ])


def test_closed_loop_cost_equals_a_brute_force_sum():
    rng = np.random.default_rng(0)
    problem = _line_problem()
    q = np.cumsum(rng.normal(size=(problem.T + 1, problem.n)) * 0.1, axis=0)
    dq0 = rng.normal(size=problem.n)
    got = closed_loop_cost(problem, q, dq0, TAU)
    ext = np.vstack([q[0] - TAU * dq0, q])  # x_{-2}, x_{-1}, x_0 ...
    acc = ext[2:] - 2 * ext[1:-1] + ext[:-2]
    brute = np.sum(acc**2) + 0.5 * np.sum((q[1:] - 1.0) ** 2)
    assert got == pytest.approx(brute, rel=1e-12)
    # the equality term is not part of the cost
    assert closed_loop_cost(problem, q, dq0, TAU) == pytest.approx(brute)
    with pytest.raises(ProblemDefinitionError):
        closed_loop_cost(problem, q[1:], dq0, TAU)


def test_measured_prefix_uses_backward_differences():
    p = measured_prefix(np.array([1.0, 2.0]), np.array([10.0, -10.0]), TAU)
    np.testing.assert_allclose(p, [[0.9, 2.1], [1.0, 2.0]])


def test_undefined_metrics_become_null_with_a_reason():
    """t_b = inf (never back in the band) and t_b = 0 (never left) computed from synthetic
    errors; only t_b / eta_c / first_contact_time may turn into None, each with a reason."""
    t = np.arange(51) * TAU
    never = settling_time(t, np.ones_like(t), 0.05, 0.0)
    stays = settling_time(t, np.zeros_like(t), 0.05, 0.0)
    base = {"cost": 1.5, "first_contact_time": 0.2, "fallbacks": 0}
    out = explain_undefined({**base, "t_b": never, "eta_c": compliance(never)})
    assert out["t_b"] is None and out["eta_c"] is None
    assert out["t_b_reason"] == "never within the band before the end"
    assert "never within the band" in out["eta_c_reason"]
    out = explain_undefined({**base, "t_b": stays, "eta_c": compliance(stays)})
    assert out["t_b"] == 0.0 and out["eta_c"] is None and "unbounded" in out["eta_c_reason"]
    out = explain_undefined({**base, "t_b": 0.1, "eta_c": compliance(0.1),
                             "first_contact_time": first_contact_time(t, np.ones_like(t))})
    assert out["first_contact_time"] is None and "never touched" in \
        out["first_contact_time_reason"]
    assert out["t_b"] == 0.1 and out["eta_c"] == pytest.approx(10.0)
    # any other non-finite value is left alone, for the CLI to reject
    out = explain_undefined({**base, "cost": float("nan"), "t_b": 0.1, "eta_c": 10.0})
    assert np.isnan(out["cost"]) and "cost_reason" not in out
