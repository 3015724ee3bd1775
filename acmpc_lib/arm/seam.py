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

2. **Which torque realises the next x_t** (:meth:`ZeroOrderHoldSeam.torque`), in one of two
   modes (``mode``):

   * ``"smooth"`` (the default). The torque ``u`` held for one period from the measured
     ``(q, dq)`` minimises ``|q(t+tau) - x_t|^2 + (beta tau)^2 |dq(t+tau) - v_t|^2`` on the
     noise-free one-step map of the arm in *free motion* (:meth:`solve_smooth`, Gauss-Newton
     from the double integrator's answer). ``v_t`` is the velocity wanted at the next instant,
     the central difference ``(x_{t+1} - q) / (2 tau)`` of the controller's next two positions
     (:meth:`reference_velocity`; the ACMPC adapter takes ``x_{t+1}`` from the MPC's
     prediction). ``beta`` (``weight``, in control periods) is the trade-off: ``0`` matches
     the next position only, larger values follow the velocity and leave the sample by a few
     mrad. For the unit double integrator the error ``(e, tau de)`` after one period is
     ``(1/D) [[b, b/2], [-1/2, -1/4]] (e, tau de)`` with ``b = beta^2``, ``D = b + 1/4``:
     eigenvalues ``0`` and ``(b - 1/4) / (b + 1/4)``, so ``beta = 0`` keeps the undamped
     alternating mode ``-1`` of the exact seam, ``beta = 1/2`` is deadbeat and ``beta > 1/2``
     decays without alternating (:data:`SMOOTH_WEIGHT`; the first period after a start uses
     :data:`START_WEIGHT`).

     *Why free motion.* The controller must not brake on a table that may not be there: a map
     with the nominal table answers a target inside the table with the torque that would press
     on it, and when the real table is lower (scenario 4) the arm falls through the missing
     table and is thrown off the plan. In free motion the torque is what the arm needs without
     support; the MPC keeps the table in its constraints, and a real table's push-back shows up
     in the next measurement. Offline, for a whole reference (:meth:`trajectory`, the PIDs'
     feed-forward), the table is known and the map includes it.

   * ``"exact"`` (the plan-reproduction demonstration). The torque that, held for one period
     from the measured ``(q, dq)`` on the *noise-free, nominal* simulator (same arm model, same
     RK4 substeps, the controller's nominal table, no disturbance), makes the next sampled
     position exactly ``x_t``: the root of the 2x2 system ``r(u) = Phi_q(q, dq, u) - x_t = 0``,
     found by Newton's method (damped) with a forward-difference Jacobian ``dPhi_q/du`` (about
     ``tau^2/2 M(q)^{-1}`` in free motion, stiffer in contact), started from the
     constant-acceleration inverse dynamics ``M(q) a + F(q, dq)``,
     ``a = 2 (x_t - q - tau dq)/tau^2``. It stops when ``|r|_inf <= tol`` (default 1e-10
     rad). The map is *discontinuous* in ``u`` where an RK4 stage crosses the table surface
     (the damper force ``-d dD/dt`` jumps from 0 on contact; a jump of ``d |dD/dt|`` of a few
     kN in one RK4 stage moves the next position by 1e-4 to 1e-3 rad), so the map is a
     staircase and an exact root may not exist: when Newton stalls below ``jump_tol``
     (default 1e-2 rad) the best iterate is used and counted in :attr:`discontinuities`
     (expected, not warned); anything worse is counted in :attr:`fallbacks` and warned with
     :class:`SeamFallbackWarning`.

3. **How velocity enters.** Through the physics: the measured ``dq`` is the initial velocity
   of the one-step map, so the torque accounts for the arm's true momentum; in the smooth
   mode also through ``v_t``. The prefix carries no velocity of its own, only the two measured
   positions (the KOMO velocity ``(x_{t-1} - x_{t-2})/tau`` is the *mean* velocity of the last
   period, not ``dq``).

Why the exact mode is exact and what it costs. Without noise and disturbance, if the
controller's answer is the plan (``x_t = x*_t`` whenever the prefix is the plan's), the arm is
at the plan at every control instant, the prefix is the plan's at the next step, and so on: the
plan is a fixed point of the closed loop. The price is hidden between the instants: for a
double integrator the positions fix only the *mean* of two consecutive torques,
``x_{t} - 2 x_{t-1} + x_{t-2} = tau^2 (u_t + u_{t-1}) / 2``, so the torque sequence keeps a free
alternating mode set by the initial velocity. A plan that starts from rest with a nonzero
acceleration excites it: the first torque is 2.8x the plan's inverse-dynamics torque and the
following ones alternate around it for the whole run (chapter 4 computes it). The smooth mode
gives up exactness at the samples (about 0.01 rad at the start, where the plan asks for a
velocity jump) for torques as smooth as the plan's. The thesis's rule
(:func:`acmpc_lib.arm.transcription.torque_from_positions`) applies the acceleration of the
*start* of the interval instead and lags half a period behind the plan.

Lifecycle (like the simulator's)::

    seam = ZeroOrderHoldSeam(arm, TableContact(height=-0.65), tau=0.01)   # mode="smooth"
    seam.setup()                        # the noise-free simulators used as workspace
    seam.reset()                        # forget the previous measurement
    prefix = seam.prefix(t, q, dq)      # remembers q for step t + 1
    v = seam.reference_velocity(q, x_t, x_t1)          # velocity wanted at the next instant
    u = seam.torque(q, dq, x_t, v_next=v)              # exact mode: next sample is x_t
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from acmpc_lib.arm.contact import TableContact
from acmpc_lib.arm.model import ArmModel
from acmpc_lib.arm.simulator import PENETRATION_MAX, Simulator
from acmpc_lib.arm.transcription import prefix_from_state
from acmpc_lib.errors import ProblemDefinitionError

#: The seam's modes (:class:`ZeroOrderHoldSeam`).
SEAM_MODES = ("smooth", "exact")
#: Default ``beta`` of the smooth mode after the first period. For a double integrator the
#: hold's error dynamics have the eigenvalues 0 and ``(beta^2 - 1/4) / (beta^2 + 1/4)``
#: (module docstring): ``beta < 1/2`` leaves an alternating mode (``-1`` at ``beta = 0``,
#: the exact seam), ``beta = 1/2`` is deadbeat, ``beta > 1/2`` decays monotonically, 0.44
#: per period at 0.8. Chosen on chapter 4's trade-off: with the MPC in the loop the MPC's
#: own corrections excite the alternating side, so the weight sits on the monotone side.
SMOOTH_WEIGHT = 0.8
#: Default ``beta`` of the first period (a prefix without history: the start from rest).
#: The plan starts with a velocity jump that no held torque follows (read centrally, the
#: rest prefix ``x_{-2} = x_{-1}`` has velocity ``(x*_0 - x*_{-2}) / (2 tau) != 0``); a
#: lighter weight there keeps the start-up lag small (0.011 rad) at a first torque of
#: 2.4x the plan's instead of 2.3x (chapter 4).
START_WEIGHT = 0.4
#: Gauss-Newton's stop [rad] in the smooth mode: a step that moves the next position by
#: less is below what the forward-difference Jacobian resolves near a contact kink.
SMOOTH_TOL = 1e-8
#: Fewest joints from which ``smooth_jacobian="auto"`` takes the tangent-linear map: one pass
#: costs about 2.3 one-period simulations (291 vs 655 us on the pinocchio two-link arm, 409
#: vs 927 us on the UR5), forward differences cost ``n``. Below it (every two-link arm,
#: exact or pinocchio) the two models also differentiate alike and agree to round-off.
TANGENT_MIN_JOINTS = 3
#: Largest accepted ``beta``: ten periods of velocity weight (beyond it the position is
#: all but ignored).
WEIGHT_MAX = 10.0


class SeamFallbackWarning(RuntimeWarning):
    """Newton's method of :meth:`ZeroOrderHoldSeam.torque` stopped above its tolerance."""


@dataclass(frozen=True)
class SeamSolve:
    """What one :meth:`ZeroOrderHoldSeam.torque` did.

    Attributes
    ----------
    u: ``(n,)`` the torque [N m] (``n = arm.n`` joints).
    residual: ``|Phi_q(q, dq, u) - x_t|_inf`` [rad] at the returned torque.
    iterations: Newton iterations used.
    map_evaluations: one-step simulations run (Jacobian columns included; a tangent-linear
        pass of the simulator counts as one).
    converged: exact mode: ``residual <= tol``; smooth mode: the last Gauss-Newton step
        moved the next position by at most ``tol``.
    at_discontinuity: not converged, but ``residual <= jump_tol`` (exact mode; see the module
        docstring).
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
    contact: the controller's (nominal) table, ``None`` for free motion. Used by the
        ``"exact"`` mode only: the ``"smooth"`` mode's map is free motion (module docstring).
    tau: control period [s].
    mode: ``"smooth"`` (default: least squares on the next position *and* velocity) or
        ``"exact"`` (the next position exactly; the plan-reproduction demonstration).
    weight: ``beta`` of the smooth mode, the velocity error's weight in periods
        (``(beta tau)^2 |dq_next - v|^2`` beside ``|q_next - x|^2``); ``0`` is the exact
        position match (on the free-motion map). Default :data:`SMOOTH_WEIGHT`.
    start_weight: ``beta`` of the first period after a prefix without history (the start,
        :meth:`prefix` had no previous measurement). Default :data:`START_WEIGHT`.
    substeps: RK4 steps per period, as in the simulator (default 10).
    tol: Newton tolerance on the next sampled position [rad] (``|.|_inf``).
    max_iter: Newton iterations of the ``"exact"`` mode before the fallback (best iterate,
        warned and counted).
    smooth_max_iter: Gauss-Newton iterations of the ``"smooth"`` mode before the fallback
        (a chord step counts as one). A few suffice on the two-link arm; a strongly
        nonlinear one-period map needs more (the three-link arm's last link spinning at
        ~130 rad/s after scenario 3's push: up to 56 iterations of the chord on its
        tangent-linear Jacobian).
    fd_step: forward-difference step of the Jacobian [N m].
    smooth_jacobian: how the smooth mode differentiates its free-motion map: ``"auto"``
        (default) the simulator's tangent-linear map
        (:meth:`~acmpc_lib.arm.simulator.Simulator.one_period_sensitivity`) where the arm
        provides ``forward_dynamics_derivatives`` (the pinocchio arms) and has at least
        :data:`TANGENT_MIN_JOINTS` joints, else forward differences; ``"fd"`` forward
        differences always.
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

    arm: ArmModel
    contact: TableContact | None = None
    tau: float = 0.01
    mode: str = "smooth"
    weight: float = SMOOTH_WEIGHT
    start_weight: float = START_WEIGHT
    substeps: int = 10
    tol: float = 1e-10
    max_iter: int = 10
    smooth_max_iter: int = 60
    smooth_jacobian: str = "auto"
    fd_step: float = 0.1
    jump_tol: float = 1e-2
    fallbacks: int = 0
    discontinuities: int = 0
    last: SeamSolve | None = None
    outside_model: int = 0
    _sim: Simulator | None = field(default=None, repr=False)
    _free: Simulator | None = field(default=None, repr=False)
    _previous: tuple[int, np.ndarray] | None = field(default=None, repr=False)
    _starting: bool = field(default=True, repr=False)

    def __post_init__(self) -> None:
        if self.mode not in SEAM_MODES:
            raise ProblemDefinitionError(
                f"unknown seam mode {self.mode!r}.", term="seam",
                hint="use 'smooth' (default, smooth torques) or 'exact' (samples the plan "
                     "exactly, torques alternate).")
        if not (isinstance(self.weight, int | float) and np.isfinite(self.weight)
                and 0 <= self.weight <= WEIGHT_MAX):
            raise ProblemDefinitionError(
                f"seam weight {self.weight!r} must be a number in [0, {WEIGHT_MAX:g}].",
                term="seam.weight",
                hint=f"the default {SMOOTH_WEIGHT} damps the hold's period-2 mode in one "
                     "step; 0 matches the next position only.")
        if not (isinstance(self.start_weight, int | float) and np.isfinite(self.start_weight)
                and 0 <= self.start_weight <= WEIGHT_MAX):
            raise ProblemDefinitionError(
                f"seam start_weight {self.start_weight!r} must be a number in "
                f"[0, {WEIGHT_MAX:g}].", term="seam.start_weight",
                hint=f"the default {START_WEIGHT} absorbs the start-up error in two periods.")
        if self.smooth_jacobian not in ("auto", "fd"):
            raise ProblemDefinitionError(
                f"unknown seam smooth_jacobian {self.smooth_jacobian!r}.",
                term="seam.smooth_jacobian",
                hint="use 'auto' (the tangent-linear map where the arm has derivatives) or "
                     "'fd' (forward differences).")
        if not (np.isfinite(self.tau) and self.tau > 0):
            raise ProblemDefinitionError(f"tau = {self.tau!r} must be positive.", term="seam",
                                         hint="The thesis uses tau = 0.01 s.")
        if not (self.tol > 0 and int(self.max_iter) >= 1 and int(self.smooth_max_iter) >= 1
                and self.fd_step > 0 and self.jump_tol >= self.tol):
            raise ProblemDefinitionError(
                f"need tol > 0, max_iter >= 1, smooth_max_iter >= 1, fd_step > 0, jump_tol >= "
                f"tol; got {self.tol}, {self.max_iter}, {self.smooth_max_iter}, "
                f"{self.fd_step}, {self.jump_tol}.", term="seam",
                hint="defaults: 1e-10 rad, 10, 60, 0.1 N m, 1e-2 rad.")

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
        self._starting = True
        self.fallbacks = 0
        self.discontinuities = 0
        self.outside_model = 0
        self.last = None

    # ------------------------------------------------------------------ the one-step map
    def step(self, q: np.ndarray, dq: np.ndarray, u: np.ndarray, *,
             table: bool | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The simulator's noise-free one-step map: ``(q, dq)`` held ``u`` for ``tau``.

        ``q`` [rad], ``dq`` [rad/s], ``u`` [N m], all ``(n,)``; returns the next
        ``(q, dq)``. The time origin is irrelevant (no disturbance). ``table``: with the
        nominal table (default: the ``"exact"`` mode's map has it, the ``"smooth"`` mode's
        online map is free motion).
        """
        sim = self.setup()._sim
        assert sim is not None and self._free is not None
        if table is None:
            table = self.mode == "exact"
        if not table:
            sim = self._free
        elif sim._depth([float(v) for v in q]) > PENETRATION_MAX:
            self.outside_model += 1
            sim = self._free
        return sim.one_period(q, dq, u)

    def jacobian(self, q: np.ndarray, dq: np.ndarray, u: np.ndarray,
                 q_next: np.ndarray | None = None) -> np.ndarray:
        """Forward-difference ``d q_next / d u`` ``(n, n)`` [rad/(N m)] of :meth:`step`.

        ``q_next``: the already computed ``step(q, dq, u)[0]`` (saves one simulation).
        """
        u = np.asarray(u, float)
        base = self.step(q, dq, u)[0] if q_next is None else np.asarray(q_next, float)
        n = self.arm.n
        J = np.empty((n, n))
        for j in range(n):
            du = np.zeros(n)
            du[j] = self.fd_step
            J[:, j] = (self.step(q, dq, u + du)[0] - base) / self.fd_step
        return J

    # ------------------------------------------------------------------ the three rules
    def prefix(self, t: int, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """The KOMO prefix ``[x_{t-2}; x_{t-1}]`` ``(2, n)`` at control step ``t``.

        ``x_{t-1} = q``; ``x_{t-2}`` is the position measured at step ``t - 1`` if this seam
        saw it, else ``q - tau dq`` (step 0: the rest prefix when ``dq = 0``). Remembers ``q``.
        """
        q = np.asarray(q, float)
        dq = np.asarray(dq, float)
        n = self.arm.n
        if q.shape != (n,) or dq.shape != (n,) or not np.all(np.isfinite([*q, *dq])):
            raise ProblemDefinitionError(f"q and dq must be finite arrays of shape ({n},).",
                                         term="seam.prefix", time_step=int(t))
        prev = self._previous
        self._starting = not (prev is not None and prev[0] == int(t) - 1)
        if not self._starting:
            out = np.stack([prev[1], q])
        else:
            out = prefix_from_state(q, dq, self.tau)
        self._previous = (int(t), q.copy())
        return out

    def initial_guess(self, q: np.ndarray, dq: np.ndarray, x_next: np.ndarray) -> np.ndarray:
        """Constant-acceleration inverse dynamics ``M(q) a + F(q, dq)`` [N m] ``(n,)``."""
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
        n = self.arm.n
        if x_next.shape != (n,) or not np.all(np.isfinite(x_next)):
            raise ProblemDefinitionError(f"x_next {x_next!r} must be finite, shape ({n},).",
                                         term="seam.torque", hint="the controller's x_t.")
        u = self.initial_guess(q, dq, x_next) if u0 is None else np.asarray(u0, float)
        q_next = self.step(q, dq, u)[0]
        r = q_next - x_next
        res = float(np.max(np.abs(r)))
        evals, it = 1, 0
        while res > self.tol and it < self.max_iter:
            J = self.jacobian(q, dq, u, q_next)
            evals += n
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

    def reference_velocity(self, q: np.ndarray, x_next: np.ndarray,
                           x_after: np.ndarray | None = None) -> np.ndarray:
        """The velocity ``(n,)`` [rad/s] wanted when ``x_next`` is reached, one period on.

        The central difference ``(x_after - q) / (2 tau)`` of the positions on either side
        (``q`` measured now, ``x_after`` the position one period after ``x_next``): the
        slope at ``x_next`` of the parabola through the three, second-order accurate for a
        smooth motion. Without ``x_after`` the mean velocity ``(x_next - q) / tau``.
        """
        q, x_next = np.asarray(q, float), np.asarray(x_next, float)
        if x_after is None:
            return (x_next - q) / self.tau
        return (np.asarray(x_after, float) - q) / (2.0 * self.tau)

    def initial_guess_smooth(self, q: np.ndarray, dq: np.ndarray, x_next: np.ndarray,
                             v_next: np.ndarray, beta: float) -> np.ndarray:
        """Inverse dynamics ``M(q) a + F(q, dq)`` [N m] of the double integrator's answer.

        For ``q_next = q + tau dq + tau^2 a / 2`` and ``dq_next = dq + tau a`` the least
        squares of :meth:`solve_smooth` is solved by
        ``a = ((x_next - q - tau dq) / 2 + beta^2 tau (v_next - dq)) / (tau^2 (1/4 + beta^2))``.
        """
        q, dq, x_next, v_next = (np.asarray(v, float) for v in (q, dq, x_next, v_next))
        b2, tau = float(beta)**2, self.tau
        acc = ((x_next - q - tau * dq) / 2.0 + b2 * tau * (v_next - dq)) / (
            tau**2 * (0.25 + b2))
        return np.asarray(self.arm.inverse_dynamics(q, dq, acc), float)

    def solve_smooth(self, q: np.ndarray, dq: np.ndarray, x_next: np.ndarray,
                     v_next: np.ndarray, u0: np.ndarray | None = None,
                     beta: float | None = None, table: bool = False) -> SeamSolve:
        """Gauss-Newton for ``min_u |q1(u) - x_next|^2 + (beta tau)^2 |dq1(u) - v_next|^2``.

        ``beta``: default :attr:`weight`. ``table``: on the map with the nominal table
        (:meth:`trajectory`'s offline reference; the table is known there).
        ``(q1, dq1) = step(q, dq, u)`` on the free-motion map, smooth and all but linear in
        ``u`` (the torque enters through ``M(q)^{-1}``; ``q`` moves a few mrad in a period), so
        a forward-difference Jacobian ``(2n, n)`` (``n`` simulations; central differences,
        ``2n``, on the map with the table, whose kinks a one-sided difference would straddle;
        the simulator's tangent-linear map instead, one pass, on an arm of
        :data:`TANGENT_MIN_JOINTS` or more joints with derivatives: :attr:`smooth_jacobian`),
        kept while full steps descend (the chord method; it stops only after a step with a
        fresh Jacobian, since with a residual left the chord's fixed point is not the
        minimiser), and a few Gauss-Newton steps from :meth:`initial_guess_smooth` reach the
        minimiser (forward instead of central differences in free motion: 8.6 instead of
        13.5 simulations per torque in scenarios 1 and 3, and the closed-loop costs move in
        the seventh digit). Converged when the Gauss-Newton step moves the next position by
        at most ``max(tol, SMOOTH_TOL)`` [rad]. A step that no halving makes decrease the
        objective stops at the best iterate: in free motion that is the minimiser to the
        accuracy of the Jacobian (converged); with the table (whose map has kinks at
        contact) it, or running out of iterations, is ``at_discontinuity`` (counted, not
        warned, as in the exact mode). Running out of iterations in free motion is a
        fallback (warned). The returned
        ``residual`` is the position part ``|q1 - x_next|_inf`` [rad] (the seam's
        trade-off, not a failure).
        """
        q, dq, x_next, v_next = (np.asarray(v, float) for v in (q, dq, x_next, v_next))
        n = self.arm.n
        for name, v in (("x_next", x_next), ("v_next", v_next)):
            if v.shape != (n,) or not np.all(np.isfinite(v)):
                raise ProblemDefinitionError(f"{name} {v!r} must be finite, shape ({n},).",
                                             term="seam.torque",
                                             hint="the controller's x_t and its velocity.")
        beta = self.weight if beta is None else float(beta)
        w = beta * self.tau
        u = (self.initial_guess_smooth(q, dq, x_next, v_next, beta) if u0 is None
             else np.asarray(u0, float))
        q1, dq1 = self.step(q, dq, u, table=table)

        def residual(qn: np.ndarray, dqn: np.ndarray) -> np.ndarray:
            return np.concatenate([qn - x_next, w * (dqn - v_next)])

        r = residual(q1, dq1)
        f = float(r @ r)
        evals, it, moved, stalled = 1, 0, np.inf, False
        J: np.ndarray | None = None
        while it < self.smooth_max_iter and moved > max(self.tol, SMOOTH_TOL):
            fresh = J is None
            sens = (self._free.one_period_sensitivity(q, dq, u)
                    if J is None and not table and self.smooth_jacobian == "auto"
                    and self.arm.n >= TANGENT_MIN_JOINTS else None)
            if sens is not None:  # the tangent-linear map: the exact derivative, one pass
                J = np.vstack([sens[0], w * sens[1]])
                evals += 1
            elif J is None:  # the chord method: one Jacobian while full steps keep descending
                J = np.empty((2 * n, n))
                for j in range(n):
                    du = np.zeros(n)
                    du[j] = self.fd_step
                    qp, dqp = self.step(q, dq, u + du, table=table)
                    if table:  # central differences across the contact's kinks
                        qm, dqm = self.step(q, dq, u - du, table=table)
                        J[:, j] = (residual(qp, dqp) - residual(qm, dqm)) / (2.0 * self.fd_step)
                    else:  # free motion: the map is all but linear in u, forward differences
                        J[:, j] = (residual(qp, dqp) - r) / self.fd_step
                evals += 2 * n if table else n
            it += 1
            step = np.linalg.lstsq(J, -r, rcond=None)[0]
            if float(np.max(np.abs(J[:n] @ step))) <= max(self.tol, SMOOTH_TOL):
                if not fresh:  # a chord's fixed point: confirm it with the Jacobian there
                    J = None
                    continue
                moved = 0.0  # at the minimiser: the step is below what the map resolves
                break
            for _ in range(9 if fresh else 1):  # halve until it descends (a kink at contact)
                q_try, dq_try = self.step(q, dq, u + step, table=table)
                evals += 1
                r_try = residual(q_try, dq_try)
                if np.all(np.isfinite(r_try)) and float(r_try @ r_try) < f:
                    break
                step = 0.5 * step
            else:
                if fresh:
                    stalled = True
                    break
                J = None  # an old Jacobian's step failed: take a fresh one
                continue
            moved = float(np.max(np.abs(J[:n] @ step)))
            u, q1, dq1, r, f = u + step, q_try, dq_try, r_try, float(r_try @ r_try)
            if moved <= max(self.tol, SMOOTH_TOL) and not fresh:
                moved, J = np.inf, None  # the chord (an old Jacobian) stops only where a fresh
                # one agrees: with a residual left, its fixed point is not the minimiser
        # a Gauss-Newton direction that no halving makes descend: the minimiser to the
        # accuracy of the forward-difference Jacobian (the map is smooth in free motion)
        converged = moved <= max(self.tol, SMOOTH_TOL) or (stalled and not table)
        return SeamSolve(u=u, residual=float(np.max(np.abs(q1 - x_next))), iterations=it,
                         map_evaluations=evals, converged=converged,
                         at_discontinuity=not converged and table)

    def torque(self, q: np.ndarray, dq: np.ndarray, x_next: np.ndarray,
               u0: np.ndarray | None = None, v_next: np.ndarray | None = None, *,
               table: bool | None = None) -> np.ndarray:
        """Torque ``(n,)`` [N m] whose zero-order hold from ``(q, dq)`` reaches ``x_next``.

        ``"exact"``: the next sampled position is ``x_next`` (Newton, :meth:`solve`).
        ``"smooth"``: least squares on the next position and the next velocity ``v_next``
        ``(n,)`` [rad/s] (:meth:`solve_smooth`; default :meth:`reference_velocity` without a
        position after next, i.e. the mean velocity ``(x_next - q) / tau``). ``table``: the
        smooth mode on the map with the nominal table (default: free motion).

        Falls back to the best iterate when the tolerance is not met: below
        ``jump_tol`` counted in :attr:`discontinuities`; above it counted in
        :attr:`fallbacks` and warned with :class:`SeamFallbackWarning`.
        """
        if self.mode == "smooth":
            v = self.reference_velocity(q, x_next) if v_next is None else v_next
            beta = self.start_weight if self._starting else self.weight
            sol = self.solve_smooth(q, dq, x_next, v, u0, beta,
                                    table=bool(table) and self.contact is not None)
            self._starting = False
        else:
            sol = self.solve(q, dq, x_next, u0)
        self.last = sol
        if sol.at_discontinuity:
            self.discontinuities += 1
        elif not sol.converged:
            self.fallbacks += 1
            if self.mode == "smooth":
                msg = (f"seam: Gauss-Newton did not settle in {sol.iterations} iterations "
                       f"(|x_next error| = {sol.residual:.2e} rad); the best torque is used "
                       "(raise smooth_max_iter).")
            else:
                msg = (f"seam: Newton stopped at |x_next error| = {sol.residual:.2e} rad > "
                       f"jump_tol {self.jump_tol:.0e} after {sol.iterations} iterations; the "
                       "best torque is used (raise max_iter or jump_tol).")
            warnings.warn(SeamFallbackWarning(msg), stacklevel=2)
        return sol.u

    def trajectory(self, q0: np.ndarray, dq0: np.ndarray, x: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Open-loop torques with which the noise-free simulator follows ``x``.

        From ``(q0, dq0)`` at 0 s, ``x`` ``(T, n)`` are the positions wanted at ``tau .. T
        tau``. ``"exact"``: sampled exactly. ``"smooth"``: each period's least squares aims at
        ``x_s`` and the central difference ``(x_{s+1} - x_{s-1}) / (2 tau)`` of ``x`` (with
        ``x_{-1} = q0`` and ``x_T = x_{T-1}``, the arm at rest at the end): a reference the
        zero-order hold can execute, close to ``x`` (chapter 4 measures how close), on the map
        with the nominal table (offline, the table is known; the online torques ignore it).
        Returns
        ``u`` ``(T, n)`` [N m], and the positions ``(T+1, n)`` [rad] and velocities
        ``(T+1, n)`` [rad/s] the map reaches at the instants ``0 .. T tau``.
        """
        x = np.asarray(x, float)
        if x.ndim != 2 or x.shape[1] != self.arm.n:
            raise ProblemDefinitionError(f"x has shape {x.shape}, expected (T, {self.arm.n}).",
                                         term="seam.trajectory")
        q, dq = np.asarray(q0, float), np.asarray(dq0, float)
        u = np.empty_like(x)
        qs, dqs = [q], [dq]
        ext = np.vstack([q[None], x, x[-1:]])  # row s + 1 is x_s
        self._starting = True
        for s, target in enumerate(x):
            v = self.reference_velocity(ext[s], target, ext[s + 2])
            u[s] = self.torque(q, dq, target, v_next=v, table=True)
            q, dq = self.step(q, dq, u[s], table=self.contact is not None)
            qs.append(q)
            dqs.append(dq)
        return u, np.array(qs), np.array(dqs)
