"""Stiffness along the plan and the linearised closed loop (thesis abstract, 4.4).

Every controller of this suite is, locally around the plan, a linear feedback law. This module
extracts it and turns it into things a mechanical engineer can read:

1. **Position feedback gain** ``K_t = d x_t / d z_t`` of one MPC step, where
   ``z_t = vec(x_{t-k:t-1})`` is the measured prefix (separator) and ``x_t`` the position the
   step commands; shape ``(n, k n)``. :func:`feedback_gain` takes central differences of *any*
   step map, :func:`policy_gain` is the analytic gain ``-E_t^{-1} C_t^T`` of the H = 1
   cost-to-go policy (4.3)-(4.4).
2. **Joint impedance**: the torque rule of the transcription (3.1.1) turns ``x_t`` into a
   torque ``u``; with the measured state ``(q, dq)`` mapped to the prefix this gives
   ``K_q = -du/dq`` [N m / rad] and ``D_q = -du/d(dq)`` [N m s / rad]
   (:func:`impedance_from_gain`, or :func:`impedance_from_torque_map` for any torque law,
   e.g. the PID).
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
from dataclasses import dataclass, replace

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
    joint: :class:`JointImpedance` at the plan's state ``(x*_{t-1}, (x*_{t-1}-x*_{t-2})/tau)``.
    ellipse: the end-effector :class:`StiffnessEllipse` (``None`` where ``J`` is singular,
        e.g. the stretched start pose).
    """

    t: int
    gain: FeedbackGain | None
    joint: JointImpedance
    ellipse: StiffnessEllipse | None


def _plan_state(plan_ext: np.ndarray, k: int, t: int, tau: float):
    q = plan_ext[k + t - 1]
    return q, (q - plan_ext[k + t - 2]) / tau


def _ellipse_at(arm, q: np.ndarray, K_q: np.ndarray, t: int) -> StiffnessEllipse | None:
    try:
        K_x = cartesian_stiffness(K_q, arm.jacobian(q), time_step=t)
    except ProblemDefinitionError:
        return None
    return stiffness_ellipse(K_x, arm.forward_kinematics(q))


def mpc_stiffness_along_plan(mpc, arm, tau: float, steps: Sequence[int], *,
                             eps: float = 1e-4) -> list[StiffnessPoint]:
    """Stiffness of an :class:`~acmpc_lib.mpc.ACMPC` (positions -> torques by the thesis rule).

    ``mpc`` must linearise about the plan with one QP per step (the default), so that
    ``mpc.make_step(t, prefix).x`` is a pure function of the prefix; ``steps`` are control
    steps ``t >= 1`` (``t - 2 >= -k`` so the plan state is defined).
    """
    from acmpc_lib.arm.transcription import prefix_from_state, torque_from_positions

    if getattr(mpc.config, "linearization", "plan") != "plan" or mpc.config.sqp_iterations != 1:
        raise ProblemDefinitionError(
            "the step is only a pure function of the prefix when it is linearised about the "
            "plan with a single QP.", term="mpc_stiffness_along_plan",
            hint="use MPCConfig(linearization='plan', sqp_iterations=1).")
    k = mpc.problem.k
    ext = mpc.problem.extended(mpc.plan.x)
    out = []
    for t in steps:
        q, dq = _plan_state(ext, k, t, tau)
        prefix = prefix_from_state(q, dq, tau)
        fg = feedback_gain(lambda p, t=t: np.asarray(mpc.make_step(t, p).x, float), prefix,
                           t=t, eps=eps)
        imp = impedance_from_gain(
            fg.K, lambda w: torque_from_positions(arm, w[0], w[1], w[2], tau),
            lambda a, b: prefix_from_state(a, b, tau), q, dq, fg.x)
        out.append(StiffnessPoint(t, fg, imp, _ellipse_at(arm, q, imp.stiffness, t)))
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
