"""Positions <-> torques for a k = 2 trajectory (thesis 3.1.1), and the state -> prefix rule.

Time convention (CONTRIBUTING.md): ``x_{-1}`` is the configuration at 0 s and ``x_s`` is
reached at ``(s+1) tau``. The torque ``u_s`` is held (zero-order hold) during
``[s tau, (s+1) tau)``, i.e. while the arm moves from ``x_{s-1}`` to ``x_s``.

The rules (all start from the backward-difference prefix)
---------------------------------------------------------
* State -> prefix: a measured state ``(q, dq)`` at the start of an interval becomes
  ``[x_{t-2}; x_{t-1}] = [q - tau dq; q]``; conversely a prefix starts the simulator at
  ``q = x_{-1}``, ``dq = (x_{-1} - x_{-2}) / tau`` (:func:`state_from_prefix`).

* ``"thesis"`` -- thesis 3.1.1, evaluated at the start of the interval::

      u_s = M(x_{s-1}) (x_s - 2 x_{s-1} + x_{s-2}) / tau^2 + F(x_{s-1}, (x_s - x_{s-1}) / tau)

  Consistent with the prefix rule: for a unit double integrator, holding ``u_s`` for ``tau``
  from ``(x_{s-1}, (x_{s-1} - x_{s-2})/tau)`` ends with velocity ``(x_s - x_{s-1})/tau``
  exactly, which is what the prefix rule reads back at the next step. But the second
  difference is the acceleration *at* ``x_{s-1}``, half a period before the middle of the
  interval it is held over, so the arm reaches ``(x_s + x_{s-1})/2`` instead of ``x_s``:
  a lag of half a period, which the nonlinear arm amplifies in open loop.

* ``"centred"`` -- the same formula centred on the holding interval, used when the position
  after ``x_s`` is known (a whole plan, or an MPC horizon of 2 or more)::

      u_s = M(m_s) (x_{s+1} - x_s - x_{s-1} + x_{s-2}) / (2 tau^2) + F(m_s, (x_s - x_{s-1})/tau)

  with the midpoint ``m_s = (x_{s-1} + x_s)/2``: the mean of the thesis accelerations at
  ``x_{s-1}`` and ``x_s``, and the velocity and configuration of the middle of the interval,
  all second-order accurate. At the end of a plan ``x_T = x_{T-1}`` (the arm comes to rest).

* ``"constant_acceleration"`` -- the constant acceleration that reaches ``x_s`` exactly from
  the measured state, ``a = 2 (x_s - q - tau dq) / tau^2``. Positions are hit, but the end
  velocity ``2 (x_s - q)/tau - dq`` alternates around the plan's and the torques zig-zag.

Measured (``tests/test_simulator.py``, chapter 4 notebook): replaying open loop, noise- and
contact-free, a minimum-jerk joint motion from (pi/2, 0) to (-pi/2, pi/2) in 0.5 s (the
task's end points), the largest joint error after 0.5 s is 0.17 rad with "thesis", 0.20 rad
with "constant_acceleration" (whose torque second differences are 7x larger) and 0.007 rad
with "centred". So :func:`trajectory_torques` uses "centred"; the one-step
:func:`torque_for_next_position` uses "centred" when it is given the position after next and
the thesis formula otherwise.

The closed-loop controllers use neither rule: they see the simulator through
:class:`acmpc_lib.arm.seam.ZeroOrderHoldSeam` (prefix from the last two measured positions,
Newton torque on the simulator's own one-step map), which samples the commanded positions
exactly; the rules here remain for whole plans, plots and the chapter 4 comparison.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from acmpc_lib.arm.model import ArmModel
from acmpc_lib.errors import ProblemDefinitionError

Rule = Literal["thesis", "centred", "constant_acceleration"]


def _check_tau(tau: float) -> float:
    if not np.isfinite(tau) or tau <= 0:
        raise ProblemDefinitionError(f"tau = {tau!r} must be a positive time step in seconds.",
                                     term="tau", hint="The thesis uses tau = 0.01 s.")
    return float(tau)


def _finite(name: str, x: np.ndarray, time_step: int | None = None) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ProblemDefinitionError(f"{name} contains NaN or inf.", term=name,
                                     time_step=time_step, hint="Check the trajectory you pass.")
    return arr


def torque_from_positions(arm: ArmModel, x_prev2: np.ndarray, x_prev: np.ndarray,
                          x_next: np.ndarray, tau: float) -> np.ndarray:
    """Thesis 3.1.1: torque [N m] held while moving from ``x_prev`` to ``x_next``.

    ``u = M(x_prev) (x_next - 2 x_prev + x_prev2)/tau^2 + F(x_prev, (x_next - x_prev)/tau)``.
    All positions [rad] have shape ``(..., n)``; ``tau`` [s]; returns ``(..., n)``.
    """
    tau = _check_tau(tau)
    x2, x1, x0 = (_finite(n, v) for n, v in
                  (("x_prev2", x_prev2), ("x_prev", x_prev), ("x_next", x_next)))
    acc = (x0 - 2 * x1 + x2) / tau**2
    vel = (x0 - x1) / tau
    return arm.inverse_dynamics(x1, vel, acc)


def centred_torque(arm: ArmModel, x_prev2: np.ndarray, x_prev: np.ndarray,
                   x_next: np.ndarray, x_after: np.ndarray, tau: float) -> np.ndarray:
    """The "centred" rule: torque [N m] held from ``x_prev`` to ``x_next``, ``(..., n)``.

    ``u = M(m) (x_after - x_next - x_prev + x_prev2)/(2 tau^2) + F(m, (x_next - x_prev)/tau)``
    with ``m = (x_prev + x_next)/2``. Positions [rad] ``(..., n)``, ``tau`` [s].
    """
    tau = _check_tau(tau)
    x2, x1, x0, xa = (_finite(n, v) for n, v in (("x_prev2", x_prev2), ("x_prev", x_prev),
                                                   ("x_next", x_next), ("x_after", x_after)))
    acc = (xa - x0 - x1 + x2) / (2 * tau**2)
    return arm.inverse_dynamics(0.5 * (x0 + x1), (x0 - x1) / tau, acc)


def prefix_from_state(q: np.ndarray, dq: np.ndarray, tau: float) -> np.ndarray:
    """Measured state -> controller prefix ``[x_{t-2}; x_{t-1}] = [q - tau dq; q]``, (2, n)."""
    tau = _check_tau(tau)
    q, dq = _finite("q", q), _finite("dq", dq)
    return np.stack([q - tau * dq, q])


def state_from_prefix(prefix: np.ndarray, tau: float) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`prefix_from_state`: ``q = x_{-1}``, ``dq = (x_{-1} - x_{-2}) / tau``."""
    tau = _check_tau(tau)
    prefix = _finite("prefix", prefix)
    if prefix.ndim != 2 or prefix.shape[0] != 2:
        raise ProblemDefinitionError(f"prefix has shape {prefix.shape}, expected (2, n).",
                                     term="prefix", hint="Rows are x_{-2} and x_{-1}.")
    return prefix[1].copy(), (prefix[1] - prefix[0]) / tau


def torque_for_next_position(arm: ArmModel, q: np.ndarray, dq: np.ndarray,
                             x_next: np.ndarray, tau: float, x_after: np.ndarray | None = None,
                             rule: Rule | None = None) -> np.ndarray:
    """Torque [N m] to hold for the next ``tau`` so the arm at ``(q, dq)`` heads to ``x_next``.

    The measured state becomes the prefix :func:`prefix_from_state` ``(q, dq, tau)``. Rules:
    ``"centred"`` (the default when ``x_after``, the position one period after ``x_next``, is
    given), ``"thesis"`` (the default otherwise), ``"constant_acceleration"``
    (``M(q) a + F(q, dq)``, ``a = 2 (x_next - q - tau dq) / tau^2``). Shapes ``(n,)``.
    """
    tau = _check_tau(tau)
    q, dq, x_next = _finite("q", q), _finite("dq", dq), _finite("x_next", x_next)
    if rule is None:
        rule = "thesis" if x_after is None else "centred"
    prefix = prefix_from_state(q, dq, tau)
    if rule == "thesis":
        return torque_from_positions(arm, prefix[0], prefix[1], x_next, tau)
    if rule == "centred":
        if x_after is None:
            raise ProblemDefinitionError("the centred rule needs x_after.", term="rule",
                                         hint="Pass the position after x_next, or rule='thesis'.")
        return centred_torque(arm, prefix[0], prefix[1], x_next, x_after, tau)
    if rule == "constant_acceleration":
        return arm.inverse_dynamics(q, dq, 2.0 * (x_next - q - tau * dq) / tau**2)
    raise ProblemDefinitionError(f"unknown rule {rule!r}.", term="rule",
                                 hint="Use 'thesis', 'centred' or 'constant_acceleration'.")


def trajectory_torques(arm: ArmModel, prefix: np.ndarray, x: np.ndarray,
                       tau: float, rule: Rule = "centred") -> np.ndarray:
    """Torques ``u_0 .. u_{T-1}`` [N m] of a whole trajectory, ``(T, n)``.

    ``prefix`` = ``[x_{-2}; x_{-1}]`` ``(2, n)``, ``x`` = ``x_0 .. x_{T-1}`` ``(T, n)`` [rad].
    ``rule``: ``"centred"`` (default, ``x_T = x_{T-1}``), ``"thesis"`` or
    ``"constant_acceleration"`` (see the module docstring). Replay them from
    :func:`state_from_prefix` ``(prefix)``.
    """
    tau = _check_tau(tau)
    prefix, x = _finite("prefix", prefix), _finite("x", x)
    n = getattr(arm, "n", None)
    if prefix.shape != (2, n) or x.ndim != 2 or x.shape[1] != n:
        raise ProblemDefinitionError(
            f"prefix {prefix.shape} / trajectory {x.shape} have the wrong shape.",
            term="trajectory", hint=f"prefix is (2, {n}), the trajectory (T, {n}).")
    if rule == "constant_acceleration":
        return constant_acceleration_torques(arm, prefix, x, tau)
    full = np.concatenate([prefix, x, x[-1:]])
    if rule == "thesis":
        return torque_from_positions(arm, full[:-3], full[1:-2], full[2:-1], tau)
    if rule == "centred":
        return centred_torque(arm, full[:-3], full[1:-2], full[2:-1], full[3:], tau)
    raise ProblemDefinitionError(f"unknown rule {rule!r}.", term="rule",
                                 hint="Use 'thesis', 'centred' or 'constant_acceleration'.")


def constant_acceleration_torques(arm: ArmModel, prefix: np.ndarray, x: np.ndarray,
                                  tau: float) -> np.ndarray:
    """Open-loop torques ``(T, n)`` of the "constant_acceleration" rule (for comparison).

    The velocity at each grid point is propagated by the rule itself,
    ``v_s = 2 (x_s - x_{s-1}) / tau - v_{s-1}``, starting from the prefix's velocity.
    """
    q, dq = state_from_prefix(prefix, tau)
    x = _finite("x", x)
    out = np.empty_like(x)
    for s, target in enumerate(x):
        out[s] = torque_for_next_position(arm, q, dq, target, tau, rule="constant_acceleration")
        dq = 2.0 * (target - q) / tau - dq
        q = target
    return out
