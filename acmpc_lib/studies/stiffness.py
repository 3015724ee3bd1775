"""Stiffness along the plan and the linearised closed loop (thesis abstract, 4.4).

Every controller of this suite is, locally around the plan, a linear feedback law. This module
extracts it and turns it into things a mechanical engineer can read:

1. **Position feedback gain** ``K_t = d x_t / d z_t`` of one MPC step, where
   ``z_t = vec(x_{t-k:t-1})`` is the measured prefix (separator) and ``x_t`` the position the
   step commands; shape ``(n, k n)``. :func:`feedback_gain` takes central differences of *any*
   step map, :func:`policy_gain` is the analytic gain ``-E_t^{-1} C_t^T`` of the H = 1
   cost-to-go policy (4.3)-(4.4).
2. **Joint impedance**: a torque rule turns ``x_t`` into a torque ``u``; with the measured
   state mapped to the prefix this gives ``K_q = -du/dq`` [N m / rad] and
   ``D_q = -du/d(dq)`` [N m s / rad]. The ACMPC controller of the closed loop realises
   ``x_t`` through the seam (:class:`acmpc_lib.arm.seam.ZeroOrderHoldSeam`,
   :func:`impedance_from_seam`, used by :func:`mpc_stiffness_along_plan`); a rule on a window
   of positions (e.g. the thesis's 3.1.1) goes through :func:`impedance_from_gain`, any torque
   law (e.g. the PID) through :func:`impedance_from_torque_map`.

   *The seam's law and its impedance.* The seam's controller state is the previous measured
   position ``p = x_{t-2}`` (measured at step ``t - 1``) and the measurement ``(q, dq)`` with
   ``q = x_{t-1}``; it commands ``x_t = S(p, q)`` (the MPC step) and applies the torque
   ``u = U(q, dq, x_t, v_t)``. With the default ``"smooth"`` seam ``U`` is the least-squares
   torque on the next position and velocity, ``v_t = (x_{t+1} - q) / (2 tau)`` with
   ``x_{t+1} = S'(p, q)`` the MPC's prediction (seam docstring); with the ``"exact"`` seam
   ``U`` samples ``x_t`` exactly and ignores ``v_t``. The linearisation has three blocks::

       du = G_p dp + G_q dq_pos + G_v d(dq),
       G_p = U_x K_1 + U_v K'_1 / (2 tau),
       G_q = U_q + U_x K_2 + U_v (K'_2 - I) / (2 tau),   G_v = U_dq,

   with ``K = [K_1, K_2] = dx_t/d(x_{t-2}, x_{t-1})``, ``K' = dx_{t+1}/d(x_{t-2}, x_{t-1})``
   (the prediction's gain, from the same QP solves) and the seam's partials
   (:func:`seam_torque_jacobians`). ``-G_q`` is the stiffness at a *held* previous position.
   A joint impedance ``u ~ u0 - K_q dq_pos - D_q d(dq)`` needs ``p`` in terms of the state:
   along a motion the previous sample is ``p = q(t tau - tau) = q - tau dq + O(tau^2)``, so
   (to first order in ``tau``)::

       K_q = -(G_q + G_p) = -(du/dx_{t-1} + du/dx_{t-2}),
       D_q = tau G_p - G_v = tau du/dx_{t-2} - du/d(dq)|_{x_{t-2}, x_{t-1}},

   the damping being the velocity through the previous position plus the velocity the seam
   uses directly (the measured ``dq`` is the initial velocity of the one-step map). It is
   what :func:`impedance_from_torque_map` gives for
   ``u(q, dq) = U(q, dq, S(q - tau dq, q), v(q, S'(q - tau dq, q)))`` (tested for both
   seams). In free motion (double integrator with inertia ``M``, ``b = beta^2``,
   ``D = b + 1/4``)::

       K_q ~ M / (2 tau^2 D) [(I - K_1 - K_2) + b (I - K'_1 - K'_2)],
       D_q ~ M / (2 tau D) [(I + K_1) + b (2 I + K'_1)];

   ``b = 0`` is the exact seam, ``K_q ~ 2 M/tau^2 (I - K_1 - K_2)``,
   ``D_q ~ 2 M/tau (I + K_1)``: twice what the thesis's torque rule (3.1.1) gives for the same
   position gain, because the hold *reaches* ``x_t`` after one period (mean acceleration
   over the period) where the thesis's rule applies the acceleration at its start. At the
   default ``beta = 0.8`` and ``K' ~ K`` the smooth seam's stiffness is
   ``(1 + b) / (4 D) = 0.46`` times the exact seam's: it gives up part of the position
   error for the velocity error.
3. **Cartesian stiffness** of the end-effector, ``K_x = J^{-T} K_q J^{-1}`` [N / m], and its
   ellipse (:func:`cartesian_stiffness`, :class:`StiffnessEllipse`).
4. **Error dynamics**: with every commanded ``x_t`` reached exactly (the model the controller
   plans with), the separator error obeys ``e_{t+1} = A_t e_t`` with the companion matrix
   ``A_t = [[0, I, ..], .., [K_t]]`` (:func:`closed_loop_matrices`); the products
   ``Phi(t, s) = A_{t-1} ... A_s`` (:func:`transition_products`) and their largest singular
   values (:func:`error_gains`) tell how much an error at ``s`` can grow until ``t``.
5. **Curvature of the true tail cost**: :func:`tail_problem` is the remaining problem from a
   separator, :func:`tail_curvature` re-solves it from separators perturbed along a direction
   and takes the second difference of its optimal cost: the brute-force twin of
   ``d^T V_t d`` (where ``V_t`` is indefinite, this shows the negative curvature is real).

Units: positions in rad, torques in N m, time step ``tau`` in s, Cartesian positions in m.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from acmpc_lib.errors import NotPositiveDefiniteError, ProblemDefinitionError
from acmpc_lib.komo.finite_differences import numerical_derivative
from acmpc_lib.komo.problem import KOMOProblem
from acmpc_lib.mpc.cost_to_go import CostToGo
from acmpc_lib.solvers import solve
from acmpc_lib.solvers.plan import Plan

StepMap = Callable[[np.ndarray], np.ndarray]
"""``prefix (k, n) -> x_t (n,)``: one controller step at a fixed time step ``t``."""

TorqueMap = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""``(q (n,), dq (n,)) -> u (n,)`` [N m]: a torque feedback law at a fixed time step."""


# --------------------------------------------------------------------------- gains
@dataclass(frozen=True)
class FeedbackGain:
    """The local linear feedback law of one controller step around a prefix.

    Attributes
    ----------
    t: time step of the controller step.
    K: ``(n, k n)`` central-difference gain ``d x_t / d vec(prefix)`` [rad / rad].
    x: ``(n,)`` the commanded ``x_t`` at the nominal prefix [rad].
    kink: ``max |K_forward - K_backward|``: the one-sided differences disagree by much more
        than ``eps`` when the step is not differentiable here (an inequality switches
        between active and inactive within ``eps``); the central gain then averages the
        two sides.
    eps: the perturbation used [rad].
    K_forward, K_backward: ``(n, k n)`` the one-sided difference quotients (equal to ``K``
        where the step is smooth; at a kink they are the two affine pieces' gains).
    """

    t: int
    K: np.ndarray
    x: np.ndarray
    kink: float
    eps: float
    K_forward: np.ndarray | None = None
    K_backward: np.ndarray | None = None


def _check_prefix(prefix: np.ndarray, t: int | None = None) -> np.ndarray:
    prefix = np.asarray(prefix, dtype=float)
    if prefix.ndim != 2:
        raise ProblemDefinitionError(
            f"the prefix must have shape (k, n), got {prefix.shape}.", term="prefix",
            time_step=t, hint="pass the separator x_{t-k:t-1}, one row per step.")
    if not np.all(np.isfinite(prefix)):
        raise ProblemDefinitionError("the prefix contains NaN or inf.", term="prefix",
                                     time_step=t)
    return prefix


def feedback_gain(step: StepMap, prefix: np.ndarray, *, t: int = -1,
                  eps: float = 1e-4) -> FeedbackGain:
    """Central-difference gain ``d x_t / d vec(prefix)`` of a controller step.

    Parameters
    ----------
    step: the step map ``prefix (k, n) -> x_t (n,)`` [rad]; it must be a pure function
        (no warm start or linearisation point that depends on the previous call).
    prefix: ``(k, n)`` nominal prefix ``x_{t-k:t-1}``, e.g. the plan's [rad].
    t: the time step (only for messages and the result).
    eps: perturbation [rad]. A QP solved to tolerance ``delta`` gives gain errors of order
        ``delta / eps``; ``1e-4`` suits interior-point tolerances of ``1e-8``.

    Returns
    -------
    :class:`FeedbackGain` with ``K`` of shape ``(n, k n)``, columns ordered like
    ``prefix.ravel()`` (row-major: all of ``x_{t-k}``, then ``x_{t-k+1}``, ...).
    """
    prefix = _check_prefix(prefix, t)
    if not eps > 0:
        raise ProblemDefinitionError(f"eps must be positive, got {eps}.", term="feedback_gain")
    shape = prefix.shape
    z0 = prefix.ravel()
    x0 = np.asarray(step(prefix), dtype=float).ravel()
    if not np.all(np.isfinite(x0)):
        raise ProblemDefinitionError("the step map returned NaN or inf at the nominal prefix.",
                                     term="feedback_gain", time_step=t,
                                     hint="check the controller's status for this step.")
    fwd = np.empty((x0.size, z0.size))
    bwd = np.empty_like(fwd)
    for c in range(z0.size):
        dz = np.zeros_like(z0)
        dz[c] = eps
        xp = np.asarray(step((z0 + dz).reshape(shape)), dtype=float).ravel()
        xm = np.asarray(step((z0 - dz).reshape(shape)), dtype=float).ravel()
        fwd[:, c] = (xp - x0) / eps
        bwd[:, c] = (x0 - xm) / eps
    K = 0.5 * (fwd + bwd)
    return FeedbackGain(t=t, K=K, x=x0, kink=float(np.max(np.abs(fwd - bwd), initial=0.0)),
                        eps=eps, K_forward=fwd, K_backward=bwd)


def policy_gain(ctg: CostToGo, t: int) -> np.ndarray:
    """Analytic gain of the cost-to-go policy ``x_t = -E_t^{-1}(C_t^T z + e_t)``.

    This is the H = 1 controller without constraints and tube term (the recursion's own
    minimiser). Returns ``-E_t^{-1} C_t^T``, shape ``(n, k n)``.
    """
    if not 0 <= t < ctg.T:
        raise ProblemDefinitionError(f"time step outside [0, {ctg.T - 1}].", time_step=t,
                                     term="policy_gain")
    E = 0.5 * (ctg.E[t] + ctg.E[t].T)
    if np.linalg.eigvalsh(E)[0] <= 0:
        raise NotPositiveDefiniteError(
            "E_t is not positive definite, so the policy has no gain.", term="E_t",
            time_step=t, hint="use the penalised (augmented) cost-to-go or a positive "
            "smoothness weight.")
    return -np.linalg.solve(E, ctg.C[t].T)


def cost_to_go_eigenvalues(ctg: CostToGo) -> np.ndarray:
    """Eigenvalues of the symmetric ``V_t`` for ``t = 0 .. T``, ascending; ``(T+1, k n)``."""
    V = 0.5 * (ctg.V + np.swapaxes(ctg.V, 1, 2))
    return np.linalg.eigvalsh(V)


# --------------------------------------------------------------------------- tail cost
def tail_problem(problem: KOMOProblem, t: int, separator: np.ndarray) -> KOMOProblem:
    """The remaining problem of steps ``t .. T-1`` from the separator ``z = x_{t-k:t-1}``.

    Every term restricted to its times ``>= t`` and shifted by ``-t``; the separator
    ``(k, n)`` or ``(k n,)`` [rad] becomes the prefix. Its optimal cost, as a function of
    the separator, is the true (nonlinear) cost-to-go that ``J_t`` models.
    """
    if not 0 <= int(t) < problem.T:
        raise ProblemDefinitionError(f"t = {t} is outside [0, T-1] = [0, {problem.T - 1}].",
                                     term="t", time_step=t)
    t = int(t)
    z = np.asarray(separator, dtype=float)
    if z.size != problem.k * problem.n or not np.all(np.isfinite(z)):
        raise ProblemDefinitionError(
            f"the separator must be {problem.k * problem.n} finite numbers, got shape "
            f"{z.shape}.", term="separator", time_step=t, hint="pass x_{t-k:t-1}.")
    terms = []
    for term in problem.terms:
        times = np.asarray(term.times)
        keep = times >= t
        if not keep.any():
            continue
        target = term.target
        if target is not None and np.asarray(target).ndim == 2:
            target = np.asarray(target)[keep]
        terms.append(replace(term, times=times[keep] - t, target=target))
    return KOMOProblem(problem.T - t, z.reshape(problem.k, problem.n), terms,
                       name=f"{problem.name}_tail{t}")


@dataclass(frozen=True)
class TailCurvature:
    """Second difference of the true tail cost along a separator direction.

    Attributes
    ----------
    t: time step; ``direction``: unit ``(k n,)`` direction ``d`` of the separator.
    eps: perturbation [rad]; ``costs``: ``(3,)`` optimal tail costs at ``z* - eps d``,
        ``z*``, ``z* + eps d``; ``kkt``: largest KKT residual of the three solves.
    curvature: ``(P(z*+eps d) + P(z*-eps d) - 2 P(z*)) / (2 eps^2)``, comparable with
        ``d^T V_t d`` (``V_t`` is half the Hessian of ``J_t``).
    """

    t: int
    direction: np.ndarray
    eps: float
    costs: np.ndarray
    kkt: float
    curvature: float


def tail_curvature(problem: KOMOProblem, plan: Plan, t: int, direction: np.ndarray, *,
                   eps: float = 1e-2, method: str = "sqp", tol: float = 1e-11) -> TailCurvature:
    """Re-solve the tail problem from the plan's separator moved by ``-eps d, 0, +eps d``.

    Each solve starts from the plan's tail ``x*_{t:T-1}`` (so it stays in the plan's local
    optimum) and must reach KKT residual ``tol``. The second difference is exact for a
    quadratic tail cost; its error is ``O(eps^2)`` otherwise.
    """
    d = np.asarray(direction, dtype=float).ravel()
    norm = float(np.linalg.norm(d))
    if d.size != problem.k * problem.n or not np.isfinite(norm) or norm == 0.0:
        raise ProblemDefinitionError("the direction must be a non-zero finite separator "
                                     f"vector of size {problem.k * problem.n}.",
                                     term="direction", time_step=t)
    if not (np.isfinite(eps) and eps > 0):
        raise ProblemDefinitionError(f"eps = {eps}; it must be positive.", term="eps")
    d = d / norm
    z0 = problem.extended(plan.x)[t:t + problem.k].ravel()
    costs, kkt = [], 0.0
    for s in (-1.0, 0.0, 1.0):
        sol = solve(tail_problem(problem, t, z0 + s * eps * d), method=method,
                    x0=plan.x[t:], tol=tol)
        costs.append(sol.cost)
        kkt = max(kkt, sol.kkt.max)
    c = np.array(costs)
    return TailCurvature(int(t), d, float(eps), c, kkt,
                         float((c[0] + c[2] - 2.0 * c[1]) / (2.0 * eps ** 2)))


# --------------------------------------------------------------------------- impedance
@dataclass(frozen=True)
class JointImpedance:
    """The linearised torque law ``u ~ u0 - K_q (q - q0) - D_q (dq - dq0)``.

    Attributes
    ----------
    stiffness: ``(n, n)`` ``K_q = -du/dq`` [N m / rad].
    damping: ``(n, n)`` ``D_q = -du/d(dq)`` [N m s / rad].
    torque: ``(n,)`` ``u0`` at the nominal state [N m].
    q, dq: the nominal state [rad], [rad/s].
    """

    stiffness: np.ndarray
    damping: np.ndarray
    torque: np.ndarray
    q: np.ndarray
    dq: np.ndarray

    def effective(self, bias_jacobian_q: np.ndarray,
                  bias_jacobian_dq: np.ndarray) -> JointImpedance:
        """Add the plant's own ``dF/dq``, ``dF/d(dq)`` (gravity, Coriolis) of ``M q'' + F = u``.

        The closed loop then reads ``M dq'' + D_eff d(dq) + K_eff dq = tau_ext`` with
        ``K_eff = K_q + dF/dq`` and ``D_eff = D_q + dF/d(dq)``.
        """
        return JointImpedance(self.stiffness + np.asarray(bias_jacobian_q, float),
                              self.damping + np.asarray(bias_jacobian_dq, float),
                              self.torque, self.q, self.dq)


def _check_state(q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    q = np.asarray(q, dtype=float).ravel()
    dq = np.asarray(dq, dtype=float).ravel()
    if q.shape != dq.shape or not (np.all(np.isfinite(q)) and np.all(np.isfinite(dq))):
        raise ProblemDefinitionError(
            f"q and dq must be finite vectors of the same size, got {q.shape} and {dq.shape}.",
            term="state")
    return q, dq


def impedance_from_torque_map(torque: TorqueMap, q: np.ndarray, dq: np.ndarray, *,
                              eps: float = 1e-5) -> JointImpedance:
    """Joint stiffness and damping of any torque law by central differences.

    ``torque(q, dq) -> u`` must be a pure function at a fixed time step (reset integrators
    and warm starts inside it if the controller has any).
    """
    q, dq = _check_state(q, dq)
    n = q.size
    u0 = np.asarray(torque(q, dq), dtype=float).ravel()
    s = np.concatenate([q, dq])
    du = numerical_derivative(lambda y: np.asarray(torque(y[:n], y[n:]), float), s, eps=eps)
    return JointImpedance(-du[:, :n], -du[:, n:], u0, q, dq)


def impedance_from_gain(K: np.ndarray, torque_from_window: Callable[[np.ndarray], np.ndarray],
                        prefix_from_state: Callable[[np.ndarray, np.ndarray], np.ndarray],
                        q: np.ndarray, dq: np.ndarray, step_x: np.ndarray, *,
                        eps: float = 1e-6) -> JointImpedance:
    """Joint impedance of a position controller with gain ``K`` through the torque rule.

    The controller measures ``(q, dq)``, forms the prefix ``z = P(q, dq)``, commands
    ``x_t = x0 + K (z - z0)`` and applies ``u = tau(z, x_t)`` (the transcription's torque
    rule, ``tau((k+1, n) window) -> (n,)``). By the chain rule

        du/d(q, dq) = d tau/d z . dP + d tau/d x_t . K . dP,

    with the smooth ``tau`` and ``P`` differentiated numerically.

    Parameters
    ----------
    K: ``(n, k n)`` position gain, e.g. from :func:`feedback_gain`.
    torque_from_window: ``window x_{t-k:t} (k+1, n) -> u (n,)`` [N m].
    prefix_from_state: ``(q, dq) -> prefix (k, n)``.
    q, dq: nominal state [rad], [rad/s]; step_x: ``(n,)`` commanded ``x_t`` there [rad].
    """
    q, dq = _check_state(q, dq)
    n = q.size
    K = np.asarray(K, dtype=float)
    z0 = np.asarray(prefix_from_state(q, dq), dtype=float)
    k = z0.shape[0]
    if K.shape != (n, k * n):
        raise ProblemDefinitionError(f"K has shape {K.shape}, expected (n, k n) = "
                                     f"({n}, {k * n}).", term="K")
    x0 = np.asarray(step_x, dtype=float).ravel()
    w0 = np.vstack([z0, x0[None]]).ravel()
    dtau = numerical_derivative(
        lambda w: np.asarray(torque_from_window(w.reshape(k + 1, n)), float), w0, eps=eps)
    s0 = np.concatenate([q, dq])
    dP = numerical_derivative(
        lambda s: np.asarray(prefix_from_state(s[:n], s[n:]), float).ravel(), s0, eps=eps)
    dwin = np.vstack([dP, K @ dP])  # ((k+1) n, 2n)
    du = dtau @ dwin
    u0 = np.asarray(torque_from_window(w0.reshape(k + 1, n)), float).ravel()
    return JointImpedance(-du[:, :n], -du[:, n:], u0, q, dq)


@dataclass(frozen=True)
class SeamLaw:
    """The linearisation of the seam's torque law (module docstring, item 2).

    ``u ~ u0 + previous (x_{t-2} - p0) + current (q - q0) + velocity (dq - dq0)``, each
    ``(n, n)``: ``G_p = du/dx_{t-2}`` [N m/rad], ``G_q = du/dx_{t-1}`` [N m/rad] at a held
    previous position, ``G_v = du/d(dq)`` [N m s/rad] at held positions; all three through
    the MPC's answer (and, for the smooth seam, its prediction of ``x_{t+1}``).
    ``reference``: the smooth seam's ``U_v = du/dv_t`` [N m s/rad] at fixed ``(q, dq, x_t)``
    (zero for the exact seam), the part the velocity target contributes to the blocks.
    """

    previous: np.ndarray
    current: np.ndarray
    velocity: np.ndarray
    reference: np.ndarray | None = None


def seam_torque_jacobians(seam, q: np.ndarray, dq: np.ndarray, x_next: np.ndarray,
                          v_next: np.ndarray | None = None, *, beta: float | None = None,
                          eps_q: float = 1e-6, eps_dq: float = 1e-4, eps_u: float = 1e-3
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                     np.ndarray]:
    """``u0, U_q, U_dq, U_x, U_v`` of the seam's torque ``U(q, dq, x_next, v_next)``.

    ``u0`` is the seam's torque at the nominal arguments, the partials ``(n, n)``:

    * ``"exact"``: ``u0`` solves ``q1 = x_next`` on ``(q1, dq1) = seam.step(q, dq, u)``;
      by the implicit function theorem on the one-step map ``U_x = (dq1/du)^{-1}``,
      ``U_q = -U_x dq1/dq``, ``U_dq = -U_x dq1/d(dq)``, with central differences of
      ``seam.step`` (steps ``eps_q`` [rad], ``eps_dq`` [rad/s], ``eps_u`` [N m]); where the
      map is smooth (free motion, or a contact that does not start inside the period) this
      is exact to the difference error, without the Newton tolerance of re-solved torques.
      ``U_v = 0`` (``v_next`` unused).
    * ``"smooth"``: ``u0`` minimises ``|q1 - x_next|^2 + (beta tau)^2 |dq1 - v_next|^2`` on
      the free-motion map (:meth:`~acmpc_lib.arm.seam.ZeroOrderHoldSeam.solve_smooth`, from
      its own start, as the controller calls it), ``beta`` default ``seam.weight`` (the
      weight of every period after the first, which is what a step ``t >= 1`` of the closed
      loop uses). The four partials are central differences of re-solved torques (steps
      ``eps_q`` for ``q`` and ``x_next`` [rad], ``eps_dq`` for ``dq`` and ``v_next``
      [rad/s]). Not the implicit function theorem: its Gauss-Newton form
      ``-(A^T A)^{-1} A^T dr/dtheta`` drops the map's curvature weighted by the residual
      (the smooth seam leaves the sample by mrad), 0.2 % of the stiffness; the re-solves
      agree with differences of the whole composed law to 1e-6 (tested). ``v_next``
      default: the seam's own default, the mean velocity ``(x_next - q) / tau`` (``U_q``,
      ``U_x`` are partials at *fixed* ``v_next``; the caller adds the chain through ``v``,
      as :func:`impedance_from_seam` does).

    For a double integrator with inertia ``M`` the smooth seam gives ``U_x = M / (2 tau^2
    D)``, ``U_q = -U_x``, ``U_v = b M / (tau D)``, ``U_dq = -(1/2 + b) M / (tau D)`` with
    ``b = beta^2``, ``D = b + 1/4`` (0.56 M/tau^2, 0.72 M/tau and -1.28 M/tau at
    ``beta = 0.8``); ``b = 0`` is the exact seam's ``2 M/tau^2``, ``-2 M/tau``.
    """
    q, dq, x_next = (np.asarray(v, float).ravel() for v in (q, dq, x_next))
    n = q.size
    smooth = getattr(seam, "mode", "exact") == "smooth"
    if smooth:
        v = (np.asarray(seam.reference_velocity(q, x_next), float) if v_next is None
             else np.asarray(v_next, float).ravel())
        beta = float(seam.weight if beta is None else beta)
        u0 = np.asarray(seam.solve_smooth(q, dq, x_next, v, beta=beta).u, float)
    else:
        u0 = np.asarray(seam.torque(q, dq, x_next), float)

    def diff(which: int, eps: float) -> tuple[np.ndarray, np.ndarray]:
        dpos, dvel = np.empty((n, n)), np.empty((n, n))
        for j in range(n):
            args_p = [q.copy(), dq.copy(), u0.copy()]
            args_m = [q.copy(), dq.copy(), u0.copy()]
            args_p[which][j] += eps
            args_m[which][j] -= eps
            (qp, dqp), (qm, dqm) = seam.step(*args_p), seam.step(*args_m)
            dpos[:, j] = (qp - qm) / (2.0 * eps)
            dvel[:, j] = (dqp - dqm) / (2.0 * eps)
        return dpos, dvel

    if not smooth:
        (Pq, _), (Pdq, _), (Pu, _) = diff(0, eps_q), diff(1, eps_dq), diff(2, eps_u)
        U_x = np.linalg.inv(Pu)
        return u0, -U_x @ Pq, -U_x @ Pdq, U_x, np.zeros((n, n))
    base = (q, dq, x_next, v)
    out = []
    for which, eps in enumerate((eps_q, eps_dq, eps_q, eps_dq)):  # q, dq, x_next, v_next
        J = np.empty((n, n))
        for j in range(n):
            args_p = [a.copy() for a in base]
            args_m = [a.copy() for a in base]
            args_p[which][j] += eps
            args_m[which][j] -= eps
            J[:, j] = (seam.solve_smooth(*args_p, beta=beta).u
                       - seam.solve_smooth(*args_m, beta=beta).u) / (2.0 * eps)
        out.append(J)
    U_q, U_dq, U_x, U_v = out
    return u0, U_q, U_dq, U_x, U_v


def impedance_from_seam(K: np.ndarray, seam, prefix: np.ndarray, dq: np.ndarray,
                        step_x: np.ndarray, tau: float, *, K_after: np.ndarray | None = None,
                        x_after: np.ndarray | None = None, beta: float | None = None
                        ) -> tuple[JointImpedance, SeamLaw]:
    """Joint impedance of a position controller with gain ``K`` realised through the seam.

    ``prefix``: ``(k, n)`` the seam's prefix ``x_{t-k:t-1}`` (measured positions, the last
    one is ``q``); ``dq``: the measured velocity [rad/s]; ``step_x``: the commanded ``x_t``
    there; ``K``: ``(n, k n)`` from :func:`feedback_gain`. The smooth seam also needs the
    position one period after ``x_t`` that the controller hands it (``x_after``,
    :meth:`~acmpc_lib.controllers.acmpc_controller.ACMPCController.position_after`: the MPC's
    prediction) and its gain ``K_after = d x_after / d prefix`` ``(n, k n)``; its velocity
    target is then ``v_t = (x_after - q) / (2 tau)``, so
    ``dv_t/dprefix = (K_after - [0 .. 0, I]) / (2 tau)``. Without them the seam's default,
    the mean velocity ``(x_t - q) / tau``. ``beta``: the smooth seam's weight (default
    ``seam.weight``, the closed loop's after the first period).

    Returns the :class:`JointImpedance` (``K_q = -du/dq``, ``D_q = -du/d(dq)`` with the
    earlier samples ``x_{t-1-j} = q - j tau dq``, module docstring) and the three-block
    :class:`SeamLaw` (``previous`` is the sum over the earlier samples for ``k > 2``,
    weighted by their lag ``j`` in ``D_q``).
    """
    prefix = _check_prefix(prefix)
    k, n = prefix.shape
    K = np.asarray(K, dtype=float)
    if K.shape != (n, k * n):
        raise ProblemDefinitionError(f"K has shape {K.shape}, expected (n, k n) = "
                                     f"({n}, {k * n}).", term="K")
    q = prefix[-1]
    q, dq = _check_state(q, dq)
    x = np.asarray(step_x, float).ravel()
    last = np.zeros((n, k * n))
    last[:, (k - 1) * n:] = np.eye(n)
    if (x_after is None) != (K_after is None):
        raise ProblemDefinitionError("pass both x_after and K_after, or neither.",
                                     term="impedance_from_seam")
    if x_after is None:
        v = (x - q) / float(tau)
        dv = (K - last) / float(tau)
    else:
        K_after = np.asarray(K_after, dtype=float)
        if K_after.shape != (n, k * n):
            raise ProblemDefinitionError(f"K_after has shape {K_after.shape}, expected "
                                         f"({n}, {k * n}).", term="K_after")
        v = (np.asarray(x_after, float).ravel() - q) / (2.0 * float(tau))
        dv = (K_after - last) / (2.0 * float(tau))
    u0, U_q, U_dq, U_x, U_v = seam_torque_jacobians(seam, q, dq, x, v, beta=beta)
    dz = U_x @ K + U_v @ dv  # du/dprefix through x_t (and v_t), (n, k n)
    blocks = [dz[:, i * n:(i + 1) * n] for i in range(k)]  # du/dx_{t-k} .. du/dx_{t-1}
    G_q = U_q + blocks[-1]
    earlier = blocks[:-1]  # x_{t-k} .. x_{t-2}, lag j = k-1 .. 1
    G_p = sum(earlier, np.zeros((n, n)))
    lagged = sum(((k - 1 - i) * G for i, G in enumerate(earlier)), np.zeros((n, n)))
    stiffness = -(G_q + G_p)
    damping = float(tau) * lagged - U_dq
    return (JointImpedance(stiffness, damping, u0, q, dq),
            SeamLaw(G_p, G_q, U_dq, U_v))


# --------------------------------------------------------------------------- Cartesian
@dataclass(frozen=True)
class StiffnessEllipse:
    """The end-effector stiffness ``K_x`` [N/m] at one point of the path.

    Attributes
    ----------
    center: ``(2,)`` end-effector position [m].
    matrix: ``(2, 2)`` ``K_x`` (not necessarily symmetric for an MPC law).
    eigenvalues: ``(2,)`` of the symmetric part, ascending [N/m]; a negative value is a
        direction in which the controller *pushes away* (negative stiffness).
    directions: ``(2, 2)`` unit eigenvectors as columns.
    asymmetry: ``||K_x - K_x^T|| / ||K_x||`` (Frobenius): the non-conservative share.
    """

    center: np.ndarray
    matrix: np.ndarray
    eigenvalues: np.ndarray
    directions: np.ndarray
    asymmetry: float

    def outline(self, scale: float, num: int = 64, max_radius: float = np.inf) -> np.ndarray:
        """Points ``(num, 2)`` [m] of the ellipse with semi-axes ``scale * |eigenvalue|``.

        ``scale`` is in m per (N/m); pick it so the largest ellipse fits the plot. Semi-axes
        longer than ``max_radius`` [m] are cut to it (for near-singular poses).
        """
        s = np.linspace(0.0, 2.0 * np.pi, num)
        radii = np.minimum(scale * np.abs(self.eigenvalues), max_radius)
        local = np.stack([radii[0] * np.cos(s), radii[1] * np.sin(s)], axis=1)
        return self.center + local @ self.directions.T

    @property
    def stiffest_direction(self) -> np.ndarray:
        """``(2,)`` unit vector of the largest stiffness."""
        return self.directions[:, 1]


def cartesian_stiffness(K_q: np.ndarray, J: np.ndarray, *, time_step: int | None = None
                        ) -> np.ndarray:
    """``K_x = J^{-T} K_q J^{-1}`` [N/m] for a square end-effector Jacobian ``J`` [m/rad].

    A small end-effector displacement ``dp = J dq`` meets the restoring torque
    ``-K_q dq``, which equals ``J^T f`` for the Cartesian force ``f = -K_x dp``.
    """
    J = np.asarray(J, dtype=float)
    K_q = np.asarray(K_q, dtype=float)
    if J.ndim != 2 or J.shape[0] != J.shape[1] or K_q.shape != J.shape:
        raise ProblemDefinitionError(
            f"need a square Jacobian and K_q of the same shape, got {J.shape} and {K_q.shape}.",
            term="cartesian_stiffness", time_step=time_step)
    cond = np.linalg.cond(J)
    if not np.isfinite(cond) or cond > 1e8:
        raise ProblemDefinitionError(
            f"the end-effector Jacobian is singular (condition number {cond:.1e}); the arm is "
            "stretched or folded and Cartesian stiffness is undefined there.",
            term="cartesian_stiffness", time_step=time_step,
            hint="skip this point of the path (e.g. the fully stretched start).")
    Jinv = np.linalg.inv(J)
    return Jinv.T @ K_q @ Jinv


def stiffness_ellipse(K_x: np.ndarray, center: np.ndarray) -> StiffnessEllipse:
    """The :class:`StiffnessEllipse` of a ``(2, 2)`` Cartesian stiffness at ``center`` [m]."""
    K_x = np.asarray(K_x, dtype=float)
    S = 0.5 * (K_x + K_x.T)
    lam, vec = np.linalg.eigh(S)
    norm = np.linalg.norm(K_x)
    asym = float(np.linalg.norm(K_x - K_x.T) / norm) if norm > 0 else 0.0
    return StiffnessEllipse(np.asarray(center, float).ravel(), K_x, lam, vec, asym)


# --------------------------------------------------------------------------- error dynamics
def closed_loop_matrices(gains: Sequence[np.ndarray] | np.ndarray) -> np.ndarray:
    """Companion matrices ``A_t`` of the separator error ``e_{t+1} = A_t e_t``.

    ``e_t = vec(x_{t-k:t-1} - x*_{t-k:t-1})``; the new separator drops the oldest step and
    appends the commanded ``x_t``, whose error is ``K_t e_t``. ``gains``: ``(N, n, k n)``;
    returns ``(N, k n, k n)``.
    """
    K = np.asarray(gains, dtype=float)
    if K.ndim != 3 or K.shape[2] % K.shape[1]:
        raise ProblemDefinitionError(f"gains must have shape (N, n, k n), got {K.shape}.",
                                     term="gains")
    N, n, kn = K.shape
    A = np.zeros((N, kn, kn))
    A[:, : kn - n, n:] = np.eye(kn - n)
    A[:, kn - n:, :] = K
    return A


def transition_products(A: np.ndarray) -> np.ndarray:
    """``Phi[j] = A_{j-1} ... A_0`` for ``j = 0 .. N`` (``Phi[0] = I``); ``(N+1, m, m)``.

    ``Phi[j]`` maps the error of the first separator to the error ``j`` steps later.
    """
    A = np.asarray(A, dtype=float)
    N, m, _ = A.shape
    Phi = np.empty((N + 1, m, m))
    Phi[0] = np.eye(m)
    for j in range(N):
        Phi[j + 1] = A[j] @ Phi[j]
    return Phi


@dataclass(frozen=True)
class ErrorGains:
    """How an initial separator error propagates through the linearised closed loop.

    Attributes
    ----------
    separator: ``(N+1,)`` ``sigma_max(Phi[j])``: worst-case amplification of the initial
        separator error ``e_0`` into the separator ``j`` steps later [rad/rad].
    position: ``(N+1,)`` the same for the newest position only, ``x_{j-1}`` [rad/rad].
    worst_direction: ``(k n,)`` the initial error that is amplified most at the end.
    """

    separator: np.ndarray
    position: np.ndarray
    worst_direction: np.ndarray


def error_gains(Phi: np.ndarray, n: int) -> ErrorGains:
    """Largest singular values of the transition products (see :class:`ErrorGains`)."""
    Phi = np.asarray(Phi, dtype=float)
    sep = np.linalg.norm(Phi, ord=2, axis=(1, 2))
    pos = np.linalg.norm(Phi[:, -n:, :], ord=2, axis=(1, 2))
    _, _, vt = np.linalg.svd(Phi[-1])
    return ErrorGains(sep, pos, vt[0])


# --------------------------------------------------------------------------- along the plan
@dataclass(frozen=True)
class StiffnessPoint:
    """The local feedback law of a controller at one step of the plan.

    Attributes
    ----------
    t: control step (the state is at ``x*_{t-1}``, the step heads for ``x_t``).
    gain: the :class:`FeedbackGain` of a position controller (``None`` for a torque law).
    joint: :class:`JointImpedance` at the plan's state (``q = x*_{t-1}``; the velocity is the
        backward difference ``(x*_{t-1}-x*_{t-2})/tau`` for a torque law, the velocity of the
        seam's zero-order hold through the plan for :func:`mpc_stiffness_along_plan`).
    ellipse: the end-effector :class:`StiffnessEllipse` (``None`` where ``J`` is singular,
        e.g. the stretched start pose).
    seam_law: the three-block :class:`SeamLaw` (previous position, current position,
        velocity) of an ACMPC step realised by the seam, ``None`` otherwise.
    gain_after: the :class:`FeedbackGain` of the position after ``x_t`` that the controller
        hands the smooth seam (the MPC's prediction ``x_{t+1}``,
        :meth:`~acmpc_lib.controllers.acmpc_controller.ACMPCController.position_after`),
        from the same QP solves as ``gain``; ``None`` for a torque law.
    source: how :func:`mpc_stiffness_along_plan` computed the point (``None`` otherwise), so
        that it can be described by its parameters and computed again.
    """

    t: int
    gain: FeedbackGain | None
    joint: JointImpedance
    ellipse: StiffnessEllipse | None
    seam_law: SeamLaw | None = None
    gain_after: FeedbackGain | None = None
    source: StiffnessSource | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True)
class StiffnessSource:
    """The arguments of :func:`mpc_stiffness_along_plan` behind a :class:`StiffnessPoint`:
    the controller ``mpc``, the robot ``arm``, the period ``tau`` [s], the difference step
    ``eps`` [rad], the ``velocity`` rule and the ``seam`` passed (``None``: the default)."""

    mpc: object
    arm: object
    tau: float
    eps: float
    velocity: str
    seam: object | None


def _plan_state(plan_ext: np.ndarray, k: int, t: int, tau: float):
    q = plan_ext[k + t - 1]
    return q, (q - plan_ext[k + t - 2]) / tau


def _ellipse_at(arm, q: np.ndarray, K_q: np.ndarray, t: int) -> StiffnessEllipse | None:
    try:
        K_x = cartesian_stiffness(K_q, arm.jacobian(q), time_step=t)
    except ProblemDefinitionError:
        return None
    return stiffness_ellipse(K_x, arm.forward_kinematics(q))


def _split_gain(fg: FeedbackGain, rows: slice) -> FeedbackGain:
    fwd, bwd = fg.K_forward[rows], fg.K_backward[rows]
    return FeedbackGain(fg.t, fg.K[rows], fg.x[rows],
                        float(np.max(np.abs(fwd - bwd), initial=0.0)), fg.eps, fwd, bwd)


def mpc_stiffness_along_plan(mpc, arm, tau: float, steps: Sequence[int], *,
                             eps: float = 1e-4, seam=None, velocity: str = "plan"
                             ) -> list[StiffnessPoint]:
    """Stiffness of an :class:`~acmpc_lib.mpc.ACMPC` realised by the seam (closed-loop rule).

    At step ``t`` the controller of the closed loop
    (:class:`~acmpc_lib.controllers.acmpc_controller.ACMPCController`) has the seam's prefix
    ``(x_{t-2}, x_{t-1})`` of *measured* positions and the measured velocity; on the plan
    the positions are ``x*_{t-2}``, ``x*_{t-1}``. It commands ``x_t`` and, for the smooth
    seam, the velocity target ``v_t = (x_{t+1} - q) / (2 tau)`` with ``x_{t+1}`` from the
    MPC's prediction (:meth:`~acmpc_lib.controllers.acmpc_controller.ACMPCController.
    position_after`; for ``H = 1`` ``x_t`` plus the plan's increment, at the last step
    ``x_t``). Both are differentiated with respect to the prefix from the same QP solves
    (:func:`feedback_gain` of the map ``prefix -> (x_t, x_{t+1})``), so the law linearised is
    the one that runs, prediction included. The velocity (``velocity``) is

    * ``"plan"`` (default): the plan's ``(x*_{t-1} - x*_{t-2}) / tau``, the mean velocity of
      the period, i.e. the smooth motion the plan describes;
    * ``"hold"``: the velocity the zero-order hold really has at ``x*_{t-1}`` when the
      seam follows the plan open-loop from rest
      (:meth:`~acmpc_lib.arm.seam.ZeroOrderHoldSeam.trajectory`). With the exact seam it
      carries the hold's free alternating mode (seam docstring; several rad/s on the sliding
      task, with torques alternating by kN m), so its Coriolis terms flip the soft direction
      from step to step: a property of that torque sequence, not of the controller's law.

    The torque goes through the seam (:func:`impedance_from_seam`:
    ``K_q = -(du/dx_{t-1} + du/dx_{t-2})``, ``D_q = tau du/dx_{t-2} - du/d(dq)``, module
    docstring).

    ``mpc`` must linearise about the plan with one QP per step (the default), so that
    ``mpc.make_step(t, prefix)`` is a pure function of the prefix; ``steps`` are control
    steps ``t >= 1`` (the smooth seam's weight is then ``seam.weight``, not the first
    period's ``start_weight``). ``seam``: the controller's
    :class:`~acmpc_lib.arm.seam.ZeroOrderHoldSeam` (default: ``arm``, ``tau``, no table, the
    ``"smooth"`` mode, as the controller's default; pass ``mode="exact"`` for the
    plan-reproduction seam, and with it the nominal table the torque also answers the
    table's push, which is the table's stiffness, not the controller's).
    """
    from acmpc_lib.arm.seam import ZeroOrderHoldSeam
    from acmpc_lib.controllers.acmpc_controller import ACMPCController

    if getattr(mpc.config, "linearization", "plan") != "plan" or mpc.config.sqp_iterations != 1:
        raise ProblemDefinitionError(
            "the step is only a pure function of the prefix when it is linearised about the "
            "plan with a single QP.", term="mpc_stiffness_along_plan",
            hint="use MPCConfig(linearization='plan', sqp_iterations=1).")
    steps = [int(t) for t in steps]
    if any(t < 1 for t in steps):
        raise ProblemDefinitionError("steps must be >= 1 (the state is at x*_{t-1}).",
                                     term="mpc_stiffness_along_plan")
    k, n = mpc.problem.k, mpc.problem.n
    ext = mpc.problem.extended(mpc.plan.x)
    source = StiffnessSource(mpc, arm, float(tau), float(eps), velocity, seam)
    seam = ZeroOrderHoldSeam(arm, None, tau=float(tau)) if seam is None else seam
    seam.setup()
    ctrl = ACMPCController(mpc, arm, float(tau), seam=seam)  # for position_after only
    if velocity not in ("plan", "hold"):
        raise ProblemDefinitionError(f"velocity = {velocity!r}; use 'plan' or 'hold'.",
                                     term="mpc_stiffness_along_plan")
    if velocity == "hold":
        # the hold's velocity at the instants 0 .. last tau (the arm at x*_{-1} .. x*_{last-1})
        last = max(steps, default=1)
        _, _, dqs = seam.trajectory(ext[k - 1], (ext[k - 1] - ext[k - 2]) / tau,
                                    ext[k:k + last])

    def both(p: np.ndarray, t: int) -> np.ndarray:
        step = mpc.make_step(t, p)
        return np.concatenate([np.asarray(step.x, float).ravel(),
                               np.asarray(ctrl.position_after(t, step), float).ravel()])

    out = []
    for t in steps:
        prefix = ext[t:t + k]  # x*_{t-k} .. x*_{t-1}
        # step t is called at t tau, at x*_{t-1}
        dq = dqs[t] if velocity == "hold" else (ext[k + t - 1] - ext[k + t - 2]) / tau
        fg2 = feedback_gain(lambda p, t=t: both(p, t), prefix, t=t, eps=eps)
        fg, fa = _split_gain(fg2, slice(0, n)), _split_gain(fg2, slice(n, 2 * n))
        imp, law = impedance_from_seam(fg.K, seam, prefix, dq, fg.x, tau,
                                       K_after=fa.K, x_after=fa.x)
        out.append(StiffnessPoint(t, fg, imp, _ellipse_at(arm, prefix[-1], imp.stiffness, t),
                                  law, fa, source))
    return out


def controller_stiffness_along_plan(controller, arm, plan_ext: np.ndarray, k: int, tau: float,
                                    steps: Sequence[int], *, eps: float = 1e-5
                                    ) -> list[StiffnessPoint]:
    """Stiffness of any torque controller (e.g. the PID) by differences of ``make_step``.

    The controller is ``reset()`` before every call, so integrators start empty and the
    result is the law of a single step. ``plan_ext``: ``(k + T, n)`` prefix and plan.
    """
    out = []
    for t in steps:
        q, dq = _plan_state(plan_ext, k, t, tau)

        def torque(a, b, t=t):
            controller.reset()
            return np.asarray(controller.make_step(t, a, b), float)

        imp = impedance_from_torque_map(torque, q, dq, eps=eps)
        out.append(StiffnessPoint(t, None, imp, _ellipse_at(arm, q, imp.stiffness, t)))
    return out
