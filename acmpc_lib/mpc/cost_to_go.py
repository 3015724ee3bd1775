"""Quadratic cost-to-go from the fixed (augmented) Lagrangian (thesis 4.2, (4.3)-(4.4), 5.1).

Three steps, one function each:

1. :func:`stage_model`: the second-order Taylor model of the per-step fixed (augmented)
   Lagrangian around the plan ``x*`` on the window ``w = x_{t-k:t}``::

       L_t(w) = f_t + lambda_t*^T g_t + kappa_t*^T h_t                       (fixed)
                    + mu g_t^T I_lambda g_t + nu h_t^T h_t                   (augmented, 5.2)

   with ``I_lambda = diag([lambda_i > 0 or g_i(x*) >= 0])`` frozen at the plan. The Hessian
   is the exact Hessian of that function at the plan: ``2 Jr^T Jr + 2 sum r_i nabla^2 r_i``
   for the sum-of-squares cost (the second part is what Gauss-Newton drops; on the sliding
   task it is the pull-to-table cost's ``2 xi D_c nabla^2 D_c``, which changes the sign of
   the tail cost's curvature at t = 0), the curvature of the constraints weighted by
   ``lambda + 2 mu I g`` and ``kappa + 2 nu h`` (analytic where the feature provides it,
   central differences of the Jacobian otherwise), and the penalty parts
   ``2 mu Jg^T I Jg + 2 nu Jh^T Jh``. ``cost_second_order=False`` gives the Gauss-Newton
   variant for comparison.

2. :func:`build_cost_to_go` with ``method="recursion"``: Bellman's principle on the quadratic
   models, backwards from ``V_T = 0`` (4.4), for any order ``k``.

3. :func:`build_cost_to_go` with ``method="dense"`` (always used for ``mode="exact"``): the
   same cost-to-go obtained by minimising the whole remaining quadratic problem
   parametrically in the separator with one dense KKT/Schur-complement solve per ``t``. With
   ``mode="exact"`` the remaining (linearised) equalities are kept as hard constraints, no
   penalty ``nu`` is needed.

The one-half factors
--------------------
The Taylor model uses the plain Hessian ``H`` and gradient ``grad``::

    L_t(w) ~ 1/2 (w - w*)^T H (w - w*) + grad^T (w - w*) + L_t(w*)

and the cost-to-go is written, as in the thesis, ``J_t(z) = z^T V_t z + 2 v_t^T z + theta_t``
(no 1/2). In that "thesis notation" the same model is ``w^T M w + 2 m^T w + c`` with
``M = H / 2``, ``m = (grad - H w*) / 2`` and ``c = w*^T H w* / 2 - grad^T w* + L_t(w*)``;
these are the blocks ``D, C, E, d, e, c`` of (4.3). So ``V_t`` is *half* the Hessian of the
cost-to-go: an eigenvalue of ``V_t`` is the stiffness of the "pull" divided by two.

Separators and the first steps
------------------------------
``z_t = x_{t-k:t-1}`` flattened to ``(k n,)``. For ``t < k`` the separator contains prefix
configurations (``x_{-k} .. x_{-1}``): ``J_0(prefix)`` is the model's optimal total cost. The
windows of the first ``k`` steps include the prefix; the recursion treats those entries like
any other separator entry, so ``J_t`` stays a function of the whole separator.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from acmpc_lib.errors import NotPositiveDefiniteError, ProblemDefinitionError
from acmpc_lib.komo.problem import KOMOProblem
from acmpc_lib.solvers.plan import Plan

MODES = ("penalised", "fixed", "exact")
METHODS = ("recursion", "dense")


# --------------------------------------------------------------------------- data classes
@dataclass(frozen=True)
class QuadraticFactor:
    """``J_t(z) = ||L z + l||^2 + g^T z + const`` (for a sum-of-squares terminal cost).

    Built from the eigen-decomposition of ``V_t`` so that a PSD-singular ``V_t`` works:
    ``L (r, k n)`` has one row per eigenvalue above the tolerance; ``g (k n,)`` is the part
    of ``2 v_t`` outside the range of ``V_t`` (zero whenever ``J_t`` is bounded below).
    """

    L: np.ndarray
    l: np.ndarray
    g: np.ndarray
    const: float

    def value(self, z: np.ndarray) -> float:
        z = np.asarray(z, dtype=float).ravel()
        r = self.L @ z + self.l
        return float(r @ r + self.g @ z + self.const)


@dataclass(frozen=True)
class StageModel:
    """Quadratic model of the fixed (augmented) Lagrangian of step ``t`` on ``w = x_{t-k:t}``.

    Attributes
    ----------
    t: time step.
    center: ``(k+1, n)`` the plan's window ``w* = x*_{t-k:t}`` (prefix rows for ``t < k``).
    hessian: ``((k+1)n, (k+1)n)`` ``H``, the Hessian of ``L_t`` at ``w*`` (no 1/2).
    gradient: ``((k+1)n,)`` gradient of ``L_t`` at ``w*``.
    value: ``L_t(w*)``.
    h, Jh: ``(m_h,)``, ``(m_h, (k+1)n)`` the equalities at ``w*`` and their Jacobian (for the
        exact variant, which keeps ``h + Jh (w - w*) = 0`` as a constraint).
    augmented: whether the penalty terms of (5.2) are included.
    active: ``(m_g,)`` the indicator ``I_lambda`` used for the inequalities.
    """

    t: int
    center: np.ndarray
    hessian: np.ndarray
    gradient: np.ndarray
    value: float
    h: np.ndarray
    Jh: np.ndarray
    augmented: bool
    active: np.ndarray

    def quadratic(self) -> tuple[np.ndarray, np.ndarray, float]:
        """The model in thesis notation ``w^T M w + 2 m^T w + c``: returns ``(M, m, c)``."""
        w0 = self.center.ravel()
        H = self.hessian
        M = 0.5 * H
        m = 0.5 * (self.gradient - H @ w0)
        c = 0.5 * w0 @ H @ w0 - self.gradient @ w0 + self.value
        return M, m, float(c)

    def __call__(self, window: np.ndarray) -> float:
        """The model's value at a window ``(k+1, n)`` (or flattened)."""
        dw = np.asarray(window, dtype=float).ravel() - self.center.ravel()
        return float(0.5 * dw @ self.hessian @ dw + self.gradient @ dw + self.value)


@dataclass
class CostToGo:
    """``J_t(z) = z^T V_t z + 2 v_t^T z + theta_t`` over separators ``z = x_{t-k:t-1}``.

    Attributes
    ----------
    V: ``(T+1, k n, k n)``, symmetric PSD; ``V[T] = 0``.
    v: ``(T+1, k n)``; ``v[T] = 0``.
    theta: ``(T+1,)``; ``theta[T] = 0``.
    E: ``(T, n, n)`` the ``E_t`` blocks of (4.3).
    C: ``(T, k n, n)`` the ``C_t`` blocks of (4.3).
    e: ``(T, n)`` the ``e_t`` vectors of (4.3).
    mode: ``"penalised"`` (fixed augmented Lagrangian, penalty ``nu``/``mu``),
        ``"fixed"`` (plain fixed Lagrangian) or ``"exact"`` (equalities kept as constraints).
    A, b: for ``mode="exact"``: per ``t`` (``T+1`` entries) an affine constraint
        ``A[t] z = b[t]`` on the separator (``(m_t, k n)``, ``(m_t,)``; ``m_t = 0`` when
        unconstrained), which holds where the remaining equalities cannot be met by the
        future alone (1D example, ``k = 2``: at ``t = T-1`` the final position and velocity
        equalities force ``x_{T-2} = target``). ``J_t`` is meaningful only on that set (it is
        ``+inf`` elsewhere); ``V, v, theta`` there are the parametric minimum of the remaining
        problem without those rows. Empty lists for the other modes.
    mu, nu: penalties used (``None`` when not used).
    k, n: order and configuration size.
    D, d, c: ``(T, kn, kn)``, ``(T, kn)``, ``(T,)`` the other blocks of (4.3).
    K, kff: ``(T, n, kn)``, ``(T, n)`` the affine policy ``x_t = K_t z + kff_t``; for the
        recursion ``K_t = -E_t^{-1} C_t^T`` and ``kff_t = -E_t^{-1} e_t``. For ``"exact"`` it
        is the first step of the parametric solution, which also satisfies the equalities
        (``E, C, e`` are then the objective blocks of the one-step problem only).
    method: ``"recursion"`` or ``"dense"``.
    z_plan: ``(T+1, k n)`` the plan's separators ``z*_t = x*_{t-k:t-1}`` (prefix rows for
        ``t < k``): the centre every PSD projection is re-centred at (see
        :meth:`projected`). ``None`` for a cost-to-go built by hand.
    cost_second_order: whether the stage models include the cost's own curvature
        ``2 sum r_i nabla^2 r_i`` (``True``, the default of :func:`build_cost_to_go`) or
        are Gauss-Newton on the cost (``False``).
    """

    V: np.ndarray
    v: np.ndarray
    theta: np.ndarray
    E: np.ndarray
    C: np.ndarray
    e: np.ndarray
    k: int
    n: int
    mode: str = "penalised"
    A: list[np.ndarray] = field(default_factory=list)
    b: list[np.ndarray] = field(default_factory=list)
    mu: float | None = None
    nu: float | None = None
    D: np.ndarray | None = None
    d: np.ndarray | None = None
    c: np.ndarray | None = None
    K: np.ndarray | None = None
    kff: np.ndarray | None = None
    method: str = "recursion"
    z_plan: np.ndarray | None = None
    cost_second_order: bool = True

    @property
    def T(self) -> int:
        return self.V.shape[0] - 1

    def value(self, t: int, z: np.ndarray) -> float:
        """``J_t(z)`` for ``z = x_{t-k:t-1}`` given as ``(k, n)`` or ``(k n,)``."""
        z = np.asarray(z, dtype=float).ravel()
        return float(z @ self.V[t] @ z + 2.0 * self.v[t] @ z + self.theta[t])

    def policy(self, t: int, z: np.ndarray) -> np.ndarray:
        """The recursion's minimiser ``x_t = -E_t^{-1} (C_t^T z + e_t)``, shape ``(n,)``.

        (For ``mode="exact"``: the first step of the constrained parametric solution.)
        """
        z = np.asarray(z, dtype=float).ravel()
        if self.K is not None and self.kff is not None:
            return self.K[t] @ z + self.kff[t]
        return -np.linalg.solve(self.E[t], self.C[t].T @ z + self.e[t])

    def separator_constraint(self, t: int) -> tuple[np.ndarray, np.ndarray]:
        """``(A_t, b_t)`` with ``A_t z = b_t`` required by ``J_t`` (empty ``(0, kn)`` if none)."""
        if self.A and self.A[t].size:
            return self.A[t], self.b[t]
        return np.zeros((0, self.k * self.n)), np.zeros(0)

    def eigvals(self, t: int) -> np.ndarray:
        """Eigenvalues of ``V_t`` in ascending order, ``(k n,)``."""
        return np.linalg.eigvalsh(self.V[t])

    def eigmax(self) -> np.ndarray:
        """Largest eigenvalue of ``V_t`` for ``t = 0 .. T``, shape ``(T+1,)``."""
        return np.array([np.linalg.eigvalsh(V)[-1] for V in self.V])

    def projected(self, t: int, center: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray, float, float]:
        """``J_t`` with ``V_t`` projected onto the PSD cone, re-centred at the plan.

        ``V'`` has the negative eigenvalues of ``V_t`` set to zero. Replacing ``V`` alone
        would move the minimiser of every step QP that uses ``J_t`` away from the plan (the
        plan would no longer be a KKT point). So the linear and constant parts are changed
        too, with ``Delta = V' - V``::

            v'     = v - Delta z*
            theta' = theta + z*^T Delta z*

        which keeps the value ``J_t(z*)`` and the gradient ``2 V z* + 2 v`` at the plan's
        separator ``z*`` (``center``, default :attr:`z_plan`) unchanged: the projected
        ``J'_t(z) = J_t(z) + (z - z*)^T Delta (z - z*)`` differs from ``J_t`` only to second
        order around the plan, and only along the directions of negative curvature.

        Returns ``(V', v', theta', most negative eigenvalue of V_t)``; when ``V_t`` is PSD
        the triple is ``J_t`` itself and the eigenvalue is ``>= 0`` (or 0 for ``kn = 0``).
        """
        V = 0.5 * (self.V[t] + self.V[t].T)
        lam, Q = np.linalg.eigh(V)
        worst = float(lam[0]) if lam.size else 0.0
        if worst >= 0.0:
            return V, self.v[t].copy(), float(self.theta[t]), worst
        z = self.z_plan[t] if center is None and self.z_plan is not None else center
        if z is None:
            raise ProblemDefinitionError(
                f"V_t is indefinite (eigenvalue {worst:.3e}) and the cost-to-go has no plan "
                "separator to re-centre its PSD projection at.", term="cost_to_go",
                time_step=t, hint="build it with build_cost_to_go (it stores z_plan), or "
                "pass center=x*_{t-k:t-1}.")
        z = np.asarray(z, dtype=float).ravel()
        neg = lam < 0.0
        delta = -(Q[:, neg] * lam[neg]) @ Q[:, neg].T  # V' - V, PSD
        V_new = V + delta
        V_new = 0.5 * (V_new + V_new.T)
        return V_new, self.v[t] - delta @ z, float(self.theta[t] + z @ delta @ z), worst

    def psd_clipped(self) -> tuple[CostToGo, float]:
        """A copy whose ``V_t`` are projected onto the PSD cone, re-centred at the plan.

        The MPC's terminal cost must be convex. On the sliding task the fixed Lagrangian's
        ``V_t`` of some steps before contact is slightly indefinite (the table is a
        non-convex obstacle in joint space: the optimal tail cost really is curved downwards
        there). Every indefinite ``V_t`` is replaced by :meth:`projected`, so the plan stays
        a KKT point of every step QP (the value and gradient of ``J_t`` at the plan's
        separator are kept); the policy ``K, kff`` is kept. Returns ``(cost_to_go, most
        negative eigenvalue over t)``.
        """
        V = np.array(self.V, dtype=float, copy=True)
        v = np.array(self.v, dtype=float, copy=True)
        theta = np.array(self.theta, dtype=float, copy=True)
        worst = 0.0
        for t in range(V.shape[0]):
            V[t], v[t], theta[t], lam0 = self.projected(t)
            worst = min(worst, lam0)
        return dataclasses.replace(self, V=V, v=v, theta=theta), worst

    def factor(self, t: int, tol: float = 1e-12, *, project: bool = False) -> QuadraticFactor:
        """``J_t`` as ``||L z + l||^2 + g^T z + const`` (eigen-based, works for PSD-singular V).

        Eigenvalues below ``tol * max(1, lambda_max)`` are treated as zero; negative ones
        beyond that tolerance raise :class:`NotPositiveDefiniteError`, unless ``project``:
        then ``J_t`` is first replaced by :meth:`projected` (``V_t`` projected onto the PSD
        cone and re-centred at the plan, so that the value and gradient at the plan's
        separator are those of ``J_t``).
        """
        V = 0.5 * (self.V[t] + self.V[t].T)
        v_t, theta_t = self.v[t], float(self.theta[t])
        lam, Q = np.linalg.eigh(V)
        thr = tol * max(1.0, float(np.max(np.abs(lam), initial=0.0)))
        if not project and lam.size and lam[0] < -thr * 1e3:
            raise NotPositiveDefiniteError(
                f"V_t has a negative eigenvalue {lam[0]:.3e}; the cost-to-go is not "
                "convex.", term="cost_to_go", time_step=t,
                hint="use factor(t, project=True) (PSD projection re-centred at the "
                "plan) or check the stage models.")
        if project and lam.size and lam[0] < 0.0:
            V, v_t, theta_t, _ = self.projected(t)
            lam, Q = np.linalg.eigh(V)
        keep = lam > thr
        Qk, lk = Q[:, keep], lam[keep]
        L = np.sqrt(lk)[:, None] * Qk.T
        proj = Qk.T @ v_t
        l_vec = proj / np.sqrt(lk)
        g = 2.0 * (v_t - Qk @ proj)
        const = float(theta_t - l_vec @ l_vec)
        return QuadraticFactor(L, l_vec, g, const)


# --------------------------------------------------------------------------- stage model
def _needs(problem: KOMOProblem) -> tuple[bool, bool]:
    return problem.num_ineq > 0, problem.num_eq > 0


def stage_model(problem: KOMOProblem, plan: Plan, t: int, *, augmented: bool = True,
                mu: float | None = None, nu: float | None = None,
                active_tol: float = 1e-9, cost_second_order: bool = True) -> StageModel:
    """Taylor model of the per-step fixed (augmented) Lagrangian around the plan.

    Parameters
    ----------
    problem: the KOMO problem; ``plan``: its solution with multipliers (stacked like ``g``, ``h``).
    t: time step in ``[0, T-1]``.
    augmented: add ``mu g^T I g + nu h^T h`` (5.2); ``mu`` is needed only if there are
        inequalities, ``nu`` only if there are equalities.
    active_tol: ``I_lambda`` is ``lambda_i > active_tol or g_i(x*) >= -active_tol``.
    cost_second_order: include the cost residuals' curvature ``2 sum r_i nabla^2 r_i``
        (exact Hessian, default) or drop it (Gauss-Newton ``2 Jr^T Jr`` on the cost).

    Returns a :class:`StageModel` on the window ``x_{t-k:t}`` (``(k+1) n`` scalars).
    """
    has_g, has_h = _needs(problem)
    if augmented:
        if has_g and mu is None:
            raise ProblemDefinitionError(
                "the augmented stage model needs the inequality penalty mu.", term="mu",
                time_step=t, hint="pass mu=..., or use a plan from the augmented Lagrangian "
                "solver (it stores its final mu).")
        if has_h and nu is None:
            raise ProblemDefinitionError(
                "the augmented stage model needs the equality penalty nu.", term="nu",
                time_step=t, hint="pass nu=..., or use a plan from the augmented Lagrangian "
                "solver (it stores its final nu).")
    mu_ = float(mu) if (augmented and mu is not None) else 0.0
    nu_ = float(nu) if (augmented and nu is not None) else 0.0
    window = problem.window(plan.x, t)
    st = problem.stage(t, window)
    lam = _stage_multipliers(problem, plan.lam, "ineq", t, st.g_rows, st.g.size)
    kap = _stage_multipliers(problem, plan.kappa, "eq", t, st.h_rows, st.h.size)
    active = (lam > active_tol) | (st.g >= -active_tol)
    Ig = np.where(active, st.g, 0.0)

    H = 2.0 * st.Jr.T @ st.Jr
    grad = 2.0 * st.Jr.T @ st.r + st.Jg.T @ lam + st.Jh.T @ kap
    value = float(st.r @ st.r + lam @ st.g + kap @ st.h)
    lam_w, kap_w = lam.copy(), kap.copy()
    if augmented:
        Ja = st.Jg[active]
        H += 2.0 * mu_ * Ja.T @ Ja + 2.0 * nu_ * st.Jh.T @ st.Jh
        grad += 2.0 * mu_ * st.Jg.T @ Ig + 2.0 * nu_ * st.Jh.T @ st.h
        value += mu_ * float(Ig @ Ig) + nu_ * float(st.h @ st.h)
        lam_w += 2.0 * mu_ * Ig
        kap_w += 2.0 * nu_ * st.h
    H += st.curvature(lam_w, kap_w, cost_second_order=cost_second_order)
    H = 0.5 * (H + H.T)
    if not (np.all(np.isfinite(H)) and np.all(np.isfinite(grad)) and np.isfinite(value)):
        raise ProblemDefinitionError(
            "the stage model contains NaN or inf.", time_step=t,
            hint="check the plan (x, multipliers) and the penalties mu, nu for NaN/inf.")
    return StageModel(t, window.copy(), H, grad, value, st.h.copy(), st.Jh.copy(),
                      augmented, active)


def fixed_lagrangian(problem: KOMOProblem, plan: Plan, t: int, window: np.ndarray, *,
                     augmented: bool = True, mu: float | None = None, nu: float | None = None,
                     active_tol: float = 1e-9) -> float:
    """The actual (not the quadratic model of the) per-step fixed (augmented) Lagrangian.

    ``f_t(w) + lambda_t*^T g_t(w) + kappa_t*^T h_t(w)`` (+ ``mu g^T I g + nu h^T h`` when
    ``augmented``) at a window ``w = x_{t-k:t}`` of shape ``(k+1, n)``, with the multipliers
    and the indicator ``I_lambda`` frozen at the plan. For checking :func:`stage_model` (its
    value, gradient and Hessian at the plan) by finite differences.
    """
    at_plan = problem.stage(t, problem.window(plan.x, t))
    st = problem.stage(t, np.asarray(window, dtype=float).reshape(problem.k + 1, problem.n))
    lam = _stage_multipliers(problem, plan.lam, "ineq", t, st.g_rows, st.g.size)
    kap = _stage_multipliers(problem, plan.kappa, "eq", t, st.h_rows, st.h.size)
    value = float(st.r @ st.r + lam @ st.g + kap @ st.h)
    if augmented:
        active = (lam > active_tol) | (at_plan.g >= -active_tol)
        Ig = np.where(active, st.g, 0.0)
        value += (float(mu or 0.0) * float(Ig @ Ig)
                  + float(nu or 0.0) * float(st.h @ st.h))
    return value


def _stage_multipliers(problem: KOMOProblem, vec: np.ndarray, kind: str, t: int,
                       rows: list[tuple[str, int, int]], size: int) -> np.ndarray:
    """Multipliers of the constraint rows active at ``t``, ordered like ``problem.stage``."""
    out = np.zeros(size)
    if size == 0:
        return out
    per_term = problem.split(np.asarray(vec, dtype=float), kind)
    for name, a, b in rows:
        term = problem.term(name)
        i = int(np.nonzero(np.asarray(term.times) == t)[0][0])
        out[a:b] = per_term[name][i]
    return out


# --------------------------------------------------------------------------- cost-to-go
def build_cost_to_go(problem: KOMOProblem, plan: Plan, *, mode: str = "penalised",
                     mu: float | None = None, nu: float | None = None,
                     method: str | None = None, cost_second_order: bool = True) -> CostToGo:
    """The quadratic cost-to-go ``J_t`` of the plan for ``t = 0 .. T``.

    Parameters
    ----------
    mode: ``"penalised"`` (fixed augmented Lagrangian (5.2); needs ``mu``/``nu``),
        ``"fixed"`` (fixed Lagrangian only; ``E_t`` may be singular) or ``"exact"`` (fixed
        Lagrangian with the linearised equalities as hard constraints; uses ``mu`` for
        active inequalities when it is known, never ``nu``).
    mu, nu: penalties; default to ``plan.mu`` / ``plan.nu`` (set by the AL solver).
    method: ``"recursion"`` (4.4, default for penalised/fixed) or ``"dense"`` (parametric
        KKT solve of each remaining problem; the only method for ``"exact"``).
    cost_second_order: stage models with the cost's exact curvature (default) or
        Gauss-Newton on the cost (see :func:`stage_model`).

    Raises :class:`NotPositiveDefiniteError` naming ``t`` when ``E_t`` (or the remaining
    problem's reduced Hessian) is not positive definite.
    """
    if mode not in MODES:
        raise ProblemDefinitionError(f"unknown cost-to-go mode {mode!r}.", term="mode",
                                     hint=f"use one of {MODES}.")
    if method is None:
        method = "dense" if mode == "exact" else "recursion"
    if method not in METHODS:
        raise ProblemDefinitionError(f"unknown method {method!r}.", term="method",
                                     hint=f"use one of {METHODS}.")
    if mode == "exact" and method != "dense":
        raise ProblemDefinitionError(
            "the exact cost-to-go keeps the equalities as constraints and is computed by a "
            "dense parametric solve.", term="method", hint="use method='dense' (or None).")
    if plan.x.shape != (problem.T, problem.n):
        raise ProblemDefinitionError(
            f"plan.x has shape {plan.x.shape}, the problem needs ({problem.T}, {problem.n}).",
            term="plan", hint="pass the plan solved for this problem.")
    mu = plan.mu if mu is None else mu
    nu = plan.nu if nu is None else nu
    has_g, has_h = _needs(problem)
    for name, val in (("mu", mu), ("nu", nu)):
        if val is not None and (not np.isfinite(val) or val < 0):
            raise ProblemDefinitionError(f"{name} = {val}; a penalty must be finite and >= 0.",
                                         term=name, hint=f"use e.g. {name}=1e3.")
    if mode == "penalised":
        models = [stage_model(problem, plan, t, augmented=True, mu=mu, nu=nu,
                              cost_second_order=cost_second_order) for t in range(problem.T)]
        used_mu, used_nu = (mu if has_g else None), (nu if has_h else None)
    elif mode == "fixed":
        models = [stage_model(problem, plan, t, augmented=False,
                              cost_second_order=cost_second_order) for t in range(problem.T)]
        used_mu = used_nu = None
    else:
        use_mu = has_g and mu is not None
        models = [stage_model(problem, plan, t, augmented=use_mu, mu=mu if use_mu else None,
                              nu=0.0 if use_mu else None,
                              cost_second_order=cost_second_order) for t in range(problem.T)]
        used_mu, used_nu = (mu if use_mu else None), None
    if method == "recursion":
        ctg = _recursion(models, problem.k, problem.n)
    else:
        ctg = _dense(models, problem.k, problem.n, constrained=(mode == "exact"))
    ctg.mode, ctg.mu, ctg.nu = mode, used_mu, used_nu
    ext = problem.extended(plan.x)
    ctg.z_plan = np.stack([ext[t:t + problem.k].ravel() for t in range(problem.T + 1)])
    ctg.cost_second_order = bool(cost_second_order)
    return ctg


def _not_pd(t: int, eigmin: float, what: str) -> NotPositiveDefiniteError:
    return NotPositiveDefiniteError(
        f"{what} is not positive definite (smallest eigenvalue {eigmin:.3e}): x_t is not "
        "pinned down by the step's cost and the cost-to-go, so the minimiser of (4.3) is not "
        "unique.", term="E_t", time_step=t,
        hint="use the augmented Lagrangian (mode='penalised') so that constraints add "
        "curvature, or add a cost on x_t (e.g. an acceleration or position term).")


def _check_pd(S: np.ndarray, t: int, what: str) -> None:
    lam = np.linalg.eigvalsh(S)
    scale = max(1.0, float(np.max(np.abs(lam), initial=0.0)))
    if lam.size and lam[0] <= 1e-12 * scale:
        raise _not_pd(t, float(lam[0]), what)


def _zero_blocks(T: int, k: int, n: int) -> tuple[np.ndarray, ...]:
    """Zero arrays ``V, v, theta (T+1 ...)`` and ``E, C, e, D, d, c, K, kff (T ...)``."""
    kn = k * n
    return (np.zeros((T + 1, kn, kn)), np.zeros((T + 1, kn)), np.zeros(T + 1),
            np.zeros((T, n, n)), np.zeros((T, kn, n)), np.zeros((T, n)),
            np.zeros((T, kn, kn)), np.zeros((T, kn)), np.zeros(T),
            np.zeros((T, n, kn)), np.zeros((T, n)))


def _recursion(models: list[StageModel], k: int, n: int) -> CostToGo:
    """Backward recursion (4.3)-(4.4) from ``V_T = 0``."""
    T, kn = len(models), k * n
    V, v, theta, E, C, e, D, d, c, K, kff = _zero_blocks(T, k, n)
    for t in range(T - 1, -1, -1):
        M, m, c0 = models[t].quadratic()
        M = M.copy()
        m = m.copy()
        M[n:, n:] += V[t + 1]  # J_{t+1} acts on x_{t-k+1:t}, the last k rows of the window
        m[n:] += v[t + 1]
        D[t], C[t], E[t] = M[:kn, :kn], M[:kn, kn:], M[kn:, kn:]
        d[t], e[t], c[t] = m[:kn], m[kn:], c0 + theta[t + 1]
        _check_pd(E[t], t, "E_t")
        Einv_Ct = np.linalg.solve(E[t], C[t].T)  # (n, kn)
        Einv_e = np.linalg.solve(E[t], e[t])
        V[t] = D[t] - C[t] @ Einv_Ct
        V[t] = 0.5 * (V[t] + V[t].T)
        v[t] = d[t] - C[t] @ Einv_e
        theta[t] = c[t] - e[t] @ Einv_e
        K[t], kff[t] = -Einv_Ct, -Einv_e
    return CostToGo(V, v, theta, E, C, e, k, n, D=D, d=d, c=c, K=K, kff=kff,
                    method="recursion")


def _dense(models: list[StageModel], k: int, n: int, *, constrained: bool) -> CostToGo:
    """Parametric minimisation of every remaining problem ``s = t .. T-1`` (dense KKT).

    The variables of the remaining problem at ``t`` are ``u = (z, y)``, ``z = x_{t-k:t-1}``,
    ``y = x_{t:T-1}``; the window of step ``s`` is rows ``s-t .. s-t+k`` of ``u``. With
    ``constrained`` the linearised equalities ``G_z z + G_y y = b`` are kept. Rows of the
    constraints that ``y`` cannot satisfy (the left null space of ``G_y``) constrain the
    separator: ``A_t z = b_t``.
    """
    T, kn = len(models), k * n
    N = (T + k) * n  # the extended trajectory (prefix, x_0 .. x_{T-1})
    M_all = np.zeros((N, N))
    m_all = np.zeros(N)
    c_all = 0.0
    G_rows: list[np.ndarray] = []
    b_rows: list[np.ndarray] = []
    V, v, theta, E, C, e, D, d, c, K, kff = _zero_blocks(T, k, n)
    A_list = [np.zeros((0, kn)) for _ in range(T + 1)]
    b_list = [np.zeros(0) for _ in range(T + 1)]
    for t in range(T - 1, -1, -1):
        model = models[t]
        sl = slice(t * n, (t + k + 1) * n)
        Ms, ms, cs = model.quadratic()
        M_all[sl, sl] += Ms
        m_all[sl] += ms
        c_all += cs
        if constrained and model.h.size:
            G = np.zeros((model.h.size, N))
            G[:, sl] = model.Jh
            G_rows.append(G)
            b_rows.append(model.Jh @ model.center.ravel() - model.h)
        # the one-step blocks (4.3), for reference
        Mt, mt = Ms.copy(), ms.copy()
        Mt[n:, n:] += V[t + 1]
        mt[n:] += v[t + 1]
        D[t], C[t], E[t] = Mt[:kn, :kn], Mt[:kn, kn:], Mt[kn:, kn:]
        d[t], e[t], c[t] = mt[:kn], mt[kn:], cs + theta[t + 1]
        # the remaining problem in u = extended rows t .. T+k-1
        u0 = t * n
        Mu, mu_vec = M_all[u0:, u0:], m_all[u0:]
        Gu = np.vstack(G_rows)[:, u0:] if G_rows else np.zeros((0, N - u0))
        bu = np.concatenate(b_rows) if b_rows else np.zeros(0)
        P, p, A_t, b_t = _parametric(Mu, mu_vec, Gu, bu, kn, t)
        V[t] = P.T @ Mu @ P
        V[t] = 0.5 * (V[t] + V[t].T)
        v[t] = P.T @ (Mu @ p + mu_vec)
        theta[t] = p @ Mu @ p + 2.0 * mu_vec @ p + c_all
        K[t], kff[t] = P[kn:kn + n], p[kn:kn + n]
        A_list[t], b_list[t] = A_t, b_t
    ctg = CostToGo(V, v, theta, E, C, e, k, n, D=D, d=d, c=c, K=K, kff=kff, method="dense")
    if constrained:
        ctg.A, ctg.b = A_list, b_list
    return ctg


def _parametric(M: np.ndarray, m: np.ndarray, G: np.ndarray, b: np.ndarray, kn: int,
                t: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Minimise ``u^T M u + 2 m^T u`` over ``y`` with ``u = (z, y)`` s.t. ``G u = b``.

    Returns ``P (len(u), kn)``, ``p (len(u),)`` with the minimiser ``u = P z + p`` and the
    separator constraint ``A z = b_A`` formed by the rows ``y`` cannot satisfy.
    """
    ny = M.shape[0] - kn
    Myy, Myz, my = M[kn:, kn:], M[kn:, :kn], m[kn:]
    Gz, Gy = G[:, :kn], G[:, kn:]
    A = np.zeros((0, kn))
    bA = np.zeros(0)
    if G.shape[0]:
        U, s, _ = np.linalg.svd(Gy, full_matrices=True)
        tol = 1e-10 * max(1.0, float(s[0]) if s.size else 1.0)
        r = int(np.sum(s > tol))
        U1, U2 = U[:, :r], U[:, r:]
        A_raw, b_raw = U2.T @ Gz, U2.T @ b
        if A_raw.shape[0]:
            Ua, sa, Wa = np.linalg.svd(A_raw, full_matrices=False)
            ra = int(np.sum(sa > 1e-10 * max(1.0, float(sa[0]) if sa.size else 1.0)))
            A = sa[:ra, None] * Wa[:ra]
            bA = Ua[:, :ra].T @ b_raw
        G1, Gz1, b1 = U1.T @ Gy, U1.T @ Gz, U1.T @ b
    else:
        G1, Gz1, b1 = np.zeros((0, ny)), np.zeros((0, kn)), np.zeros(0)
    r = G1.shape[0]
    # reduced Hessian on the null space of G1 must be PD
    if r:
        _, s1, W1 = np.linalg.svd(G1, full_matrices=True)
        Z = W1[r:].T
    else:
        Z = np.eye(ny)
    if Z.shape[1]:
        _check_pd(Z.T @ Myy @ Z, t, "the remaining problem's (reduced) Hessian")
    KKT = np.block([[2.0 * Myy, G1.T], [G1, np.zeros((r, r))]])
    rhs_z = np.vstack([-2.0 * Myz, -Gz1])  # coefficient of z
    rhs_0 = np.concatenate([-2.0 * my, b1])
    sol = np.linalg.solve(KKT, np.column_stack([rhs_z, rhs_0]))
    Y, y0 = sol[:ny, :kn], sol[:ny, kn]
    P = np.vstack([np.eye(kn), Y])
    p = np.concatenate([np.zeros(kn), y0])
    return P, p, A, bA
