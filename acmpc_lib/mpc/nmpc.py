"""Nonlinear MPC with the same step problem as ACMPC, solved by CasADi + IPOPT (chapter 11).

At step ``t`` with measured prefix ``x_{t-k:t-1}`` :class:`NMPC` solves the step problem of
:class:`~acmpc_lib.mpc.controller.ACMPC` *without linearising it*::

    min_{x_{t:t+L-1}, s, p, m}  sum_{s=t}^{t+L-1} sum_cost ||c (phi(x_{s-k:s}) - y)||^2
                                + J_{t+H}(z) + rho ||x_{t+H-1} - x*_{t+H-1}||^2
                                + w_1 1^T [s; p; m] + w_2 ||[s; p; m]||^2
    s.t.  c (phi_g(x_{s-k:s}) - y) <= s,  c (phi_h(x_{s-k:s}) - y) = p - m,  s, p, m >= 0

(``L = min(H, T - t)``; ``c`` the term scale, ``sqrt(weight)`` for costs). Every piece is the
one ACMPC uses: the stage cost (for the sliding task the squared second differences plus
``xi D_c(x_s)^2``), the *true* table inequality ``-D_c(x_s) <= 0`` and final equalities, the
same terminal cost-to-go ``J_{t+H}(z) = ||L z + l||^2 + g^T z + const`` (the very factor
ACMPC builds, including its PSD projection), the same tube term, the same exact L1 slack
penalty (while the constraints can be met the slacks are zero and the answer is that of the
hard-constrained problem) and, for an ``"exact"`` cost-to-go, the same separator equalities.
When ``t + H >= T`` the step solves the remaining problem with the final equalities and no
cost-to-go or tube (shrinking horizon, thesis Algorithm 4.1). The difference from ACMPC is
only that nothing is linearised: costs keep their full curvature (no Gauss-Newton), the
table stays the curved surface ``D_c(q) = 0`` in joint space.

Structure and warm start. :meth:`NMPC.setup` builds one CasADi ``nlpsol`` (IPOPT, exact
Hessian by algorithmic differentiation) per step *structure* (the same key as ACMPC's step
QPs: the horizon length ``L``, which term sits in which slot, terminal or not), with the
prefix, the term targets, the terminal factor, the tube target and the separator as
parameters; :meth:`NMPC.make_step` only sets parameters and solves. The initial guess is the
previous step's prediction shifted by one step (the plan fills the new last slot), the plan
itself at ``t = 0`` or after a gap; slacks start at the smallest feasible values. Only the
primal point is warm-started (IPOPT's multipliers start afresh), which is why the barrier
parameter starts small (:attr:`NMPCOptions.mu_init`).

Caps and fallback. IPOPT stops after :attr:`NMPCOptions.max_iter` iterations (default 100)
or :attr:`NMPCOptions.max_wall_time_s` seconds (default 1 s; set it to the control period,
0.01 s, to enforce real time and count the steps that miss it). If it does not report
success (``Solve_Succeeded`` or ``Solved_To_Acceptable_Level``) or returns non-finite
numbers, the step is answered by the
ACMPC step (the QP of the parent class), counted in ``stats.fallback_count`` and warned with
:class:`~acmpc_lib.errors.FallbackWarning`.

Nonlinear features need a symbolic (CasADi) twin: pass ``symbolic={term name: fn}`` with
``fn(w) -> phi(w)`` on the flattened window ``w`` (``((k_t+1) n,)`` CasADi ``SX``), e.g.
:func:`sliding_symbolic` for the sliding task. Affine features are taken from their constant
Jacobian automatically. Every feature is checked against the numpy feature at setup.

    from acmpc_lib.mpc.nmpc import NMPC, sliding_symbolic
    ctrl = NMPC(plan, ctg, MPCConfig(H=10), symbolic=sliding_symbolic(task_config))
    step = ctrl.make_step(t, prefix)     # step.x is x_t, same StepResult as ACMPC
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from acmpc_lib.errors import FallbackWarning, ProblemDefinitionError
from acmpc_lib.mpc.config import MPCConfig
from acmpc_lib.mpc.controller import ACMPC, StepResult
from acmpc_lib.mpc.cost_to_go import CostToGo
from acmpc_lib.solvers.plan import Plan

#: IPOPT return statuses accepted as a solution (anything else falls back to ACMPC).
SUCCESS_STATUSES = ("Solve_Succeeded", "Solved_To_Acceptable_Level")

SymbolicFeature = Callable[[Any], Any]


@dataclass(frozen=True)
class NMPCOptions:
    """How IPOPT solves each NMPC step.

    Attributes
    ----------
    max_iter: IPOPT iteration cap per step (``ipopt.max_iter``).
    max_wall_time_s: IPOPT wall-time cap per step [s] (``ipopt.max_wall_time``).
    tol: IPOPT's convergence tolerance (``ipopt.tol``, scaled KKT error).
    acceptable_tol: IPOPT's "acceptable" tolerance (``ipopt.acceptable_tol``).
    mu_init: initial barrier parameter (small: the warm start is already close).
    (IPOPT's ``bound_relax_factor`` is set to 0 so that the slacks stay ``>= 0`` exactly.)
    warm_start: start from the previous step's shifted prediction (``False``: the plan).
    ipopt_options: further ``ipopt.*`` options (without the prefix), override the above.
    """

    max_iter: int = 100
    max_wall_time_s: float = 1.0
    tol: float = 1e-10
    acceptable_tol: float = 1e-6
    mu_init: float = 1e-6
    warm_start: bool = True
    ipopt_options: Mapping[str, Any] | None = None

    def __post_init__(self) -> None:
        if isinstance(self.max_iter, bool) or int(self.max_iter) != self.max_iter \
                or self.max_iter < 0:
            raise ProblemDefinitionError(f"max_iter must be an integer >= 0, got "
                                         f"{self.max_iter}.", term="max_iter",
                                         hint="e.g. 100 (0 lets IPOPT only evaluate the start).")
        for name in ("max_wall_time_s", "tol", "acceptable_tol", "mu_init"):
            val = getattr(self, name)
            if not (np.isfinite(val) and val > 0):
                raise ProblemDefinitionError(f"{name} must be a finite positive number, got "
                                             f"{val}.", term=name)

    def solver_options(self) -> dict[str, Any]:
        """The ``nlpsol`` options dict (IPOPT silent, caps, tolerances)."""
        ip = {"max_iter": int(self.max_iter), "max_wall_time": float(self.max_wall_time_s),
              "tol": float(self.tol), "acceptable_tol": float(self.acceptable_tol),
              "mu_init": float(self.mu_init), "print_level": 0, "sb": "yes",
              # the slacks' bound s >= 0 must hold exactly: a relaxed bound lets the exact
              # L1 penalty w_1 s turn negative and the objective drop below the true cost
              "bound_relax_factor": 0.0}
        ip.update(dict(self.ipopt_options or {}))
        opts: dict[str, Any] = {"print_time": False, "error_on_fail": False}
        opts.update({f"ipopt.{k}": v for k, v in ip.items()})
        return opts


# ------------------------------------------------------------------ symbolic features
def sliding_symbolic(task_config: Any) -> dict[str, SymbolicFeature]:
    """CasADi twins of the sliding task's nonlinear features (:func:`~acmpc_lib.tasks.
    sliding.table_task`): ``"pull_to_table"`` ``D_c(x_s)`` and ``"table"`` ``-D_c(x_s)`` [m].

    ``D_c(q)`` is the contact point's last coordinate (up) minus the table's height. On the
    exact two-link arm ``D_c(q) = -l_1 cos(q_1) - l_2 cos(q_1 + q_2) - table_height``; on a
    :class:`~acmpc_lib.arm.pinocchio_arm.PinocchioArm` the contact point comes from
    :func:`casadi_contact_point` (its URDF's chain of placements and revolute joints).
    ``task_config`` is a :class:`~acmpc_lib.tasks.sliding.TaskConfig`.
    """
    arm, y0 = task_config.arm, float(task_config.table_height)
    casadi_height(arm, ca.SX.sym("q", int(arm.n)))  # refuse an arm without a twin now

    def dist(w: Any) -> Any:
        return casadi_height(arm, w) - y0

    return {"pull_to_table": dist, "table": lambda w: -dist(w)}


def two_link_height(l1: float, l2: float, q: Any) -> Any:
    """The two-link arm's end-effector height ``-l_1 cos(q_1) - l_2 cos(q_1 + q_2)`` [m]
    (CasADi or numpy ``q``)."""
    cos = ca.cos if isinstance(q, ca.SX | ca.MX | ca.DM) else np.cos
    return -l1 * cos(q[0]) - l2 * cos(q[0] + q[1])  # two-link only


def casadi_height(arm: Any, q: Any) -> Any:
    """The contact point's height [m] (its last coordinate, up) as a CasADi expression of
    ``q`` ``(n,)``: the closed form on a :class:`~acmpc_lib.arm.robot.TwoLinkArm`, the URDF's
    chain (:func:`casadi_contact_point`) on a
    :class:`~acmpc_lib.arm.pinocchio_arm.PinocchioArm`; any other model is refused."""
    from acmpc_lib.arm.pinocchio_arm import PinocchioArm
    from acmpc_lib.arm.robot import TwoLinkArm

    if isinstance(arm, TwoLinkArm):
        return two_link_height(float(arm.params.l1), float(arm.params.l2), q)  # two-link only
    if isinstance(arm, PinocchioArm):
        return casadi_contact_point(arm, q)[-1]
    raise ProblemDefinitionError(
        f"nonlinear MPC needs a CasADi twin of {arm!r}'s kinematics; the course has them "
        "for TwoLinkArm and PinocchioArm.", term="nmpc",
        hint="use acmpc_h<H> (any arm model), or pass symbolic= yourself.")


def _axis_rotation(axis: np.ndarray, angle: Any) -> Any:
    """Rodrigues: the rotation by ``angle`` about the unit ``axis`` (CasADi, 3x3)."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    K = ca.DM([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return ca.DM.eye(3) + ca.sin(angle) * K + (1 - ca.cos(angle)) * (K @ K)


def casadi_contact_point(arm: Any, q: Any) -> Any:
    """The contact point ``p(q)`` [m] of a :class:`~acmpc_lib.arm.pinocchio_arm.PinocchioArm`
    as a CasADi expression of ``q`` ``(n,)``, in the arm's contact coordinates (``arm.axes``,
    ``(dim,)``): the world placement of every joint composed from the URDF's placements
    (``model.jointPlacements``) and each revolute joint's rotation about its axis, then the
    contact frame's placement on its joint. The same chain ``forwardKinematics`` walks; the
    two agree to round-off (``tests/mpc/test_nmpc.py``)."""
    model = arm.model
    axes = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0),
            "JointModelRZ": (0.0, 0.0, 1.0)}
    R: dict[int, Any] = {0: ca.DM.eye(3)}
    t: dict[int, Any] = {0: ca.DM.zeros(3)}
    for j in range(1, model.njoints):
        joint, parent, M = model.joints[j], model.parents[j], model.jointPlacements[j]
        name = joint.shortname()
        axis = axes[name] if name in axes else np.asarray(joint.extract().axis, float)
        Rp = R[parent] @ ca.DM(M.rotation)
        t[j] = t[parent] + R[parent] @ ca.DM(M.translation)
        R[j] = Rp @ _axis_rotation(np.asarray(axis), q[joint.idx_q])
    frame = model.frames[arm.frame_id]
    p = t[frame.parentJoint] + R[frame.parentJoint] @ ca.DM(frame.placement.translation)
    return ca.vertcat(*[p[int(i)] for i in arm.axes])


# ------------------------------------------------------------------ one NLP structure
@dataclass
class _NLP:
    """One compiled step structure: the solver, its sizes and its parameter layout."""

    solver: Any
    parts: Any  # casadi Function (y, p) -> cost parts
    viol: Any  # casadi Function (y, p) -> largest constraint violation of x (slacks ignored)
    g: Any  # casadi Function (y, p) -> the softened constraints' left-hand sides
    part_names: list[str]
    n_x: int
    n_y: int
    n_g: int
    n_p: int
    lbg: np.ndarray
    ubg: np.ndarray
    lbx: np.ndarray


class NMPC(ACMPC):
    """Nonlinear MPC: ACMPC's step problem solved without linearisation (module docstring).

    Same interface as :class:`~acmpc_lib.mpc.controller.ACMPC` (``setup()``, ``reset()``,
    ``make_step(t, prefix) -> StepResult``, ``stats``), so the robot adapter
    :class:`~acmpc_lib.controllers.acmpc_controller.ACMPCController` and forward shooting use
    it unchanged. ``config`` poses the problem (``H``, ``rho``, slack weights) and configures
    the fallback QP; ``options`` the IPOPT solve.

    Parameters
    ----------
    plan, cost_to_go, config, **overrides: as for :class:`ACMPC`.
    options: :class:`NMPCOptions` (caps, tolerances, warm start).
    symbolic: ``{term name: fn}`` CasADi twins of the nonlinear features (see
        :func:`sliding_symbolic`).
    """

    def __init__(self, plan: Plan, cost_to_go: CostToGo, config: MPCConfig | None = None,
                 *, options: NMPCOptions | None = None,
                 symbolic: Mapping[str, SymbolicFeature] | None = None,
                 **overrides: Any) -> None:
        super().__init__(plan, cost_to_go, config, **overrides)
        self.options = NMPCOptions() if options is None else options
        self.symbolic = dict(symbolic or {})
        for term in self.problem.terms:
            if not term.feature.linear and term.name not in self.symbolic:
                raise ProblemDefinitionError(
                    f"the feature of term '{term.name}' is nonlinear and has no CasADi twin.",
                    term=term.name,
                    hint="pass symbolic={name: fn} with fn(window SX) -> value, e.g. "
                         "symbolic=sliding_symbolic(task_config) for the sliding task.")

    # ------------------------------------------------------------------ setup
    def setup(self) -> NMPC:
        """ACMPC's setup (fallback QPs, terminal factors), then one NLP per step structure."""
        if self._is_setup:
            return self
        super().setup()
        self._features = [self._casadi_feature(td) for td in self._terms]
        self._nlps: dict[tuple, _NLP] = {}
        for sp_ in self._steps:
            key = sp_.structure.key
            if key not in self._nlps:
                self._nlps[key] = self._build_nlp(sp_)
        return self

    def _casadi_feature(self, td) -> Any:
        """A CasADi ``Function`` ``w -> phi(w)`` for one term, checked against numpy."""
        f, n = td.term.feature, self.n
        nw = (f.order + 1) * n
        w = ca.SX.sym("w", nw)
        if f.linear:
            zero = np.zeros((1, f.order + 1, n))
            J0 = np.asarray(f.jacobian(zero)[0], float).reshape(f.dim, nw)
            c0 = np.asarray(f.value(zero)[0], float).reshape(f.dim)
            expr = ca.mtimes(ca.DM(J0), w) + ca.DM(c0)
        else:
            expr = ca.vertcat(self.symbolic[td.term.name](w))
        if expr.shape != (f.dim, 1):
            raise ProblemDefinitionError(
                f"the CasADi twin returns shape {expr.shape}, the feature has dimension "
                f"{f.dim}.", term=td.term.name, hint="return one entry per feature row.")
        fun = ca.Function(f"phi_{td.term.name}", [w], [expr])
        # the twin must be the same function: compare at the plan's windows and nearby
        rows = td.times[:, None] + (self.k - f.order) + np.arange(f.order + 1)[None, :]
        W = self._ext_plan[rows]
        rng = np.random.default_rng(0)
        for windows in (W, W + 0.1 * rng.standard_normal(W.shape)):
            ref = np.asarray(f.value(windows), float)
            got = np.asarray(fun.map(len(windows))(windows.reshape(len(windows), -1).T)).T
            err = float(np.max(np.abs(got - ref), initial=0.0))
            if not err <= 1e-9 * (1.0 + float(np.max(np.abs(ref), initial=0.0))):
                raise ProblemDefinitionError(
                    f"the CasADi twin differs from the feature by {err:.2e}.",
                    term=td.term.name,
                    hint="the symbolic function must compute exactly the feature's value.")
        return fun

    def _build_nlp(self, sp_) -> _NLP:
        """Build the IPOPT solver of one step structure (called once per key in setup)."""
        k, n, L, t = self.k, self.n, sp_.L, sp_.t
        cfg = self.config
        X = ca.SX.sym("x", L * n)
        pre = ca.SX.sym("prefix", k * n)
        ext = [pre[j * n:(j + 1) * n] for j in range(k)] + \
              [X[j * n:(j + 1) * n] for j in range(L)]
        params = [pre]
        parts: dict[str, Any] = {}
        ineq, eq = [], []
        for i, idx in sp_.term_slices:
            td = self._terms[i]
            f = td.term.feature
            s = td.times[idx]
            rows = (s - t)[:, None] + (k - f.order) + np.arange(f.order + 1)[None, :]
            y = ca.SX.sym(f"y_{td.term.name}", len(idx) * f.dim)
            params.append(y)
            res = []
            for g, r in enumerate(rows):
                w = ca.vertcat(*[ext[j] for j in r])
                res.append(td.scale * (self._features[i](w) - y[g * f.dim:(g + 1) * f.dim]))
            res = ca.vertcat(*res)
            if td.kind == "cost":
                parts[td.term.name] = parts.get(td.term.name, 0) + ca.sumsqr(res)
            elif td.kind == "ineq":
                ineq.append(res)
            else:
                eq.append(res)
        if not sp_.shrinking:
            kn = k * n
            z = ca.vertcat(*[ext[j] for j in range(L, L + k)])
            Lm = ca.SX.sym("L", kn, kn)
            lv, gv, c0 = ca.SX.sym("l", kn), ca.SX.sym("g", kn), ca.SX.sym("const")
            xs = ca.SX.sym("tube_target", n)
            params += [ca.vec(Lm), lv, gv, c0, xs]
            parts["cost_to_go"] = ca.sumsqr(ca.mtimes(Lm, z) + lv) + ca.dot(gv, z) + c0
            parts["tube"] = float(cfg.rho) * ca.sumsqr(ext[k + L - 1] - xs)
            m_sep = sp_.structure.key[-1]
            if m_sep:
                A = ca.SX.sym("A", m_sep, kn)
                b = ca.SX.sym("b", m_sep)
                params += [ca.vec(A), b]
                eq.append(ca.mtimes(A, z) - b)
        G = ca.vertcat(*ineq) if ineq else ca.SX(0, 1)
        Hq = ca.vertcat(*eq) if eq else ca.SX(0, 1)
        mg, mh = G.shape[0], Hq.shape[0]
        S = ca.SX.sym("s", mg)
        Pp, Mm = ca.SX.sym("p", mh), ca.SX.sym("m", mh)
        slack = ca.vertcat(S, Pp, Mm)
        parts["slack_penalty"] = (self.slack_weight * ca.sum1(slack)
                                  + float(cfg.slack_quadratic) * ca.sumsqr(slack))
        names = list(parts)
        f_obj = sum(parts[nm] for nm in names)
        y_all = ca.vertcat(X, slack)
        p_all = ca.vertcat(*params)
        cons = ca.vertcat(G - S, Hq - Pp + Mm)
        solver = ca.nlpsol(f"nmpc_L{L}", "ipopt", {"x": y_all, "p": p_all, "f": f_obj,
                                                   "g": cons},
                           self.options.solver_options())
        part_fun = ca.Function("parts", [y_all, p_all], [ca.vertcat(*[parts[nm]
                                                                       for nm in names])])
        g_fun = ca.Function("g", [y_all, p_all], [cons])
        viol = ca.vertcat(ca.fmax(G, 0), ca.fabs(Hq))
        viol_fun = ca.Function("viol", [y_all, p_all],
                               [ca.mmax(viol) if viol.shape[0] else ca.SX(0)])
        n_y = L * n + mg + 2 * mh
        lbx = np.concatenate([np.full(L * n, -np.inf), np.zeros(mg + 2 * mh)])
        return _NLP(solver, part_fun, viol_fun, g_fun, names, L * n, n_y, mg + mh, p_all.shape[0],
                    np.concatenate([np.full(mg, -np.inf), np.zeros(mh)]), np.zeros(mg + mh),
                    lbx)

    # ------------------------------------------------------------------ parameters
    def _parameters(self, t: int, prefix: np.ndarray) -> np.ndarray:
        """The parameter vector of step ``t`` (prefix, targets, terminal, tube, separator)."""
        sp_ = self._steps[t]
        vals = [prefix.ravel()]
        for i, idx in sp_.term_slices:
            vals.append(self._terms[i].targets[idx].ravel())
        if not sp_.shrinking:
            tau = t + self.H
            term = self._terminal[tau]
            vals += [term.L.ravel(order="F"), term.l, term.g, np.array([term.const]),
                     self.plan.x[t + sp_.L - 1]]
            if sp_.structure.key[-1]:
                A, b = self._separator(tau)
                vals += [A.ravel(order="F"), b]
        return np.concatenate([np.asarray(v, float).ravel() for v in vals])

    def _guess(self, t: int, L: int) -> np.ndarray:
        """Initial ``x_{t:t+L-1}``: the previous prediction shifted, the plan elsewhere."""
        x0 = self.plan.x[t:t + L].copy()
        if self.options.warm_start and self._prev is not None and self._prev[0] == t - 1:
            shifted = self._prev[1][1:]
            m = min(len(shifted), L)
            x0[:m] = shifted[:m]
        return x0

    # ------------------------------------------------------------------ evaluation
    def step_cost_parts(self, t: int, prefix: np.ndarray, x: np.ndarray,
                        slack: np.ndarray | None = None) -> dict[str, float]:
        """The nonlinear step objective of step ``t`` at ``x (L, n)``, split into its parts.

        Keys: the cost terms (e.g. ``"acceleration"``, ``"pull_to_table"``), ``"cost_to_go"``
        and ``"tube"`` (not when shrinking), ``"slack_penalty"``, plus ``"total"`` and
        ``"violation"`` (largest violation of the true constraints at ``x`` [their units],
        slacks not counted). ``slack`` defaults to the smallest slacks that make ``x``
        feasible. Use it to score an ACMPC answer on the true problem.
        """
        self.setup()
        prefix = self._check_step(t, prefix)
        sp_ = self._steps[int(t)]
        nlp = self._nlps[sp_.structure.key]
        p = self._parameters(int(t), prefix)
        x = np.asarray(x, float).reshape(-1)
        if x.size != nlp.n_x:
            raise ProblemDefinitionError(f"x has {x.size} entries, step {t} has {nlp.n_x}.",
                                         term="x", time_step=int(t),
                                         hint="pass x_{t:t+L-1} with L = min(H, T - t).")
        if slack is None:
            slack = self._min_slack(nlp, x, p)
        y = np.concatenate([x, np.asarray(slack, float).ravel()])
        vals = np.asarray(nlp.parts(y, p)).ravel()
        out = {nm: float(v) for nm, v in zip(nlp.part_names, vals, strict=True)}
        out["total"] = float(np.sum(vals))
        out["violation"] = float(nlp.viol(y, p))
        return out

    def _min_slack(self, nlp: _NLP, x: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Smallest slacks with which ``x`` satisfies the softened constraints."""
        zero = np.concatenate([x, np.zeros(nlp.n_y - nlp.n_x)])
        gval = np.asarray(nlp.g(zero, p)).ravel() if nlp.n_g else np.zeros(0)
        mg = int(np.sum(np.isinf(nlp.lbg)))
        s = np.maximum(gval[:mg], 0.0)
        h = gval[mg:]
        return np.concatenate([s, np.maximum(h, 0.0), np.maximum(-h, 0.0)])

    # ------------------------------------------------------------------ one step
    def make_step(self, t: int, prefix: np.ndarray) -> StepResult:
        """Solve step ``t`` of the nonlinear problem from the prefix ``x_{t-k:t-1}``.

        Returns a :class:`StepResult` (``x`` is ``x_t``). On an IPOPT failure the ACMPC
        step answers instead, counted (``used_fallback``) and warned (FallbackWarning).
        """
        t_start = time.perf_counter()
        self.setup()
        prefix = self._check_step(t, prefix)
        t = int(t)
        if t == 0:
            self._prev = None
        sp_ = self._steps[t]
        nlp = self._nlps[sp_.structure.key]
        p = self._parameters(t, prefix)
        x0 = self._guess(t, sp_.L).ravel()
        y0 = np.concatenate([x0, self._min_slack(nlp, x0, p)])
        out = nlp.solver(x0=y0, p=p, lbx=nlp.lbx, lbg=nlp.lbg, ubg=nlp.ubg)
        st = nlp.solver.stats()
        status = str(st.get("return_status", "unknown"))
        iters = int(st.get("iter_count", 0))
        solve_time = float(st.get("t_wall_total", time.perf_counter() - t_start))
        y = np.asarray(out["x"], float).ravel()
        ok = status in SUCCESS_STATUSES and bool(np.all(np.isfinite(y)))
        if ok:
            pred = y[:nlp.n_x].reshape(sp_.L, self.n)
            result = StepResult(t, pred[0].copy(), pred, status, iters, 1, solve_time, 0.0,
                                False, float(np.max(y[nlp.n_x:], initial=0.0)),
                                float(out["f"]), sp_.shrinking)
        else:
            qp = ACMPC.make_step(self, t, prefix)
            self._records.pop()  # re-recorded below as this controller's (fallback) step
            warnings.warn(f"NMPC step t={t}: IPOPT returned '{status}' after {iters} "
                          f"iterations; the ACMPC step answers instead (fallback "
                          f"{self._fallbacks() + 1} of this run).", FallbackWarning,
                          stacklevel=2)
            result = StepResult(t, qp.x.copy(), qp.prediction, f"fallback (ACMPC step) after "
                                f"IPOPT status '{status}'", iters, 1,
                                solve_time + qp.solve_time_s, 0.0, True, qp.slack_max,
                                qp.objective, sp_.shrinking)
        self._prev = (t, result.prediction)
        result.step_time_s = time.perf_counter() - t_start
        self._records.append(result)
        return result

    def _fallbacks(self) -> int:
        return int(sum(r.used_fallback for r in self._records))
