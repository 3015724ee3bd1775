"""RK4 simulation of an arm with table contact, torque noise and a force disturbance.

The arm is any :class:`~acmpc_lib.arm.model.ArmModel` (``n`` joints, a contact point in
``dim`` = 2 or 3 coordinates, the last one up): the exact two-link arm runs on a hand-unrolled
scalar path (the thesis's arm, the course's hot loop), every other model on a numpy path that
asks the model for ``M``, the bias forces and the contact point's Jacobian. Both integrate the
same equations; ``tests/arm/test_pinocchio_arm.py`` runs the two paths on the same arm.

Lifecycle (like do-mpc's simulator)::

    sim = Simulator(arm, TableContact(), tau=0.01, substeps=10, noise_sigma=25.0, seed=1)
    sim.setup()                      # precomputes constants (also done lazily)
    sim.reset(q0, dq0)               # initial state, empty log, noise generator re-seeded
    q, dq = sim.make_step(u)         # holds u + noise for tau seconds (substeps RK4 steps)
    log = sim.log                    # SimulationLog of numpy arrays

One control period: the torque ``u`` (plus one Gaussian draw ``sigma * N(0, I)`` per period) is
held constant (zero-order hold) while ``substeps`` classical RK4 steps of ``h = tau/substeps``
integrate ``M ddq + F = u + noise + tau_contact + J^T f_ext``. The contact and the external
force are re-evaluated at every RK4 stage (the dynamics switch when the EE touches the table).

What the log holds (:class:`SimulationLog`):

* ``states``: :class:`StateLog` at every control step, ``K + 1`` rows for ``K`` steps
  (row 0 = the initial state): ``t``, ``q``, ``dq``, EE position, contact force (applied and
  raw) evaluated at that state.
* ``u``, ``noise``, ``applied_torque`` (``= u + noise``): ``K`` rows, row ``k`` held during
  ``[t_k, t_{k+1})``.
* ``substeps``: with ``record_substeps=True`` a second :class:`StateLog` at every RK4 substep
  (``K * substeps + 1`` rows), for smooth contact-force plots; otherwise ``None``.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from acmpc_lib.arm.contact import TableContact
from acmpc_lib.arm.model import ArmModel
from acmpc_lib.arm.robot import TwoLinkArm
from acmpc_lib.errors import ProblemDefinitionError, SimulationDivergedError

DQ_MAX = 1000.0
"""Physical bound on each joint speed [rad/s] checked after every RK4 substep."""
DQ_REASON = ("about 160 revolutions per second, two orders of magnitude above the plans' "
             "joint speeds of ~10 rad/s")
PENETRATION_MAX = 0.1
"""Physical bound on the EE's depth inside the table [m] (the EE radius; 200 kN at the
default stiffness, thirty times the thesis's contact forces), checked after every substep."""


@dataclass(frozen=True)
class ForceDisturbance:
    """A constant Cartesian force [N] on the EE centre during ``[t_start, t_end)`` [s].

    Default: scenario 3 of the thesis, ``f = (3000, 4000) N`` during 0.07-0.08 s. ``force``
    has one entry per coordinate of the arm's contact point (``arm.dim``: 2 or 3).
    """

    force: tuple[float, ...] = (3000.0, 4000.0)
    t_start: float = 0.07
    t_end: float = 0.08

    def at(self, t: float) -> tuple[float, ...]:
        """The force [N] at time ``t`` [s], ``len(force)`` entries."""
        if self.t_start <= t < self.t_end:
            return tuple(float(f) for f in self.force)
        return (0.0,) * len(self.force)


def check_noise_sigma(sigma: Any, n: int, *, term: str) -> float | tuple[float, ...]:
    """The torque noise's standard deviation [N m] checked: a number ``>= 0`` (every joint)
    or ``n`` of them (one per joint, returned as a tuple); else
    :class:`~acmpc_lib.errors.ProblemDefinitionError` naming ``term``."""
    if isinstance(sigma, numbers.Real) and not isinstance(sigma, bool):
        if np.isfinite(sigma) and sigma >= 0:
            return float(sigma)
    elif isinstance(sigma, Sequence | np.ndarray) and not isinstance(sigma, str):
        values = list(sigma)
        if len(values) == n and all(isinstance(v, numbers.Real) and not isinstance(v, bool)
                                    and np.isfinite(v) and v >= 0 for v in values):
            return tuple(float(v) for v in values)
        if len(values) != n:
            raise ProblemDefinitionError(
                f"noise_sigma has {len(values)} entries; the arm has {n} joints.", term=term,
                hint=f"give one number [N m] for every joint or {n}, one per joint.")
    raise ProblemDefinitionError(
        f"noise_sigma = {sigma!r} must be a finite number >= 0 [N m] or {n} of them.",
        term=term, hint="the thesis uses 25 N m on each joint of its two-link arm.")


@dataclass(frozen=True)
class StateLog:
    """States sampled at ``N`` instants.

    Attributes
    ----------
    t: ``(N,)`` [s]; q: ``(N, n)`` [rad]; dq: ``(N, n)`` [rad/s];
    ee: ``(N, dim)`` EE centre [m]; contact_force: ``(N,)`` normal force the table applies [N]
    (clamped if the contact clamps); contact_force_raw: ``(N,)`` the raw spring+damper value
    (can be negative; equals ``contact_force`` when not clamping). Zeros without a table.
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ee: np.ndarray
    contact_force: np.ndarray
    contact_force_raw: np.ndarray


@dataclass(frozen=True)
class SimulationLog:
    """Everything a run recorded (see the module docstring for the row conventions)."""

    states: StateLog
    u: np.ndarray
    noise: np.ndarray
    applied_torque: np.ndarray
    substeps: StateLog | None
    tau: float

    @property
    def t(self) -> np.ndarray:
        """Control-step times ``(K+1,)`` [s]."""
        return self.states.t

    @property
    def q(self) -> np.ndarray:
        """Joint angles at the control steps ``(K+1, n)`` [rad]."""
        return self.states.q

    @property
    def dq(self) -> np.ndarray:
        """Joint velocities at the control steps ``(K+1, n)`` [rad/s]."""
        return self.states.dq

    @property
    def ee(self) -> np.ndarray:
        """EE centre at the control steps ``(K+1, dim)`` [m]."""
        return self.states.ee

    @property
    def contact_force(self) -> np.ndarray:
        """Applied table force at the control steps ``(K+1,)`` [N]."""
        return self.states.contact_force


class Simulator:
    """Fixed-step RK4 simulator of the arm (see the module docstring).

    Parameters
    ----------
    arm: the model simulated (may differ from the controller's model), any
        :class:`~acmpc_lib.arm.model.ArmModel`.
    contact: the simulator's table (the plane ``p[-1] = height`` of the contact point), or
        ``None`` for free motion.
    tau: control period [s]; substeps: RK4 steps per period (step ``tau/substeps``).
    noise_sigma: standard deviation [N m] of the torque noise per joint and period: one
        number for every joint, or ``n`` numbers, one per joint (an arm whose joints differ
        a hundredfold in inertia, like the UR5's shoulder and wrist).
    seed: seed of the noise generator (``reset`` re-seeds it, so runs repeat exactly).
    disturbance: optional external force on the EE.
    record_substeps: also log the state at every RK4 substep.
    """

    def __init__(self, arm: ArmModel, contact: TableContact | None = None, tau: float = 0.01,
                 substeps: int = 10, noise_sigma: float | Sequence[float] = 0.0,
                 seed: int | None = None,
                 disturbance: ForceDisturbance | None = None,
                 record_substeps: bool = False) -> None:
        if not (isinstance(tau, numbers.Real) and np.isfinite(tau) and tau > 0):
            raise ProblemDefinitionError(f"tau = {tau!r} must be positive.", term="Simulator",
                                         hint="The thesis uses tau = 0.01 s.")
        if (not isinstance(substeps, numbers.Integral) or isinstance(substeps, bool)
                or substeps < 1):
            raise ProblemDefinitionError(f"substeps = {substeps!r} must be a positive integer.",
                                         term="Simulator", hint="The thesis uses 10.")
        if seed is not None and (not isinstance(seed, numbers.Integral)
                                 or isinstance(seed, bool) or seed < 0):
            raise ProblemDefinitionError(
                f"seed = {seed!r} must be None or an integer >= 0.", term="Simulator",
                hint="e.g. seed=0; runs with the same seed repeat exactly.")
        n, dim = getattr(arm, "n", None), getattr(arm, "dim", None)
        if not (isinstance(n, int) and n >= 1 and dim in (2, 3)):
            raise ProblemDefinitionError(
                f"arm {arm!r} has n = {n!r} joints and a dim = {dim!r} contact point.",
                term="Simulator", hint="pass an ArmModel (TwoLinkArm or PinocchioArm).")
        sigma = check_noise_sigma(noise_sigma, n, term="Simulator")
        if disturbance is not None and len(disturbance.force) != dim:
            raise ProblemDefinitionError(
                f"the disturbance force {tuple(disturbance.force)} has {len(disturbance.force)} "
                f"entries; the arm's contact point has {dim}.", term="Simulator",
                hint=f"give ForceDisturbance.force {dim} components [N].")
        self.arm = arm
        self.n, self.dim = n, dim
        self._fast = isinstance(arm, TwoLinkArm)
        self.contact = contact
        self.tau = float(tau)
        self.substeps = int(substeps)
        self.noise_sigma = sigma
        self._noisy = bool(np.any(np.asarray(sigma) > 0))
        self.seed = None if seed is None else int(seed)
        self.disturbance = disturbance
        self.record_substeps = record_substeps
        self._ready = False
        self._state: list[float] | None = None
        self._last_contact: tuple[float, ...] | None = None  # (t, *q)

    # ------------------------------------------------------------------ lifecycle
    def setup(self) -> Simulator:
        """Precompute the constants of the hot loop. Returns ``self``."""
        if self._fast:
            k, p = self.arm.constants, self.arm.params  # two-link only
            self._c = (k.A, k.B, k.C, p.g * k.P1, p.g * k.P2, p.l1, p.l2)
        c = self.contact
        self._table = None if c is None else (c.height, c.stiffness, c.damping, c.clamp)
        self._ready = True
        return self

    def _checked_state(self, q: np.ndarray, dq: np.ndarray, term: str,
                       names: tuple[str, str]) -> list[float]:
        """``[q, dq]`` as floats, or the error naming what is wrong (shape, NaN, a speed
        above :data:`DQ_MAX`, a start deep inside the table); ``names``: how the caller
        calls ``q`` and ``dq``."""
        n = self.n
        q, dq = np.asarray(q, dtype=float), np.asarray(dq, dtype=float)
        s = q.tolist() + dq.tolist() if q.shape == dq.shape == (n,) else None
        if s is None or not all(math.isfinite(v) for v in s):
            raise ProblemDefinitionError(
                f"{names[0]} and {names[1]} must be finite arrays of shape ({n},).", term=term,
                hint=f"e.g. {names[0]}=[pi/2, 0] for the two-link arm.")
        if max(abs(v) for v in s[n:]) > DQ_MAX:
            raise ProblemDefinitionError(
                f"{names[1]} = {s[n:]} rad/s exceeds the bound {DQ_MAX:g} rad/s "
                f"({DQ_REASON}).", term=term, hint="start from a physical joint speed.")
        depth = self._depth(s)
        if depth > PENETRATION_MAX:
            raise ProblemDefinitionError(
                f"{names[0]} = {s[:n]} puts the end-effector {depth:.3g} m inside the "
                f"table (bound {PENETRATION_MAX:g} m).", term=term,
                hint="start above the table or lower TableContact.height.")
        return s

    def _checked_torque(self, u: np.ndarray, term: str, time_step: int | None) -> list[float]:
        """``u`` as ``n`` floats, or the error saying it is not a finite array ``(n,)``."""
        u = np.asarray(u, dtype=float)
        values = u.tolist() if u.shape == (self.n,) else None
        if values is None or not all(math.isfinite(v) for v in values):
            raise ProblemDefinitionError(
                f"torque {u!r} must be a finite array of shape ({self.n},).", term=term,
                time_step=time_step, hint="Check the controller's output.")
        return values

    def reset(self, q0: np.ndarray, dq0: np.ndarray | None = None) -> Simulator:
        """Set the initial state ``q0, dq0`` ``(n,)`` at ``t = 0``, clear the log, re-seed."""
        if not self._ready:
            self.setup()
        state = self._checked_state(q0, np.zeros(self.n) if dq0 is None else dq0,
                                    "Simulator.reset", ("q0", "dq0"))
        self._rng = np.random.default_rng(self.seed)
        self._last_contact = None
        self._t = 0.0
        self._state = state
        self._rows: list[list[float]] = []
        self._fine: list[list[float]] = []
        self._inputs: list[tuple[float, ...]] = []
        self._rows.append(self._record(self._t, self._state))
        if self.record_substeps:
            self._fine.append(self._rows[-1])
        return self

    @property
    def t(self) -> float:
        """Current simulation time [s]."""
        return self._t

    @property
    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """Current ``(q, dq)``."""
        s = self._require_state()
        return np.array(s[:self.n]), np.array(s[self.n:])

    def _require_state(self) -> list[float]:
        if self._state is None:
            raise ProblemDefinitionError("the simulator has no state yet.", term="Simulator",
                                         hint="Call sim.reset(q0, dq0) before make_step(u).")
        return self._state

    def _depth(self, q: list[float]) -> float:
        """How deep the EE centre is inside the table [m] at the joint angles ``q[:n]`` (a
        state ``[q, dq]`` will do) (<= 0: above it; -inf: no table)."""
        if self._table is None:
            return -math.inf
        if self._fast:
            l1, l2 = self._c[5], self._c[6]
            return (self._table[0] + l1 * math.cos(q[0])
                    + l2 * math.cos(q[0] + q[1]))  # two-link only
        qa = np.asarray(q[:self.n], float)
        return self._table[0] - float(self.arm.forward_kinematics(qa)[-1])

    def _diverged(self, t: float, step: int, sub: int, good: list[float], bad: list[float],
                  u: list[float], h: float,
                  last_contact: tuple | None) -> SimulationDivergedError:
        """The divergence error: what left its bound, the state, and the likely cause
        (``last_contact``: the last substep in contact, ``(t, *q)``, or ``None``)."""
        n = self.n
        speed = max(abs(v) for v in bad[n:])
        if not all(math.isfinite(v) for v in bad):
            what = "the state became non-finite"
        elif speed > DQ_MAX:
            what = f"a joint speed reached {speed:.3g} rad/s (bound {DQ_MAX:g} rad/s)"
        else:
            what = (f"the end-effector is {self._depth(bad[:n]):.4g} m inside the "
                    f"table (bound {PENETRATION_MAX:g} m)")

        def vec(v: list[float], fmt: str) -> str:
            return "(" + ", ".join(format(x, fmt) for x in v) + ")"

        state = (f"last finite state q = {vec(good[:n], '.4g')} rad, dq = "
                 f"{vec(good[n:], '.4g')} rad/s, applied torque {vec(u, '.3g')} N m")
        # velocity the held torque alone adds in one control period
        M = np.asarray(self.arm.mass_matrix(np.asarray(good[:n], float)), float)
        kick = self.tau * float(np.max(np.abs(np.linalg.solve(M, np.asarray(u, float)))))
        # touched the table within the last five control periods?
        recent = last_contact is not None and t - last_contact[0] <= 5 * self.tau
        in_contact = recent or (all(math.isfinite(v) for v in bad[:n])
                                and self._depth(bad[:n]) > 0)
        if kick > 0.1 * DQ_MAX:
            cause = (f"torque size: holding {vec(u, '.3g')} N m for tau = {self.tau:g} s "
                     f"alone adds ~{kick:.3g} rad/s")
            hint = ("limit the controller's torque (the planned torques of the sliding task "
                    "add at most ~5 rad/s per period).")
        elif in_contact:
            from acmpc_lib.arm.contact import stable_step_size

            pose = last_contact[1:] if recent else tuple(good[:n])
            h_max = stable_step_size(self.arm, np.array(pose), self.contact)
            if h > h_max:
                cause = (f"step size: the RK4 step h = {h:.3g} s is above the stable step "
                         f"{h_max:.3g} s of the table contact at this pose")
                hint = ("increase substeps or lower TableContact.stiffness "
                        "(see contact.stable_step_size).")
            else:
                cause = (f"contact: the table (stiffness {self._table[1]:g} N/m) does not "
                         f"hold the arm, although the step h = {h:.3g} s is stable")
                hint = ("a stiffer table (TableContact.stiffness) holds the arm within the "
                        "bound; also check the table height and any torque pushing down.")
        else:
            cause = f"step size: h = tau / substeps = {h:.3g} s is too large for this motion"
            hint = "increase substeps."
        return SimulationDivergedError(
            f"the simulation diverged at t = {t:.6g} s (RK4 substep {sub} of "
            f"{self.substeps}): {what}; {state}. Likely cause: {cause}.",
            term="Simulator", time_step=step, hint=hint)

    # ------------------------------------------------------------------ physics (hot path)
    def _contact(self, q1: float, q2: float, d1: float, d2: float) -> tuple[float, float]:
        """Raw and applied normal force [N] at a state (0, 0 without contact)."""
        if self._table is None:
            return 0.0, 0.0
        height, k, d, clamp = self._table
        l1, l2 = self._c[5], self._c[6]
        b = q1 + q2
        dist = -l1 * math.cos(q1) - l2 * math.cos(b) - height
        if dist >= 0.0:
            return 0.0, 0.0
        g1 = l1 * math.sin(q1) + l2 * math.sin(b)
        g2 = l2 * math.sin(b)
        raw = -k * dist - d * (g1 * d1 + g2 * d2)
        return raw, (max(raw, 0.0) if clamp else raw)

    def _rhs(self, t: float, q1: float, q2: float, d1: float, d2: float,
             u1: float, u2: float) -> tuple[float, float]:
        """Joint accelerations [rad/s^2] with contact and disturbance torques."""
        A, B, C, G1, G2, l1, l2 = self._c
        c2, s2 = math.cos(q2), math.sin(q2)
        b = q1 + q2
        sa, sb, ca, cb = math.sin(q1), math.sin(b), math.cos(q1), math.cos(b)
        h = C * s2
        r1 = u1 + h * (2.0 * d1 * d2 + d2 * d2) - G1 * sa - G2 * sb
        r2 = u2 - h * d1 * d1 - G2 * sb
        # Jacobian of the EE centre (rows x, y)
        jx1, jx2 = l1 * ca + l2 * cb, l2 * cb
        jy1, jy2 = l1 * sa + l2 * sb, l2 * sb
        if self._table is not None:
            f = self._contact(q1, q2, d1, d2)[1]
            r1 += jy1 * f
            r2 += jy2 * f
        if self.disturbance is not None:
            fx, fy = self.disturbance.at(t)
            r1 += jx1 * fx + jy1 * fy
            r2 += jx2 * fx + jy2 * fy
        m11, m12, m22 = A + B + 2.0 * C * c2, B + C * c2, B
        det = m11 * m22 - m12 * m12
        return (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det

    def _rk4(self, t: float, s: list[float], h: float, u1: float, u2: float) -> list[float]:
        q1, q2, d1, d2 = s
        f = self._rhs
        a1, a2 = f(t, q1, q2, d1, d2, u1, u2)
        hh = 0.5 * h
        k2q1, k2q2 = d1 + hh * a1, d2 + hh * a2
        b1, b2 = f(t + hh, q1 + hh * d1, q2 + hh * d2, k2q1, k2q2, u1, u2)
        k3q1, k3q2 = d1 + hh * b1, d2 + hh * b2
        c1, c2 = f(t + hh, q1 + hh * k2q1, q2 + hh * k2q2, k3q1, k3q2, u1, u2)
        k4q1, k4q2 = d1 + h * c1, d2 + h * c2
        e1, e2 = f(t + h, q1 + h * k3q1, q2 + h * k3q2, k4q1, k4q2, u1, u2)
        s6 = h / 6.0
        return [q1 + s6 * (d1 + 2.0 * k2q1 + 2.0 * k3q1 + k4q1),
                q2 + s6 * (d2 + 2.0 * k2q2 + 2.0 * k3q2 + k4q2),
                d1 + s6 * (a1 + 2.0 * b1 + 2.0 * c1 + e1),
                d2 + s6 * (a2 + 2.0 * b2 + 2.0 * c2 + e2)]

    def _record(self, t: float, s: list[float]) -> list[float]:
        if not self._fast:
            return self._record_any(t, s)
        q1, q2, d1, d2 = s
        l1, l2 = self._c[5], self._c[6]
        raw, applied = self._contact(q1, q2, d1, d2)
        ex = l1 * math.sin(q1) + l2 * math.sin(q1 + q2)
        ey = -l1 * math.cos(q1) - l2 * math.cos(q1 + q2)
        return [t, q1, q2, d1, d2, ex, ey, applied, raw]

    # ------------------------------------------------------------------ physics (any model)
    def _contact_any(self, q: np.ndarray, dq: np.ndarray,
                     p: np.ndarray) -> tuple[float, float, np.ndarray | None]:
        """Raw and applied normal force [N] at ``(q, dq)`` with the contact point ``p``
        ``(dim,)``, and the gradient ``(n,)`` of its height (only evaluated in contact)."""
        if self._table is None:
            return 0.0, 0.0, None
        height, k, d, clamp = self._table
        dist = float(p[-1]) - height
        if dist >= 0.0:
            return 0.0, 0.0, None
        grad = self.arm.jacobian(q)[-1]
        raw = -k * dist - d * float(grad @ dq)
        return raw, (max(raw, 0.0) if clamp else raw), grad

    def _rhs_any(self, t: float, q: np.ndarray, dq: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Joint accelerations [rad/s^2] ``(n,)``: ``M^-1 (u + J^T (f e_up + f_ext) - F)``."""
        arm = self.arm
        if self._table is not None:
            _, f, grad = self._contact_any(q, dq, arm.forward_kinematics(q))
            if grad is not None:
                u = u + f * grad
        if self.disturbance is not None:
            force = self.disturbance.at(t)
            if any(force):
                return arm.forward_dynamics(q, dq, u, np.asarray(force))
        return arm.forward_dynamics(q, dq, u)

    def _rk4_any(self, t: float, s: list[float], h: float, u: np.ndarray) -> list[float]:
        n = self.n
        x = np.asarray(s, dtype=float)
        q, dq = x[:n], x[n:]
        f = self._rhs_any
        hh = 0.5 * h
        a1 = f(t, q, dq, u)
        v2 = dq + hh * a1
        a2 = f(t + hh, q + hh * dq, v2, u)
        v3 = dq + hh * a2
        a3 = f(t + hh, q + hh * v2, v3, u)
        v4 = dq + h * a3
        a4 = f(t + h, q + h * v3, v4, u)
        s6 = h / 6.0
        new_q = q + s6 * (dq + 2.0 * v2 + 2.0 * v3 + v4)
        new_dq = dq + s6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        return [*new_q.tolist(), *new_dq.tolist()]

    def _record_any(self, t: float, s: list[float]) -> list[float]:
        n = self.n
        q, dq = np.asarray(s[:n], float), np.asarray(s[n:], float)
        p = self.arm.forward_kinematics(q)
        raw, applied, _ = self._contact_any(q, dq, p)
        return [t, *s, *np.asarray(p, float).tolist(), applied, raw]

    # ------------------------------------------------------------------ stepping
    def make_step(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Hold ``u + noise`` [N m] ``(n,)`` for one period; return the new ``(q, dq)``."""
        s = self._require_state()
        n = self.n
        u = self._checked_torque(u, "Simulator.make_step", len(self._inputs))
        noise = (self._rng.normal(0.0, self.noise_sigma, n) if self._noisy else np.zeros(n))
        applied = [float(a) + float(b) for a, b in zip(u, noise, strict=True)]
        step = len(self._inputs)
        fine: list[list[float]] | None = [] if self.record_substeps else None
        s, self._last_contact = self._period(s, applied, step, self._t, fine,
                                             self._last_contact)
        if fine is not None:
            self._fine.extend(fine)
        self._state = s
        self._t = (step + 1) * self.tau
        self._inputs.append((*(float(v) for v in u), *(float(v) for v in noise)))
        self._rows.append(self._record(self._t, s))
        return np.array(s[:n]), np.array(s[n:])

    def one_period(self, q: np.ndarray, dq: np.ndarray,
                   u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The noise-free one-period map: hold ``u`` [N m] for ``tau`` from ``(q, dq)``
        [rad, rad/s] at ``t = 0``; return the next ``(q, dq)``, all ``(n,)``.

        The same arithmetic, checks and errors as ``reset(q, dq)`` then ``make_step(u)``
        without noise, bit for bit (``tests/arm/test_simulator.py``), but the simulator's
        own state, log and random stream are left as they were, and nothing is recorded.
        This is the map the seam evaluates a dozen times per control step
        (:mod:`acmpc_lib.arm.seam`), where a reset's log and generator were most of the
        cost."""
        if not self._ready:
            self.setup()
        n = self.n
        s = self._checked_state(q, dq, "Simulator.one_period", ("q", "dq"))
        applied = self._checked_torque(u, "Simulator.one_period", None)
        s, _ = self._period(s, applied, 0, 0.0, None, None)
        return np.array(s[:n]), np.array(s[n:])

    def one_period_sensitivity(self, q: np.ndarray, dq: np.ndarray, u: np.ndarray
                               ) -> tuple[np.ndarray, np.ndarray] | None:
        """``d q(tau)/du`` and ``d dq(tau)/du``, each ``(n, n)`` [rad/(N m), rad/(s N m)], of
        :meth:`one_period` in free motion: the tangent-linear of the very RK4 substeps it
        takes (the derivative of the discrete map, not of the continuous flow), one pass
        with the arm's ``forward_dynamics_derivatives`` at every stage instead of ``n``
        extra simulations. ``None`` (differentiate numerically) when this simulator has a
        table or a disturbance, when the arm has no such method (the exact two-link arm),
        or when the pass leaves the simulator's physical bounds.
        ``tests/arm/test_pinocchio_arm.py`` checks it against central differences of
        :meth:`one_period`.
        """
        derivs = getattr(self.arm, "forward_dynamics_derivatives", None)
        if derivs is None or self.contact is not None or self.disturbance is not None:
            return None
        if not self._ready:
            self.setup()
        n = self.n
        s = self._checked_state(q, dq, "Simulator.one_period_sensitivity", ("q", "dq"))
        u = np.asarray(self._checked_torque(u, "Simulator.one_period_sensitivity", None),
                       float)
        x = np.asarray(s, float)
        q, v = x[:n], x[n:]
        Q, V = np.zeros((n, n)), np.zeros((n, n))
        h = self.tau / self.substeps
        hh, s6 = 0.5 * h, h / 6.0

        def stage(qs, vs, Qs, Vs):
            a, d_q, d_v, d_u = derivs(qs, vs, u)
            return a, d_q @ Qs + d_v @ Vs + d_u

        for _ in range(self.substeps):  # the stages of _rk4_any, with their sensitivities
            a1, A1 = stage(q, v, Q, V)
            v2, V2 = v + hh * a1, V + hh * A1
            a2, A2 = stage(q + hh * v, v2, Q + hh * V, V2)
            v3, V3 = v + hh * a2, V + hh * A2
            a3, A3 = stage(q + hh * v2, v3, Q + hh * V2, V3)
            v4, V4 = v + h * a3, V + h * A3
            a4, A4 = stage(q + h * v3, v4, Q + h * V3, V4)
            q_next = q + s6 * (v + 2.0 * v2 + 2.0 * v3 + v4)
            Q = Q + s6 * (V + 2.0 * V2 + 2.0 * V3 + V4)
            v = v + s6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
            V = V + s6 * (A1 + 2.0 * A2 + 2.0 * A3 + A4)
            q = q_next
            if not (np.all(np.abs(v) <= DQ_MAX) and np.all(np.isfinite(q))
                    and np.all(np.isfinite(Q)) and np.all(np.isfinite(V))):
                return None
        return Q, V

    def _period(self, s: list[float], applied: list[float], step: int, t0: float,
                fine: list[list[float]] | None, contact: tuple | None
                ) -> tuple[list[float], tuple | None]:
        """Integrate one period from the state ``s`` (``[q, dq]``) at time ``t0`` under the
        torque ``applied``; the new state and the last substep in contact ``(t, *q)``
        (``contact``: the one before this period, or ``None``). Records each substep into
        ``fine`` unless it is ``None``; raises :class:`SimulationDivergedError` past the
        physical bounds."""
        n = self.n
        h = self.tau / self.substeps
        if (fine is None and self._fast and self._table is None
                and self.disturbance is None):  # the seam's free-motion map (two-link)
            u1, u2 = applied[0], applied[1]  # two-link only
            new = _free_period_two_link(self._c, s, h, self.substeps, u1, u2)
            if new is not None:
                return new, contact
            # out of bounds somewhere: the substep loop below finds where, and says why
        applied_arr = np.asarray(applied)
        for i in range(self.substeps):
            t_i = t0 + i * h
            try:
                if self._fast:
                    new = self._rk4(t_i, s, h, applied[0], applied[1])  # two-link only
                else:
                    new = self._rk4_any(t_i, s, h, applied_arr)
            except (ValueError, OverflowError, ZeroDivisionError):  # cos(inf), overflow
                new = [math.nan] * (2 * n)
            # physical bounds after every substep (NaN fails every comparison)
            if self._fast:
                ok = (abs(new[2]) <= DQ_MAX and abs(new[3]) <= DQ_MAX
                      and math.isfinite(new[0]) and math.isfinite(new[1]))  # two-link only
            else:
                ok = (all(abs(v) <= DQ_MAX for v in new[n:])
                      and all(math.isfinite(v) for v in new[:n]))
            if not ok:
                raise self._diverged(t_i + h, step, i + 1, s, new, applied, h, contact)
            depth = self._depth(new)
            if depth > 0.0:
                if depth > PENETRATION_MAX:
                    raise self._diverged(t_i + h, step, i + 1, s, new, applied, h, contact)
                contact = (t_i + h, *new[:n])
            s = new
            if fine is not None:
                fine.append(self._record(step * self.tau + (i + 1) * h, s))
        return s, contact

    @property
    def log(self) -> SimulationLog:
        """The recorded run as arrays (a fresh copy on every access)."""
        self._require_state()
        n = self.n
        inp = np.array(self._inputs, dtype=float).reshape(-1, 2 * n)
        return SimulationLog(states=_state_log(self._rows, n, self.dim), u=inp[:, :n],
                             noise=inp[:, n:], applied_torque=inp[:, :n] + inp[:, n:],
                             substeps=(_state_log(self._fine, n, self.dim)
                                       if self.record_substeps else None),
                             tau=self.tau)


def _free_period_two_link(c: tuple[float, ...], s: list[float], h: float, substeps: int,
                          u1: float, u2: float) -> list[float] | None:
    """``substeps`` RK4 steps of size ``h`` [s] of the two-link arm in free motion (no table,
    no disturbance) from the state ``s = [q1, q2, dq1, dq2]`` under the held torque
    ``(u1, u2)`` [N m]; ``c``: :meth:`Simulator.setup`'s constants ``(A, B, C, g P1, g P2,
    ...)``. :meth:`Simulator._rk4` with :meth:`Simulator._rhs` inlined in its stage loop: the
    same operations in the same order, so the same numbers bit for bit
    (``tests/arm/test_simulator.py``), in about 0.7 times the time (no call and no attribute
    look-up per stage). The seam's smooth mode evaluates this map about nine times per control
    step. ``None`` when a substep leaves the physical bounds (or the arithmetic fails): the
    caller's substep loop then finds where and raises the explaining error."""
    A, B, C, G1, G2 = c[:5]
    sin, cos, isfinite = math.sin, math.cos, math.isfinite
    AB, C2 = A + B, 2.0 * C
    q1, q2, d1, d2 = s
    hh, s6 = 0.5 * h, h / 6.0
    # after stage k: the next stage's point is (q + step dq_k, dq + step a_k), and RK4 weighs
    # the next stage by w (dq_1 .. dq_4 and a_1 .. a_4 with weights 1, 2, 2, 1)
    after = ((hh, 2.0), (hh, 2.0), (h, 1.0))
    try:
        for _ in range(substeps):
            x1, x2, v1, v2 = q1, q2, d1, d2
            sq1, sq2 = d1, d2
            for k in range(4):
                # the accelerations at (x, v): Simulator._rhs's arithmetic, free motion
                c2, hs, sb = cos(x2), C * sin(x2), sin(x1 + x2)
                r1 = u1 + hs * (2.0 * v1 * v2 + v2 * v2) - G1 * sin(x1) - G2 * sb
                r2 = u2 - hs * v1 * v1 - G2 * sb
                m11, m12 = AB + C2 * c2, B + C * c2
                det = m11 * B - m12 * m12
                a1, a2 = (B * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det
                if k == 0:
                    sd1, sd2 = a1, a2
                else:
                    w = after[k - 1][1]
                    sd1, sd2 = sd1 + w * a1, sd2 + w * a2
                if k < 3:
                    step, w = after[k]
                    x1, x2 = q1 + step * v1, q2 + step * v2
                    v1, v2 = d1 + step * a1, d2 + step * a2
                    sq1, sq2 = sq1 + w * v1, sq2 + w * v2
            q1, q2 = q1 + s6 * sq1, q2 + s6 * sq2
            d1, d2 = d1 + s6 * sd1, d2 + s6 * sd2
            # the bounds of Simulator._period after every substep (NaN fails them all)
            if not (abs(d1) <= DQ_MAX and abs(d2) <= DQ_MAX and isfinite(q1)
                    and isfinite(q2)):
                return None
    except (ValueError, OverflowError, ZeroDivisionError):
        return None
    return [q1, q2, d1, d2]


def _state_log(rows: list[list[float]], n: int, dim: int) -> StateLog:
    """Rows ``[t, q (n), dq (n), ee (dim), applied, raw]`` as a :class:`StateLog`."""
    a = np.array(rows, dtype=float).reshape(-1, 1 + 2 * n + dim + 2)
    e = 1 + 2 * n + dim
    return StateLog(t=a[:, 0], q=a[:, 1:1 + n].copy(), dq=a[:, 1 + n:1 + 2 * n].copy(),
                    ee=a[:, 1 + 2 * n:e].copy(), contact_force=a[:, e].copy(),
                    contact_force_raw=a[:, e + 1].copy())


def simulate(arm: ArmModel, q0: np.ndarray, dq0: np.ndarray, torques: np.ndarray,
             contact: TableContact | None = None, tau: float = 0.01, substeps: int = 10,
             noise_sigma: float = 0.0, seed: int | None = None,
             disturbance: ForceDisturbance | None = None,
             record_substeps: bool = False) -> SimulationLog:
    """Open-loop run: hold each row of ``torques`` ``(K, n)`` [N m] for ``tau``; return the log."""
    torques = np.asarray(torques, dtype=float)
    n = getattr(arm, "n", None)
    if torques.ndim != 2 or torques.shape[1] != n:
        raise ProblemDefinitionError(f"torques has shape {torques.shape}, expected (K, {n}).",
                                     term="simulate", hint="One row per control period.")
    sim = Simulator(arm, contact, tau=tau, substeps=substeps, noise_sigma=noise_sigma,
                    seed=seed, disturbance=disturbance, record_substeps=record_substeps)
    sim.reset(q0, dq0)
    for u in torques:
        sim.make_step(u)
    return sim.log
