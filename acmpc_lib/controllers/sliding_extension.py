"""The sliding extension of thesis 6.2, built: ACMPC + a normal force law in the sliding phase.

Why plain ACMPC does not slide on a misplaced table
---------------------------------------------------
ACMPC is, locally, a position controller (chapter 8): along the table normal it has a large
stiffness ``k_n`` towards the *planned* height. If the real table is ``d`` higher, the arm
presses into it with roughly ``k_n d`` (large forces); if it is lower, the arm stays at the
planned height and never touches it. The thesis (6.2) suggests, after the dual execution
controller of [TRB+14], to add a drift / force controller during the planned sliding phase and
to reconcile the measured position with the controller's table model, either by (a) adapting
the model's table height or (b) moving the measured position onto the constraint surface.

What this wrapper does (one :class:`~acmpc_lib.controllers.base.Controller` around another)
------------------------------------------------------------------------------------------
During the *window* (the planned sliding steps, started ``lead_steps`` early):

1. **What the MPC sees** (``mode``):

   * ``"project"`` (b): the end-effector height of the measured prefix ``x_{t-2}, x_{t-1}``
     is replaced by the plan's height at those instants (a vertical shift of each
     configuration, solved with two Newton steps on ``p_y``). In the sliding phase the plan
     lies on the table, so this *is* the projection onto the model's constraint surface
     (along ``grad p_y``, :func:`shift_height`); the
     MPC keeps controlling the motion *along* the table and no longer sees (or fights) the
     normal error.
   * ``"adapt"`` (a): the table offset is estimated from the measured contact: at the first
     step where ``contact_sensor()`` reports a force above ``contact_threshold`` the offset
     ``d_hat = p_y(q) - y_model`` is frozen, and every later measurement is shifted by
     ``-d_hat`` (the MPC then lives on a table moved by ``d_hat``). Before any contact,
     nothing is shifted: a table that is *lower* than planned is never found unless the
     force law beats the MPC's normal stiffness.

2. **Force law** (c), a drift that turns into a force regulator::

       f_n = -F_target - D_n (v_y - v*_y)       (Cartesian force on the EE along +y)

       u  += J(q)^T (0, f_n)

   with the normal velocities of the measured velocity, as backward differences
   ``(y(q) - y(q - tau dq)) / tau`` (the plan's: ``(y(x*_{t-1}) - y(x*_{t-2})) / tau``).

   Off the table the damping turns the constant push into an approach at the relative
   normal speed ``F_target / D_n`` (the "drift"); on the table the normal velocity is ~0
   and the static balance of the table spring gives a contact force of ~``F_target``.
   No force measurement is needed for ``"project"``.

3. **Model correction**: the inner controller computes its torque for the state it was
   shown; ``F(q, dq) - F(q_seen, dq_seen)`` (gravity and Coriolis of the real pose) is
   added so the arm accelerates as the seen arm would.

4. **The prefix, as the seam builds it**: the measured prefix is the seam's
   (:meth:`acmpc_lib.arm.seam.ZeroOrderHoldSeam.prefix`): ``x_{t-1} = q`` and ``x_{t-2}`` the
   position *measured* at step ``t - 1`` (remembered by the extension, forgotten by
   ``reset()``; without it, at ``t = 0``, ``q - tau dq``). Both are shifted along the table
   normal (``x_{t-1}`` by the current shift ``s_1``, ``x_{t-2}`` by ``s_2``), and the inner
   controller is shown ``q_seen = shift(q, s_1)``. Velocity enters only through the physics
   (as in the seam): ``dq_seen = (q_seen - shift(q - tau dq, s_2')) / tau`` is the measured
   velocity with the same reconciliation (``s_2'`` puts ``q - tau dq`` at the height the
   shifted ``x_{t-2}`` has; in ``"project"`` the plan's), so the seen normal velocity is the
   plan's. (Taking the velocity from the two measured positions instead, i.e. the mean
   velocity of the last period, lets the bounce at the impact leak into what the MPC sees:
   measured on chapter 9's mode study, worst-seed contact 0.93 instead of 1.00 on the
   nominal table and 2-4x the peak force.) When the inner controller has a seam (an
   :class:`~acmpc_lib.controllers.acmpc_controller.ACMPCController`), the shifted
   ``x_{t-2,seen}`` is handed to it as its measurement of step ``t - 1``, so its MPC sees
   exactly the prefix ``[x_{t-2,seen}; q_seen]`` even on steps where the shift changes
   (window entry, the frozen offset of ``"adapt"``, the fade), and its torque is the one whose
   zero-order hold from ``(q_seen, dq_seen)`` samples the MPC's ``x_t``.

After the window the shift fades out linearly over ``fade_steps`` steps, so the MPC takes the
remaining error back smoothly and still reaches the final equality.

Lifecycle as every controller (do-mpc style): ``setup()``, ``reset()``, ``make_step(t, q, dq)``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from acmpc_lib.arm.model import ArmModel
from acmpc_lib.controllers.base import Controller, StepStats
from acmpc_lib.errors import ProblemDefinitionError, require_real

MODES = ("project", "adapt")


@dataclass(frozen=True)
class SlidingExtensionConfig:
    """Parameters of the sliding extension (see the module docstring).

    Attributes
    ----------
    mode: ``"project"`` (b) or ``"adapt"`` (a): how the measurement is reconciled with the
        controller's table model.
    target_force: ``F_target`` [N], the normal force pushed into the table (>= 0; 0 switches
        the force law off).
    normal_damping: ``D_n`` [N s/m] on the EE's normal velocity relative to the plan; sets
        the approach speed ``F_target / D_n`` when there is no contact. The 10 ms hold
        makes this a sampled velocity feedback, stable only for ``D_n tau < 2 m_eff``
        (``m_eff`` = 9-22 kg along the normal, :func:`acmpc_lib.arm.contact.effective_mass`),
        i.e. ``D_n < ~1800 N s/m``.

    Defaults (1500 N, 800 N s/m, 2 lead steps): on the closed loop with the seam
    (:class:`acmpc_lib.arm.seam.ZeroOrderHoldSeam`), a sweep over ``F_target`` in
    {1000, 1500, 2000} N, ``D_n`` in {800, 1200, 1500} N s/m and 2/4 lead steps on table
    offsets -0.01, 0.02, 0.04 m with three noise seeds gave the smallest force that kept the
    end-effector in contact for >= 90 % of the planned sliding phase (1000 N bounced off
    higher tables: 81-89 %); notebook 09 checks the whole grid -0.03..0.05 m.
    lead_steps: the window starts this many control steps before the first planned contact.
    fade_steps: after the window the shift of the measurement decays to 0 over these steps.
    contact_threshold: [N] force above which ``contact_sensor`` counts as contact (mode
        ``"adapt"``).
    """

    mode: str = "project"
    target_force: float = 1500.0
    normal_damping: float = 800.0
    lead_steps: int = 2
    fade_steps: int = 3
    contact_threshold: float = 1.0

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ProblemDefinitionError(f"unknown mode {self.mode!r}.", term="sliding_extension",
                                         hint=f"use one of {MODES}.")
        for name in ("target_force", "normal_damping", "contact_threshold"):
            require_real(getattr(self, name), name, term="sliding_extension")
        for name in ("lead_steps", "fade_steps"):
            require_real(getattr(self, name), name, term="sliding_extension", integer=True)
        for name in ("target_force", "normal_damping", "contact_threshold"):
            val = getattr(self, name)
            if not np.isfinite(val) or val < 0:
                raise ProblemDefinitionError(
                    f"{name} = {val!r} must be finite and >= 0.", term="sliding_extension",
                    hint="a negative force would pull the end-effector off the table.")
        for name in ("lead_steps", "fade_steps"):
            val = getattr(self, name)
            if int(val) != val or val < 0:
                raise ProblemDefinitionError(f"{name} = {val!r} must be an integer >= 0.",
                                             term="sliding_extension")


def shift_height(arm: ArmModel, q: np.ndarray, dy: float, iterations: int = 8,
                 tol: float = 1e-12) -> np.ndarray:
    """A configuration near ``q`` whose EE centre is ``dy`` [m] higher.

    Projection onto the level set ``p_up(q') = p_up(q) + dy`` (``p_up``: the contact point's
    last coordinate, the height) by Gauss-Newton steps along ``grad p_up`` (to first order the
    minimal joint change; well conditioned even for the stretched arm, where a purely
    vertical Cartesian shift is not). ``(n,) -> (n,)`` [rad].
    """
    q = np.asarray(q, dtype=float)
    goal = float(arm.forward_kinematics(q)[-1]) + float(dy)
    qs = q.copy()
    for _ in range(iterations):
        res = goal - float(arm.forward_kinematics(qs)[-1])
        if abs(res) < tol:
            break
        grad = arm.jacobian(qs)[-1]
        qs = qs + grad * (res / float(grad @ grad))
    return qs


def sliding_window(plan_gap: np.ndarray, contact_tol: float = 1e-3) -> tuple[int, int]:
    """First and last planned sliding step ``s`` (``D_c(x*_s) <= contact_tol``).

    ``plan_gap``: ``(T,)`` table distance of the plan ``x*_0 .. x*_{T-1}`` [m]. Raises when
    the plan never touches the table.
    """
    steps = np.nonzero(np.asarray(plan_gap, float) <= contact_tol)[0]
    if steps.size == 0:
        raise ProblemDefinitionError(
            "the plan never touches the table, so there is no sliding phase to secure.",
            term="sliding_extension",
            hint="increase the pull-to-table weight xi of the task.")
    return int(steps[0]), int(steps[-1])


class SlidingExtension:
    """ACMPC (or any controller) plus the sliding extension of thesis 6.2.

    Parameters
    ----------
    inner: the controller to extend, e.g. an
        :class:`~acmpc_lib.controllers.acmpc_controller.ACMPCController`.
    arm: the controller's arm model.
    plan_x: ``(T, n)`` plan; plan_prefix: ``(k, n)`` its prefix [rad].
    table_height: the controller's (model) table height for the EE centre [m].
    tau: control period [s].
    config: :class:`SlidingExtensionConfig`.
    contact_sensor: ``() -> float`` the last measured normal contact force [N] (only for
        ``mode="adapt"``), e.g. ``lambda: sim.log.contact_force[-1]``.
    name: label in results.
    """

    def __init__(self, inner: Controller, arm: ArmModel, plan_x: np.ndarray,
                 plan_prefix: np.ndarray, table_height: float, tau: float,
                 config: SlidingExtensionConfig | None = None, *,
                 contact_sensor: Callable[[], float] | None = None,
                 name: str = "acmpc_extended") -> None:
        self.inner = inner
        self.arm = arm
        self.config = SlidingExtensionConfig() if config is None else config
        self.tau = float(tau)
        self.table_height = float(table_height)
        self.name = name
        self.contact_sensor = contact_sensor
        if self.config.mode == "adapt" and contact_sensor is None:
            raise ProblemDefinitionError(
                "mode 'adapt' estimates the table from the measured contact and needs a "
                "contact_sensor.", term="sliding_extension",
                hint="pass contact_sensor=lambda: simulator.log.contact_force[-1], or use "
                "mode='project'.")
        plan_x = np.asarray(plan_x, float)
        prefix = np.asarray(plan_prefix, float)
        self._ext = np.vstack([prefix, plan_x])  # row i + k is x*_i
        self._k = prefix.shape[0]
        self._plan_y = arm.forward_kinematics(self._ext)[:, -1]
        gap = self._plan_y[self._k:] - self.table_height
        self.first_step, self.last_step = sliding_window(gap)
        self._stats = StepStats(status="not run")
        self.reset_state()

    # ------------------------------------------------------------------ lifecycle
    @property
    def stats(self) -> StepStats:
        return self._stats

    def setup(self) -> None:
        """Set up the inner controller."""
        self.inner.setup()

    def reset_state(self) -> None:
        self.offset_estimate: float | None = None
        self._last_shift = (0.0, 0.0)
        self._fade_from: tuple[float, float] | None = None
        self._previous: tuple[int, np.ndarray] | None = None  # (step, measured q)
        self.log: list[dict[str, float]] = []

    def reset(self) -> None:
        """Reset the inner controller, the extension's estimate, log and previous position."""
        self.inner.reset()
        self.reset_state()

    def in_window(self, t: int) -> bool:
        """``True`` when control step ``t`` (heading for ``x_t``) belongs to the window."""
        return self.first_step - self.config.lead_steps <= t <= self.last_step

    def _plan_height(self, s: int) -> float:
        """Plan EE height at ``x*_s`` (``s >= -k``) [m]."""
        return float(self._plan_y[min(s, len(self._plan_y) - self._k - 1) + self._k])

    # ------------------------------------------------------------------ step
    def _shifts(self, t: int, q: np.ndarray, q_prev: np.ndarray) -> tuple[float, float]:
        """Height shifts [m] applied to the measured ``x_{t-1}`` and ``x_{t-2}``."""
        cfg = self.config
        y, y_prev = (float(self.arm.forward_kinematics(v)[-1]) for v in (q, q_prev))
        if self.in_window(t):
            if cfg.mode == "project":
                return self._plan_height(t - 1) - y, self._plan_height(t - 2) - y_prev
            if self.offset_estimate is None and self.contact_sensor is not None:
                if float(self.contact_sensor()) > cfg.contact_threshold:
                    self.offset_estimate = y - self.table_height
            d = 0.0 if self.offset_estimate is None else self.offset_estimate
            return -d, -d
        if t > self.last_step and cfg.fade_steps > 0:
            if self._fade_from is None:
                self._fade_from = self._last_shift
            w = 1.0 - (t - self.last_step) / (cfg.fade_steps + 1)
            if w > 0:
                return w * self._fade_from[0], w * self._fade_from[1]
        return 0.0, 0.0

    def _measured_previous(self, t: int, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """The seam's ``x_{t-2}``: ``q`` measured at step ``t - 1``, else ``q - tau dq``.

        Remembers ``q`` for step ``t + 1`` (the rule of
        :meth:`acmpc_lib.arm.seam.ZeroOrderHoldSeam.prefix`).
        """
        prev = self._previous
        self._previous = (int(t), q.copy())
        if prev is not None and prev[0] == int(t) - 1:
            return prev[1]
        return q - self.tau * dq

    def make_step(self, t: int, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Torque ``(n,)`` [N m]: the inner controller on the reconciled state + force law."""
        start = time.perf_counter()
        q = np.asarray(q, float)
        dq = np.asarray(dq, float)
        q_prev = self._measured_previous(t, q, dq)
        s1, s2 = self._shifts(t, q, q_prev)
        self._last_shift = (s1, s2)
        q_back = q - self.tau * dq  # where the measured velocity says the arm was
        if s1 == 0.0 and s2 == 0.0:
            q_seen, dq_seen, q_prev_seen = q, dq, q_prev
        else:
            q_seen = shift_height(self.arm, q, s1)
            q_prev_seen = shift_height(self.arm, q_prev, s2)
            s2_back = s2
            if self.config.mode == "project" and self.in_window(t):
                # shifted onto the plan's height at t - 2, like the measured previous position
                s2_back = s2 + float(self.arm.forward_kinematics(q_prev)[-1]
                                     - self.arm.forward_kinematics(q_back)[-1])
            dq_seen = (q_seen - shift_height(self.arm, q_back, s2_back)) / self.tau
        seam = getattr(self.inner, "seam", None)
        if t >= 1 and seam is not None and hasattr(seam, "prefix"):
            # the inner seam's measurement of step t - 1 is the shifted previous position
            seam.prefix(t - 1, q_prev_seen, dq_seen)
        u = np.asarray(self.inner.make_step(t, q_seen, dq_seen), float).copy()
        inner_stats = self.inner.stats
        if q_seen is not q:
            u += self.arm.bias(q, dq) - self.arm.bias(q_seen, dq_seen)
        f_n = 0.0
        if self.in_window(t) and self.config.target_force > 0:
            J = self.arm.jacobian(q)
            # normal velocities of the measured velocity, as backward differences
            y, y_prev = self.arm.forward_kinematics(np.stack([q, q_back]))[:, -1]
            v_rel = ((y - y_prev) - (self._plan_height(t - 1)
                                     - self._plan_height(t - 2))) / self.tau
            f_n = -self.config.target_force - self.config.normal_damping * v_rel
            u += f_n * J[-1]  # J^T (f_n e_up): the contact point's last coordinate is up
        self.log.append({"t": t, "shift": s1, "force_command": f_n,
                         "offset_estimate": np.nan if self.offset_estimate is None
                         else self.offset_estimate})
        self._stats = StepStats(status=inner_stats.status,
                                solve_time_s=time.perf_counter() - start,
                                fallback=inner_stats.fallback, x_next=inner_stats.x_next)
        return u
