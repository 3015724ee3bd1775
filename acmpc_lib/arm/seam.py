"""The seam between the controller's discrete positions and the simulator's zero-order hold.

KOMO (and therefore ACMPC) thinks in positions at the control instants only: a controller
step ``t`` gets the prefix ``(x_{t-2}, x_{t-1})`` and answers the next position ``x_t``. The
simulator (:mod:`acmpc_lib.arm.simulator`) holds one torque ``u_t`` for ``tau`` seconds and
integrates the continuous arm (RK4 substeps, table contact). :class:`ZeroOrderHoldSeam` is the
controller's one picture of that hold. It answers three questions:

1. **Measured state -> prefix** (:meth:`ZeroOrderHoldSeam.prefix`). The prefix is built from
   the *measured positions at the last two control instants*:
   ``x_{t-1} = q(t tau)``, ``x_{t-2} = q((t-1) tau)``. At ``t = 0`` (no earlier measurement)
   it is the backward difference ``[q - tau dq; q]``, i.e. the rest prefix ``[q0; q0]`` when
   the arm starts at rest, which is the plan's own prefix. The previous measured position is
   controller state: :meth:`reset` forgets it.

2. **Which torque realises the next x_t** (:meth:`ZeroOrderHoldSeam.torque`). The torque
   ``u`` that, held for one period from the measured ``(q, dq)`` on the *noise-free, nominal*
   simulator (same arm model, same RK4 substeps, the controller's nominal table, no
   disturbance), makes the next sampled position exactly ``x_t``. It is the root of the
   2x2 system ``r(u) = Phi_q(q, dq, u) - x_t = 0`` where ``Phi`` is the simulator's one-step
   map, found by Newton's method (damped) with a forward-difference Jacobian
   ``dPhi_q/du`` (about ``tau^2/2 M(q)^{-1}`` in free motion, stiffer in contact), started
   from the constant-acceleration inverse dynamics ``M(q) a + F(q, dq)``,
   ``a = 2 (x_t - q - tau dq)/tau^2``. It stops when ``|r|_inf <= tol`` (default 1e-10 rad).
   The map is *discontinuous* in ``u`` where an RK4 stage crosses the table surface (the
   damper force ``-d dD/dt`` jumps from 0 on contact; a jump of ``d |dD/dt|`` of a few kN
   in one RK4 stage moves the next position by 1e-4 to 1e-3 rad, and at a hard impact
   several stages of several substeps cross), so the map is a staircase and an exact root
   may not exist: when Newton stalls below ``jump_tol`` (default 1e-2 rad; measured up to
   7e-3 rad when plain ACMPC hits a table 2-4 cm higher than its model, chapter 9) the best
   iterate is used and counted in :attr:`discontinuities` (expected, not warned); anything
   worse is counted in :attr:`fallbacks` and warned with :class:`SeamFallbackWarning`.

3. **How velocity enters.** Only through the physics: the measured ``dq`` is the initial
   velocity of the one-step map, so the torque accounts for the arm's true momentum; the
   prefix carries no velocity of its own, only the two measured positions (the KOMO velocity
   ``(x_{t-1} - x_{t-2})/tau`` is the *mean* velocity of the last period, not ``dq``).

Why this is exact and what it costs. Without noise and disturbance, if the controller's
answer is the plan (``x_t = x*_t`` whenever the prefix is the plan's), the arm is at the plan
at every control instant, the prefix is the plan's at the next step, and so on: the plan is a
fixed point of the closed loop. The price is hidden between the instants: for a double
integrator the positions fix only the *mean* of two consecutive torques,
``x_{t} - 2 x_{t-1} + x_{t-2} = tau^2 (u_t + u_{t-1}) / 2``, so the torque sequence keeps a free
alternating mode set by the initial velocity. A plan that starts from rest with a nonzero
acceleration excites it: the first torque is about twice the plan's inverse-dynamics torque
and the following ones alternate around it (chapter 4 computes it). The thesis's rule
(:func:`acmpc_lib.arm.transcription.torque_from_positions`) applies the acceleration of the
*start* of the interval instead and lags half a period behind the plan.

Lifecycle (like the simulator's)::

    seam = ZeroOrderHoldSeam(arm, TableContact(height=-0.65), tau=0.01)
    seam.setup()                        # the noise-free simulator used as workspace
    seam.reset()                        # forget the previous measurement
    prefix = seam.prefix(t, q, dq)      # remembers q for step t + 1
    u = seam.torque(q, dq, x_t)         # next sampled position is x_t
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from acmpc_lib.arm.contact import TableContact
from acmpc_lib.arm.robot import TwoLinkArm
from acmpc_lib.arm.simulator import PENETRATION_MAX, Simulator
from acmpc_lib.arm.transcription import prefix_from_state
from acmpc_lib.errors import ProblemDefinitionError


class SeamFallbackWarning(RuntimeWarning):
    """Newton's method of :meth:`ZeroOrderHoldSeam.torque` stopped above its tolerance."""


@dataclass(frozen=True)
class SeamSolve:
    """What one :meth:`ZeroOrderHoldSeam.torque` did.

    Attributes
    ----------
    u: ``(2,)`` the torque [N m].
    residual: ``|Phi_q(q, dq, u) - x_t|_inf`` [rad] at the returned torque.
    iterations: Newton iterations used.
    map_evaluations: one-step simulations run (Jacobian columns included).
    converged: ``residual <= tol``.
    at_discontinuity: not converged, but ``residual <= jump_tol`` (see the module docstring).
    """

    u: np.ndarray
    residual: float
    iterations: int
    map_evaluations: int
    converged: bool
    at_discontinuity: bool = False


@dataclass
class ZeroOrderHoldSeam:
    """The controller's discrete picture of the simulator's zero-order hold (module docstring).

    Attributes
    ----------
    arm: the controller's arm model.
    contact: the controller's (nominal) table, ``None`` for free motion.
    tau: control period [s].
    substeps: RK4 steps per period, as in the simulator (default 10).
    tol: Newton tolerance on the next sampled position [rad] (``|.|_inf``).
    max_iter: Newton iterations before the fallback (best iterate, warned and counted).
    fd_step: forward-difference step of the Jacobian [N m].
    jump_tol: residual [rad] accepted silently where the map jumps (contact onset).
    fallbacks: :meth:`torque` calls that ended above ``jump_tol`` since :meth:`reset`.
    discontinuities: calls that stopped at a jump of the map, below ``jump_tol``.
    outside_model: one-step maps evaluated from a state deeper inside the nominal table than
        the simulator's penetration bound (``simulator.PENETRATION_MAX``). That happens only
        when the real table is lower than the controller believes (scenario 4 moved down):
        the arm is then where the controller's table cannot be, and the map is evaluated
        without the table (free motion) instead of with a contact force no real table gives.
    last: the :class:`SeamSolve` of the last :meth:`torque`.
    """

    arm: TwoLinkArm
    contact: TableContact | None = None
    tau: float = 0.01
    substeps: int = 10
    tol: float = 1e-10
    max_iter: int = 10
    fd_step: float = 0.1
    jump_tol: float = 1e-2
    fallbacks: int = 0
    discontinuities: int = 0
    last: SeamSolve | None = None
    outside_model: int = 0
    _sim: Simulator | None = field(default=None, repr=False)
    _free: Simulator | None = field(default=None, repr=False)
    _previous: tuple[int, np.ndarray] | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.tau) and self.tau > 0):
            raise ProblemDefinitionError(f"tau = {self.tau!r} must be positive.", term="seam",
                                         hint="The thesis uses tau = 0.01 s.")
        if not (self.tol > 0 and int(self.max_iter) >= 1 and self.fd_step > 0
                and self.jump_tol >= self.tol):
            raise ProblemDefinitionError(
                f"need tol > 0, max_iter >= 1, fd_step > 0, jump_tol >= tol; got {self.tol}, "
                f"{self.max_iter}, {self.fd_step}, {self.jump_tol}.", term="seam",
                hint="defaults: 1e-10 rad, 10, 0.1 N m, 1e-2 rad.")

    # ------------------------------------------------------------------ lifecycle
    def setup(self) -> ZeroOrderHoldSeam:
        """Build the noise-free, undisturbed simulator used as the one-step map."""
        if self._sim is None:
            self._sim = Simulator(self.arm, self.contact, tau=self.tau, substeps=self.substeps,
                                  noise_sigma=0.0, seed=0).setup()
            self._free = Simulator(self.arm, None, tau=self.tau, substeps=self.substeps,
                                   noise_sigma=0.0, seed=0).setup()
        return self

    def reset(self) -> None:
        """Forget the previous measured position and the counters."""
        self.setup()
        self._previous = None
        self.fallbacks = 0
        self.discontinuities = 0
        self.outside_model = 0
        self.last = None

    # ------------------------------------------------------------------ the one-step map
    def step(self, q: np.ndarray, dq: np.ndarray, u: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
        """The simulator's noise-free one-step map: ``(q, dq)`` held ``u`` for ``tau``.

        ``q`` [rad], ``dq`` [rad/s], ``u`` [N m], all ``(2,)``; returns the next
        ``(q, dq)``. The time origin is irrelevant (no disturbance).
        """
        sim = self.setup()._sim
        assert sim is not None and self._free is not None
        if sim._depth(float(q[0]), float(q[1])) > PENETRATION_MAX:
            self.outside_model += 1
            sim = self._free
        sim.reset(q, dq)
        return sim.make_step(u)

    def jacobian(self, q: np.ndarray, dq: np.ndarray, u: np.ndarray,
                 q_next: np.ndarray | None = None) -> np.ndarray:
        """Forward-difference ``d q_next / d u`` ``(2, 2)`` [rad/(N m)] of :meth:`step`.

        ``q_next``: the already computed ``step(q, dq, u)[0]`` (saves one simulation).
        """
        u = np.asarray(u, float)
        base = self.step(q, dq, u)[0] if q_next is None else np.asarray(q_next, float)
        J = np.empty((2, 2))
        for j in range(2):
            du = np.zeros(2)
            du[j] = self.fd_step
            J[:, j] = (self.step(q, dq, u + du)[0] - base) / self.fd_step
        return J

    # ------------------------------------------------------------------ the three rules
    def prefix(self, t: int, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """The KOMO prefix ``[x_{t-2}; x_{t-1}]`` ``(2, 2)`` at control step ``t``.

        ``x_{t-1} = q``; ``x_{t-2}`` is the position measured at step ``t - 1`` if this seam
        saw it, else ``q - tau dq`` (step 0: the rest prefix when ``dq = 0``). Remembers ``q``.
        """
        q = np.asarray(q, float)
        dq = np.asarray(dq, float)
        if q.shape != (2,) or dq.shape != (2,) or not np.all(np.isfinite([*q, *dq])):
            raise ProblemDefinitionError("q and dq must be finite arrays of shape (2,).",
                                         term="seam.prefix", time_step=int(t))
        prev = self._previous
        if prev is not None and prev[0] == int(t) - 1:
            out = np.stack([prev[1], q])
        else:
            out = prefix_from_state(q, dq, self.tau)
        self._previous = (int(t), q.copy())
        return out

    def initial_guess(self, q: np.ndarray, dq: np.ndarray, x_next: np.ndarray) -> np.ndarray:
        """Constant-acceleration inverse dynamics ``M(q) a + F(q, dq)`` [N m] ``(2,)``."""
        q, dq, x_next = (np.asarray(v, float) for v in (q, dq, x_next))
        acc = 2.0 * (x_next - q - self.tau * dq) / self.tau**2
        return np.asarray(self.arm.inverse_dynamics(q, dq, acc), float)

    def solve(self, q: np.ndarray, dq: np.ndarray, x_next: np.ndarray,
              u0: np.ndarray | None = None) -> SeamSolve:
        """Newton's method for ``step(q, dq, u)[0] = x_next`` (see the module docstring).

        Each iteration takes a fresh forward-difference Jacobian and the Newton step, halved
        (at most 8 times) until the residual decreases: the map has a kink where the contact
        starts inside the period (the damper force jumps at ``D = 0``), across which full
        steps can cycle. ``u0``: start [N m] (default :meth:`initial_guess`). Never raises on
        non-convergence (see :meth:`torque`).
        """
        q, dq, x_next = (np.asarray(v, float) for v in (q, dq, x_next))
        if x_next.shape != (2,) or not np.all(np.isfinite(x_next)):
            raise ProblemDefinitionError(f"x_next {x_next!r} must be finite, shape (2,).",
                                         term="seam.torque", hint="the controller's x_t.")
        u = self.initial_guess(q, dq, x_next) if u0 is None else np.asarray(u0, float)
        q_next = self.step(q, dq, u)[0]
        r = q_next - x_next
        res = float(np.max(np.abs(r)))
        evals, it = 1, 0
        while res > self.tol and it < self.max_iter:
            J = self.jacobian(q, dq, u, q_next)
            evals += 2
            it += 1
            try:
                du = np.linalg.solve(J, r)
            except np.linalg.LinAlgError:
                break
            lam, accepted = 1.0, False
            for _ in range(9):
                u_try = u - lam * du
                q_try = self.step(q, dq, u_try)[0]
                evals += 1
                r_try = q_try - x_next
                res_try = float(np.max(np.abs(r_try)))
                if np.isfinite(res_try) and res_try < res:
                    u, q_next, r, res, accepted = u_try, q_try, r_try, res_try, True
                    break
                lam *= 0.5
            if not accepted:
                break
        return SeamSolve(u=u, residual=res, iterations=it, map_evaluations=evals,
                         converged=res <= self.tol,
                         at_discontinuity=self.tol < res <= self.jump_tol)

    def torque(self, q: np.ndarray, dq: np.ndarray, x_next: np.ndarray,
               u0: np.ndarray | None = None) -> np.ndarray:
        """Torque ``(2,)`` [N m] whose zero-order hold from ``(q, dq)`` samples ``x_next``.

        Falls back to the best Newton iterate when the tolerance is not met: below
        ``jump_tol`` counted in :attr:`discontinuities`; above it counted in
        :attr:`fallbacks` and warned with :class:`SeamFallbackWarning`.
        """
        sol = self.solve(q, dq, x_next, u0)
        self.last = sol
        if sol.at_discontinuity:
            self.discontinuities += 1
        elif not sol.converged:
            self.fallbacks += 1
            warnings.warn(SeamFallbackWarning(
                f"seam: Newton stopped at |x_next error| = {sol.residual:.2e} rad > "
                f"jump_tol {self.jump_tol:.0e} after {sol.iterations} iterations; the best "
                "torque is used (raise max_iter or jump_tol)."), stacklevel=2)
        return sol.u

    def trajectory(self, q0: np.ndarray, dq0: np.ndarray, x: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Open-loop torques that make the noise-free simulator sample ``x`` exactly.

        From ``(q0, dq0)`` at 0 s, ``x`` ``(T, 2)`` are the positions wanted at ``tau .. T
        tau``. Returns ``u`` ``(T, 2)`` [N m], and the positions ``(T+1, 2)`` [rad] and
        velocities ``(T+1, 2)`` [rad/s] the map reaches at the instants ``0 .. T tau``.
        """
        x = np.asarray(x, float)
        if x.ndim != 2 or x.shape[1] != 2:
            raise ProblemDefinitionError(f"x has shape {x.shape}, expected (T, 2).",
                                         term="seam.trajectory")
        q, dq = np.asarray(q0, float), np.asarray(dq0, float)
        u = np.empty_like(x)
        qs, dqs = [q], [dq]
        for s, target in enumerate(x):
            u[s] = self.torque(q, dq, target)
            q, dq = self.step(q, dq, u[s])
            qs.append(q)
            dqs.append(dq)
        return u, np.array(qs), np.array(dqs)
