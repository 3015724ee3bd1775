"""The approximate constrained MPC controller (thesis 4.1, Algorithm 4.1, 4.3).

At step ``t`` with measured prefix ``x_{t-k:t-1}`` the controller solves

    min_{x_{t:t+H-1}}  sum_{s=t}^{t+H-1} f_s(x_{s-k:s}) + J_{t+H}(x_{t+H-k:t+H-1})
                       + rho ||x*_{t+H-1} - x_{t+H-1}||^2
    s.t.  g_s(x_{s-k:s}) <= 0,  h_s(x_{s-k:s}) = 0      (s = t .. t+H-1)

as one QP: costs enter through their Gauss-Newton model (residuals linearized), the
inequalities and equalities linearized, all about the plan (default) or the previous
step's shifted prediction. The inequalities are softened with slacks and an exact L1
penalty so the QP stays feasible even when the measured state already violates them.
When ``t + H >= T`` the step solves the remaining problem ``x_{t:T-1}`` with the final
constraints and no cost-to-go or tube (shrinking horizon). ``H = 1`` is the approximate
constrained LQR, ``H = T`` complete replanning, through the same class.

Workspaces: ``setup()`` builds, per step ``t``, the step's structure and a persistent solver
(:mod:`acmpc_lib.mpc.backends`) owned by this controller alone, from the plan's own data;
with ``linearization="plan"`` only the prefix-dependent vectors change per step (an affine
map of the prefix extracted at set-up). Nothing is shared between controllers or kept at
module level, so the same run gives the same bits whatever ran before.

Fallback: if the solver gives no usable answer (a non-optimal status, an exception, a NaN or
inf answer) the controller returns the cost-to-go policy ``x_t = -E_t^{-1} (C_t^T z + e_t)``
(``z`` the prefix), rolled forward over the horizon for the prediction, and counts it
(``stats.fallback_count``). If even the policy is unavailable (singular ``E_t``) the plan's
``x*_t`` is returned. If a later SQP iteration fails, the last good iterate is kept (also
counted). Each kind warns once per controller with :class:`~acmpc_lib.errors.FallbackWarning`.

The controller knows nothing of robots: it returns configurations ``x_t``; a robot-aware
wrapper turns them into torques.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import os
import time
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from acmpc_lib.errors import (
    CompiledStoreWarning,
    ExtraCostFallbackWarning,
    FallbackWarning,
    NotPositiveDefiniteError,
    ProblemDefinitionError,
)
from acmpc_lib.komo.problem import KOMOProblem
from acmpc_lib.komo.terms import Term, TermKind
from acmpc_lib.mpc.backends import (
    ClarabelWorkspace,
    CvxpyStep,
    CvxpyWorkspace,
    DaqpWorkspace,
    QpsolversWorkspace,
    RawSolution,
    default_solver_options,
)
from acmpc_lib.mpc.config import MPCConfig
from acmpc_lib.mpc.cost_to_go import CostToGo
from acmpc_lib.mpc.step_qp import BlockLayout, BlockValues, StepQP, StepStructure
from acmpc_lib.mpc.store import ENV as STORE_ENV
from acmpc_lib.mpc.store import CompiledStore, default_directory, default_read_only
from acmpc_lib.solvers.plan import Plan

_KIND = {TermKind.COST: "cost", TermKind.INEQ: "ineq", TermKind.EQ: "eq"}


# ---------------------------------------------------------------------- results
@dataclass
class StepResult:
    """The answer of one :meth:`ACMPC.make_step`.

    Attributes
    ----------
    t: time step.
    x: ``(n,)`` the configuration ``x_t`` to realise next.
    prediction: ``(L, n)`` predicted ``x_{t:t+L-1}`` (``L = min(H, T - t)``).
    status: the solver's status (or ``"fallback: ..."``).
    iterations: solver iterations summed over the SQP iterations (``None`` if unknown).
    sqp_iterations: QPs solved in this step.
    solve_time_s: wall time inside the solver calls [s].
    step_time_s: wall time of the whole step, assembly included [s].
    used_fallback: ``True`` when the cost-to-go policy replaced the QP answer.
    slack_max: largest inequality slack (``> 0``: a linearized inequality had to give).
    objective: the step QP's model objective at the answer (``nan`` on fallback).
    shrinking: ``True`` when the step solved the remaining problem (``t + H >= T``).
    fallback_kind: ``None``, or which fallback answered: ``"policy"`` (cost-to-go policy),
        ``"plan"`` (the plan's ``x*``) or ``"sqp"`` (a later SQP iteration failed and the
        last good iterate was kept). Each kind warns once per controller
        (:class:`~acmpc_lib.errors.FallbackWarning`) and is always counted.
    """

    t: int
    x: np.ndarray
    prediction: np.ndarray
    status: str
    iterations: int | None
    sqp_iterations: int
    solve_time_s: float
    step_time_s: float
    used_fallback: bool
    slack_max: float
    objective: float
    shrinking: bool
    fallback_kind: str | None = None


@dataclass
class MPCStats:
    """Per-step records of a controller since its last :meth:`ACMPC.reset`.

    Arrays have one entry per step taken; ``iterations`` is ``nan`` where unknown.
    """

    t: np.ndarray
    status: list[str]
    iterations: np.ndarray
    solve_time_s: np.ndarray
    step_time_s: np.ndarray
    used_fallback: np.ndarray
    slack_max: np.ndarray
    fallback_count: int

    def summary(self) -> dict[str, Any]:
        """Plain-dict summary: medians/p99 of the times [s], fallbacks, worst slack."""
        st = self.step_time_s
        return {"steps": len(self.t), "fallback_count": self.fallback_count,
                "median_step_time_s": float(np.median(st)) if len(st) else float("nan"),
                "p99_step_time_s": float(np.percentile(st, 99)) if len(st) else float("nan"),
                "max_slack": float(np.max(self.slack_max, initial=0.0))}


def _term_scale(term: Term) -> float:
    return float(np.sqrt(term.weight)) if term.kind is TermKind.COST else float(term.weight)


def _const_jacobian(term: Term, n: int) -> np.ndarray | None:
    f = term.feature
    if not f.linear:
        return None
    return _term_scale(term) * f.jacobian(np.zeros((1, f.order + 1, n)))[0]


def problem_signature(problem: KOMOProblem) -> str:
    """A hash of everything that fixes the *structure* of the step QPs of ``problem``.

    Sizes, each term's name, kind, order, dimension, time steps and, for linear features,
    the (scaled) constant Jacobian that the cvxpy problem embeds. Values that change per
    step (targets, linearizations, nonlinear weights) are not part of it, so e.g. the task
    with another pull-to-table weight shares the cached problems.
    """
    h = hashlib.sha1(f"{problem.T},{problem.k},{problem.n}".encode())
    for term in problem.terms:
        f = term.feature
        h.update(f"|{term.name},{term.kind.value},{f.order},{f.dim},{f.linear}".encode())
        h.update(np.asarray(term.times, dtype=np.int64).tobytes())
        jac = _const_jacobian(term, problem.n)
        if jac is not None:
            h.update(np.ascontiguousarray(jac).tobytes())
    return h.hexdigest()


# ---------------------------------------------------------------------- offline data
@dataclass
class _TermData:
    """One term, precomputed at setup: sorted times, plan linearization at every time."""

    term: Term
    kind: str
    times: np.ndarray  # sorted
    order_idx: np.ndarray  # into term.times
    scale: float
    targets: np.ndarray  # (len, d), sorted like times
    const_jac: np.ndarray | None
    J_plan: np.ndarray  # (len, d, (kt+1) n)
    c0_plan: np.ndarray  # (len, d)


@dataclass
class _StepPlan:
    """What step ``t`` needs that does not depend on the measurement."""

    t: int
    L: int
    shrinking: bool
    structure: StepStructure
    term_slices: list[tuple[int, np.ndarray]]  # (term index, index into sorted times)
    plan_values: list[BlockValues] | None  # term blocks linearized at the plan (pre-fold)


@dataclass
class _Terminal:
    """Cost-to-go ``J(z) = ||L z + l||^2 + g^T z + const``, ``L`` padded to ``(k n, k n)``.

    Padding with zero rows keeps the Parameter shapes fixed while the rank of ``V_t`` may
    change from step to step (a PSD-singular ``V_t`` is allowed).
    """

    L: np.ndarray
    l: np.ndarray
    g: np.ndarray
    const: float


def _terminal(ctg: CostToGo, t: int) -> tuple[_Terminal, float | None]:
    """The padded factor of ``J_t``; projects an indefinite ``V_t`` onto the PSD cone.

    Returns the factor and, when ``V_t`` had to be projected (its negative eigenvalues set
    to zero so the step QP stays convex), the most negative eigenvalue; else ``None``.
    """
    kn = ctg.k * ctg.n
    projected = None
    try:
        fac = ctg.factor(t)
    except NotPositiveDefiniteError:
        fac = ctg.factor(t, project=True)
        projected = float(ctg.eigvals(t)[0])
    L_f, l_f, g, const = fac.L, fac.l, np.asarray(fac.g, float), float(fac.const)
    L = np.zeros((kn, kn))
    l_vec = np.zeros(kn)
    L[:L_f.shape[0]] = L_f
    l_vec[:L_f.shape[0]] = l_f
    return _Terminal(L, l_vec, g, const), projected


@dataclass
class SharedTail:
    """The shrinking tail steps of controllers that differ only in their horizon ``H``.

    A step with ``t + H >= T`` solves the whole remaining problem without cost-to-go or tube,
    so it is the same QP for every ``H >= T - t``: the first controller builds step ``t``'s
    structure, plan values and solver workspace, and the others reuse them (a sweep over
    ``H = 1 .. 50`` builds 50 tail steps instead of 1275). Owned by the caller, who passes the
    same object to each controller (``shooting_sweep`` makes one per sweep); used by one
    thread at a time. Only controllers with ``linearization="plan"`` and one SQP iteration
    take part: their workspaces see nothing but the step's own data, so sharing changes no
    result. ``steps[t]``: the step plan, workspace, ``u_0`` and ``U`` of step ``t``.
    """

    plan: Plan | None = None
    cost_to_go: CostToGo | None = None
    #: the owners' configuration with H = 1
    config: MPCConfig | None = None
    steps: dict[int, tuple] = field(default_factory=dict)

    def joins(self, plan: Plan, cost_to_go: CostToGo, config: MPCConfig) -> bool:
        """Whether a controller with these inputs uses the shared steps (the first one to
        join sets the owners; a controller with other inputs is an error)."""
        if config.linearization != "plan" or config.sqp_iterations != 1:
            return False
        base = dataclasses.replace(config, H=1)
        if self.plan is None:
            self.plan, self.cost_to_go, self.config = plan, cost_to_go, base
        elif self.plan is not plan or self.cost_to_go is not cost_to_go or self.config != base:
            raise ProblemDefinitionError(
                "this SharedTail belongs to controllers with another plan, cost-to-go or "
                "configuration (apart from H).", term="shared_tail",
                hint="use one SharedTail per (plan, cost-to-go, configuration without H).")
        return True


@dataclass
class CompiledSteps:
    """The compiled cvxpy problems of the step QPs, shared by the controllers that pass it.

    Compiling one step structure (:class:`~acmpc_lib.mpc.backends.CvxpyStep` and cvxpy's
    ``get_problem_data``, :class:`~acmpc_lib.mpc.backends.CompiledMaps`) takes 20-100 ms, and
    a controller of the two-link task has 11-50 distinct structures. What is compiled
    depends on the structure (its key: the problem's signature, the step length ``L``, which
    terms sit in which slot, whether the step shrinks, the separator's size) and the
    student's ``extra_cost`` function, nothing else: not ``H`` as such, not the plan's
    numbers, not the seed. So controllers of one problem (other horizons, tube weights,
    seeds, cost-to-go modes with the same structure) can compile each structure once.

    Owned by the caller, who passes the same object to each controller
    (``ACMPC(..., compiled=cache)``); used by one thread at a time. Each controller still
    builds its own workspaces (its own Clarabel solver, its own numbers) from the shared
    maps, so sharing changes no result (``tests/mpc/test_compiled_steps.py``). The shared
    :class:`~acmpc_lib.mpc.backends.CvxpyStep`'s Parameters hold whatever a controller wrote
    last: set them before ``solve_reference``. ``problems[(structure key, extra_cost)]``;
    ``structures[structure key]``: the step structures themselves, built once for all the
    controllers (a scenario's horizons share their shrinking tails' structures).

    ``directory``: also keep the compiled maps in this folder
    (:class:`~acmpc_lib.mpc.store.CompiledStore`, which states when a file is used), so that
    other processes (a study's parallel jobs, the next notebook kernel, the next CLI call)
    read them instead of compiling again; steps with an ``extra_cost`` are compiled in every
    process. ``store.counts`` says how many were read, compiled and written. ``also_read``:
    folders only read, after ``directory`` (:class:`~acmpc_lib.mpc.store.CompiledStore`). A
    copy sent to a worker process keeps the folders and starts with no problems of its own.
    """

    problems: dict[tuple, Any] = field(default_factory=dict)
    #: the step structures by key (immutable, like the compiled problems: the controllers
    #: of one problem share them, a controller of another H its shrinking tail's)
    structures: dict[tuple, StepStructure] = field(default_factory=dict, repr=False)
    directory: str | os.PathLike | None = None
    also_read: tuple[str | os.PathLike, ...] = ()
    store: CompiledStore | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        if self.directory is not None:
            self.store = CompiledStore(self.directory, tuple(self.also_read))
            self.directory, self.also_read = self.store.directory, self.store.also_read

    def fresh(self) -> CompiledSteps:
        """An empty :class:`CompiledSteps` on the same folders (for another process)."""
        return CompiledSteps(directory=self.directory, also_read=self.also_read)

    @classmethod
    def default(cls) -> CompiledSteps:
        """What a study uses when its caller passes no ``compiled``: one on
        :func:`~acmpc_lib.mpc.store.default_directory` (also reading
        :func:`~acmpc_lib.mpc.store.default_read_only`), or one in memory only when that is
        switched off (``ACMPC_COMPILED_DIR=""``) or cannot be written (then a
        :class:`~acmpc_lib.errors.CompiledStoreWarning` says so). A controller built
        directly (``ACMPC(...)``) never uses a folder unless it is given one."""
        directory = default_directory()
        if directory is None:
            return cls()
        try:
            return cls(directory=directory, also_read=default_read_only())
        except ProblemDefinitionError as exc:
            warnings.warn(CompiledStoreWarning(
                f"{exc.bare_message} The compiled steps stay in this process; set "
                f"{STORE_ENV} to a folder you can write, or to '' to use none."), stacklevel=2)
            return cls()

    @staticmethod
    def checked(value: Any) -> CompiledSteps | None:
        """``value`` if it is ``None`` or a :class:`CompiledSteps` (a ``compiled=``
        argument); anything else is a :class:`ProblemDefinitionError`."""
        if value is not None and not isinstance(value, CompiledSteps):
            raise ProblemDefinitionError(
                f"compiled must be a CompiledSteps, got {type(value).__name__}.",
                term="compiled", hint="compiled=CompiledSteps(), one per problem and process.")
        return value

    def step(self, structure: StepStructure, extra_cost: Any, t: int) -> Any:
        """The compiled problem of ``structure`` with ``extra_cost`` (built on first use;
        ``t``: the first step that needs it, for the messages of a bad ``extra_cost``)."""
        key = (structure.key, extra_cost)
        step = self.problems.get(key)
        if step is None:
            step = self.problems[key] = CvxpyStep(structure, extra_cost, t)
            if extra_cost is None:
                step.store = self.store
        return step


# ---------------------------------------------------------------------- controller
class ACMPC:
    """Approximate constrained MPC built from a plan and its cost-to-go.

    Lifecycle (like do-mpc): ``ctrl = ACMPC(plan, ctg, MPCConfig(H=10))``,
    ``ctrl.setup()`` (precomputes every step's structure, the plan linearizations and one
    solver workspace per step; also called by the first ``make_step``), then
    ``ctrl.make_step(t, prefix)`` for ``t = 0 .. T-1``.

    Parameters
    ----------
    plan: the offline solution (problem, ``x*``, multipliers).
    cost_to_go: the quadratic cost-to-go of ``plan`` (any mode; ``"exact"`` adds the
        separator constraints ``A z = b``).
    config: an :class:`MPCConfig`; keyword ``overrides`` replace its fields (or build one:
        ``ACMPC(plan, ctg, H=5, rho=1.0)``).
    shared_tail: a :class:`SharedTail` shared with controllers that differ only in ``H``.
    compiled: a :class:`CompiledSteps` shared with other controllers of the same problem
        (cvxpy back-end only: each step structure is compiled once for all of them).
    """

    def __init__(self, plan: Plan, cost_to_go: CostToGo, config: MPCConfig | None = None,
                 *, shared_tail: SharedTail | None = None,
                 compiled: CompiledSteps | None = None, **overrides: Any) -> None:
        if config is None:
            if "H" not in overrides:
                raise ProblemDefinitionError("no horizon given.", term="H",
                                             hint="pass MPCConfig(H=...) or H=...")
            config = MPCConfig(**overrides)
        elif not isinstance(config, MPCConfig):
            raise ProblemDefinitionError(
                f"config must be an MPCConfig, got {type(config).__name__}.", term="config",
                hint="ACMPC(plan, cost_to_go, MPCConfig(H=5)) or ACMPC(plan, cost_to_go, H=5).")
        elif overrides:
            config = dataclasses.replace(config, **overrides)
        if not isinstance(plan, Plan):
            raise ProblemDefinitionError(
                f"plan must be a Plan (from acmpc_lib.solvers.solve), got "
                f"{type(plan).__name__}.", term="plan", hint="plan = solve(problem, 'sqp').")
        if not isinstance(cost_to_go, CostToGo):
            raise ProblemDefinitionError(
                f"cost_to_go must be a CostToGo, got {type(cost_to_go).__name__}.",
                term="cost_to_go", hint="cost_to_go = build_cost_to_go(problem, plan).")
        problem = plan.problem
        self.plan, self.cost_to_go, self.config, self.problem = plan, cost_to_go, config, problem
        if shared_tail is not None and not isinstance(shared_tail, SharedTail):
            raise ProblemDefinitionError(
                f"shared_tail must be a SharedTail, got {type(shared_tail).__name__}.",
                term="shared_tail", hint="shared_tail=SharedTail(), one per sweep.")
        self._compiled = CompiledSteps.checked(compiled) or CompiledSteps()
        self._shared = (shared_tail if shared_tail is not None
                        and shared_tail.joins(plan, cost_to_go, config) else None)
        self.T, self.k, self.n = problem.T, problem.k, problem.n
        if config.H > self.T:
            raise ProblemDefinitionError(
                f"the horizon H={config.H} is longer than the task (T={self.T}).", term="H",
                hint=f"use H <= T = {self.T}; H = T is already complete replanning.")
        ctg = cost_to_go
        if ctg.k != self.k or ctg.n != self.n or ctg.T != self.T:
            raise ProblemDefinitionError(
                f"the cost-to-go (T={ctg.T}, k={ctg.k}, n={ctg.n}) does not belong to the "
                f"plan's problem (T={self.T}, k={self.k}, n={self.n}).", term="cost_to_go",
                hint="build the cost-to-go from this plan.")
        if plan.x.shape != (self.T, self.n):
            raise ProblemDefinitionError(f"plan.x has shape {plan.x.shape}, expected "
                                         f"({self.T}, {self.n}).", term="plan")
        self._is_setup = False
        self._prefix_shape = (self.k, self.n)
        self._warned: set[str] = set()
        self.reset()

    # ------------------------------------------------------------------ lifecycle
    def setup(self) -> ACMPC:
        """Precompute everything that does not depend on the measurement (idempotent)."""
        if self._is_setup:
            return self
        cfg, problem = self.config, self.problem
        self._ext_plan = problem.extended(self.plan.x)
        self._terms = [self._term_data(term) for term in problem.terms]
        ctg = self.cost_to_go
        self._terminal: dict[int, _Terminal] = {}
        #: time steps whose indefinite V_t was projected onto the PSD cone -> min eigenvalue
        self.projected_cost_to_go: dict[int, float] = {}
        for tau in range(min(self.H, self.T), self.T):  # the J_{t+H} a step can use
            self._terminal[tau], neg = _terminal(ctg, tau)
            if neg is not None:
                self.projected_cost_to_go[tau] = neg
        lam = np.asarray(self.plan.lam, dtype=float)
        self.slack_weight = (cfg.slack_weight if cfg.slack_weight is not None
                             else max(1e3, 10.0 * float(np.max(np.abs(lam), initial=0.0))))
        opts = dict(default_solver_options("clarabel" if cfg.backend != "qpsolvers"
                                           else cfg.solver, cfg.tolerance))
        opts.update(cfg.solver_options)
        self._solver_options = opts
        self._signature = problem_signature(problem)
        self._sqrt_rho = float(np.sqrt(cfg.rho))
        self._tube_J = (self._sqrt_rho * np.eye(self.n))[None]
        self._structures = self._compiled.structures
        shared = self._shared.steps if self._shared is not None else {}
        self._steps = [shared[t][0] if t + self.H >= self.T and t in shared
                       else self._step_plan(t) for t in range(self.T)]
        self._build_workspaces()
        self._is_setup = True
        return self

    def _build_workspaces(self) -> None:
        """One persistent solver workspace per step, built from the plan's own prefix.

        With ``linearization="plan"`` the matrices of step ``t`` never change and the
        prefix ``z = vec(x_{t-k:t-1})`` enters the step's vectors affinely: the map
        ``u(z) = u_0 + U z`` is extracted here (``u_0 = u(0)``, column ``i`` of ``U`` is
        ``u(e_i) - u(0)``), so :meth:`make_step` is one small matrix-vector product and a
        solver update. Each workspace is built from fixed data, so its answers never
        depend on what this or any other controller solved before.
        """
        k, n, kn = self.k, self.n, self.k * self.n
        self._affine = self.config.linearization == "plan"
        self._work, self._u0, self._U = [], [], []
        ext = self._ext_plan
        units = np.vstack([np.zeros(kn), np.eye(kn)]).reshape(kn + 1, k, n)
        shared = self._shared.steps if self._shared is not None else None
        for t, sp_ in enumerate(self._steps):
            if shared is not None and sp_.shrinking and t in shared:
                _, ws, u0, U = shared[t]
                self._work.append(ws)
                self._u0.append(u0)
                self._U.append(U)
                continue
            prefix = ext[t:t + k]
            term_values = (sp_.plan_values if sp_.plan_values is not None else
                           self._linearize(sp_, np.vstack([prefix, self.plan.x[t:t + sp_.L]])))
            # the values at the plan's prefix (the workspace is built there) and, for the
            # map, at z = 0 and at each unit vector e_i: one batch
            points = self._values_many(sp_, term_values, np.concatenate(
                [prefix[None], units]) if self._affine else prefix[None])
            ws = self._workspace(t, sp_.structure, *points[0])
            self._work.append(ws)
            if self._affine:  # u at z = 0 and at each unit vector e_i, in one call
                rows = ws.vectors(points[1:])
                u0 = rows[0]
                U = np.zeros((len(u0), kn))
                fin = np.isfinite(u0)  # infinite bounds do not depend on the prefix
                U[fin] = (rows[1:, fin] - u0[fin]).T
                self._u0.append(u0)
                self._U.append(U)
                if shared is not None and sp_.shrinking:
                    shared[t] = (sp_, ws, u0, U)

    def _workspace(self, t: int, structure: StepStructure, values: list[BlockValues],
                   q_lin: np.ndarray, extra: float):
        cfg = self.config
        args = (values, q_lin, extra, self.slack_weight, cfg.slack_quadratic,
                self._solver_options)
        if cfg.backend == "cvxpy":
            return CvxpyWorkspace(self._compiled.step(structure, cfg.extra_cost, t), *args)
        if cfg.backend == "clarabel":
            return ClarabelWorkspace(structure, *args)
        if cfg.solver == "daqp":
            return DaqpWorkspace(structure, *args)
        return QpsolversWorkspace(structure, *args, solver=cfg.solver)

    def reset(self) -> None:
        """Forget the step history and the previous prediction (statistics restart)."""
        self._prev: tuple[int, np.ndarray] | None = None
        self._records: list[StepResult] = []

    @property
    def H(self) -> int:
        return self.config.H

    @property
    def stats(self) -> MPCStats:
        """Per-step arrays (status, iterations, times, fallback flags, slacks)."""
        rec = self._records
        return MPCStats(
            t=np.array([r.t for r in rec], dtype=int),
            status=[r.status for r in rec],
            iterations=np.array([np.nan if r.iterations is None else r.iterations
                                 for r in rec], dtype=float),
            solve_time_s=np.array([r.solve_time_s for r in rec]),
            step_time_s=np.array([r.step_time_s for r in rec]),
            used_fallback=np.array([r.used_fallback for r in rec], dtype=bool),
            slack_max=np.array([r.slack_max for r in rec]),
            fallback_count=int(sum(r.used_fallback for r in rec)))

    # ------------------------------------------------------------------ offline pieces
    def _term_data(self, term: Term) -> _TermData:
        f, k = term.feature, self.k
        order_idx = np.argsort(term.times, kind="stable")
        times = np.asarray(term.times, dtype=int)[order_idx]
        targets = term.targets()[order_idx]
        scale = _term_scale(term)
        rows = times[:, None] + (k - f.order) + np.arange(f.order + 1)[None, :]
        windows = self._ext_plan[rows]  # (m, kt+1, n)
        J = scale * f.jacobian(windows)
        c0 = scale * (f.value(windows) - targets) - np.einsum(
            "mdw,mw->md", J, windows.reshape(len(times), -1))
        return _TermData(term, _KIND[term.kind], times, order_idx, scale, targets,
                         _const_jacobian(term, self.n), J, c0)

    def _step_plan(self, t: int) -> _StepPlan:
        H, T = self.H, self.T
        L = min(H, T - t)
        shrinking = t + H >= T
        slices, key_parts = [], []
        for i, td in enumerate(self._terms):
            lo, hi = np.searchsorted(td.times, [t, t + L])
            if hi > lo:
                idx = np.arange(lo, hi)
                slices.append((i, idx))
                key_parts.append((i, (td.times[idx] - t).tobytes()))
        m_sep = 0
        if not shrinking and self.cost_to_go.mode == "exact":
            m_sep = self._separator(t + H)[0].shape[0]
        key = (self._signature, L, shrinking, tuple(key_parts), m_sep)
        structure = self._structures.get(key)
        if structure is None:
            structure = self._build_structure(key, t, L, shrinking, slices, m_sep)
            self._structures[key] = structure
        plan_values = None
        if self.config.linearization == "plan":
            plan_values = [BlockValues(self._terms[i].J_plan[idx], self._terms[i].c0_plan[idx])
                           for i, idx in slices]
        return _StepPlan(t, L, shrinking, structure, slices, plan_values)

    def _build_structure(self, key: tuple, t: int, L: int, shrinking: bool,
                         slices: list[tuple[int, np.ndarray]], m_sep: int) -> StepStructure:
        k, n = self.k, self.n
        blocks = []
        for i, idx in slices:
            td = self._terms[i]
            kt = td.term.feature.order
            s = td.times[idx]
            rows = (s - t)[:, None] + (k - kt) + np.arange(kt + 1)[None, :]
            blocks.append(BlockLayout(td.term.name, td.kind, rows, td.term.feature.dim,
                                      td.const_jac, s))
        terminal_rows = None
        if not shrinking:
            terminal_rows = np.arange(L, L + k)
            none = np.array([-1])
            blocks.append(BlockLayout("cost_to_go", "cost", terminal_rows[None, :], k * n,
                                      None, none))
            blocks.append(BlockLayout("tube", "cost", np.array([[k + L - 1]]), n, None, none))
            if m_sep:
                blocks.append(BlockLayout("separator", "eq", terminal_rows[None, :], m_sep,
                                          None, none))
        return StepStructure(key, blocks, k=k, n=n, L=L, terminal_rows=terminal_rows)

    def _separator(self, tau: int) -> tuple[np.ndarray, np.ndarray]:
        """The exact-mode constraint ``A z = b`` on the separator of ``J_tau``."""
        A, b = self.cost_to_go.separator_constraint(tau)
        return (np.asarray(A, float).reshape(-1, self.k * self.n),
                np.asarray(b, float).ravel())

    # ------------------------------------------------------------------ one step
    def _check_step(self, t: int, prefix: np.ndarray) -> np.ndarray:
        if (type(t) is int and 0 <= t < self.T and type(prefix) is np.ndarray
                and prefix.shape == self._prefix_shape and prefix.dtype == np.float64
                and all(map(math.isfinite, prefix.ravel().tolist()))):
            # the common case, checked cheaply (a few entries: Python's isfinite on each
            # costs a fifth of numpy's isfinite().all() call)
            return prefix
        if isinstance(t, bool) or not isinstance(t, int | np.integer) or not 0 <= t < self.T:
            raise ProblemDefinitionError(f"the step must be an integer in [0, {self.T - 1}], "
                                         f"got {t!r} ({type(t).__name__}).", term="t",
                                         hint="t = 0 .. T-1, a whole number (not a string).")
        try:
            prefix = np.asarray(prefix, dtype=float)
        except (TypeError, ValueError):
            raise ProblemDefinitionError(
                f"the prefix must be an array of numbers, got {type(prefix).__name__}.",
                term="prefix", time_step=int(t), hint="pass the last k measured "
                "configurations x_{t-k:t-1} as a (k, n) float array.") from None
        if prefix.shape == (self.k * self.n,):
            prefix = prefix.reshape(self.k, self.n)
        if prefix.shape != (self.k, self.n):
            raise ProblemDefinitionError(
                f"the prefix has shape {prefix.shape}, expected (k, n) = ({self.k}, {self.n}).",
                term="prefix", time_step=int(t),
                hint="pass the last k measured configurations x_{t-k:t-1}, oldest first.")
        if not np.all(np.isfinite(prefix)):
            raise ProblemDefinitionError("the prefix contains NaN or inf.", term="prefix",
                                         time_step=int(t),
                                         hint="check the state estimate / measurement.")
        return prefix

    def _linearize(self, sp_: _StepPlan, ext_lin: np.ndarray) -> list[BlockValues]:
        """Term blocks linearized about the extended trajectory ``ext_lin (k+L, n)``."""
        out = []
        for (i, idx), blk in zip(sp_.term_slices, sp_.structure.blocks, strict=False):
            td = self._terms[i]
            f = td.term.feature
            W = ext_lin[blk.ext_rows]  # (m, kt+1, n)
            J = td.scale * f.jacobian(W)
            c0 = td.scale * (f.value(W) - td.targets[idx]) - np.einsum(
                "mdw,mw->md", J, W.reshape(len(idx), -1))
            out.append(BlockValues(J, c0))
        return out

    def _values(self, sp_: _StepPlan, term_values: list[BlockValues], prefix: np.ndarray
                ) -> tuple[list[BlockValues], np.ndarray, float]:
        """Fold the prefix into the offsets, append terminal blocks; q_lin and constant."""
        return self._values_many(sp_, term_values, prefix[None])[0]

    def _values_many(self, sp_: _StepPlan, term_values: list[BlockValues],
                     prefixes: np.ndarray) -> list[tuple[list[BlockValues], np.ndarray, float]]:
        """:meth:`_values` at each prefix of ``prefixes`` ``(N, k, n)``, the folds done for
        all of them at once (set-up evaluates a step at ``k n + 1`` prefixes for its map)."""
        k, n, L, t = self.k, self.n, sp_.L, sp_.t
        N = len(prefixes)
        ext_pre = np.zeros((N, k + L, n))
        ext_pre[:, :k] = prefixes
        st = sp_.structure
        blocks, groups = st.blocks, st.prefix_groups
        folded = [self._fold(groups[i], blocks[i].ext_rows, val, ext_pre)
                  for i, val in enumerate(term_values)]
        q_lin = np.zeros(L * n)
        extra = np.zeros(N)
        if not sp_.shrinking:
            tau = t + self.H
            term = self._terminal[tau]
            i = len(folded)
            folded.append(self._fold(groups[i], blocks[i].ext_rows,
                                     BlockValues(term.L[None], term.l[None]), ext_pre))
            gz = term.g.reshape(k, n)
            for j, r in enumerate(st.terminal_rows):
                if r >= k:
                    q_lin[(r - k) * n:(r - k + 1) * n] += gz[j]
                else:
                    extra += prefixes[:, r] @ gz[j]
            extra += term.const
            folded.append((self._tube_J, (-self._sqrt_rho * self.plan.x[t + L - 1])[None]))
            if len(blocks) > len(folded):
                A, b = self._separator(tau)
                i = len(folded)
                folded.append(self._fold(groups[i], blocks[i].ext_rows,
                                         BlockValues(A[None], -b[None]), ext_pre))
        # (a block's c is (m, d) when no row reaches into the prefix: the same at every point)
        return [([BlockValues(J, c[j] if c.ndim == 3 else c) for J, c in folded], q_lin.copy(),
                 float(extra[j])) for j in range(N)]

    @staticmethod
    def _fold(groups: np.ndarray, rows: np.ndarray, val: BlockValues,
              ext_pre: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Move the prefix columns of ``J`` into ``c`` at each of ``N`` points (``ext_pre``
        ``(N, k + L, n)``: a prefix, then zeros); ``(J, c (N, m, d))``, or ``val``'s own
        ``(J, c)`` when no row group reaches into the prefix.

        ``groups``: the row groups whose window ``rows`` reaches into the prefix.
        """
        N = len(ext_pre)
        if groups.size == 0:
            return val.J, val.c
        c = np.repeat(val.c[None], N, axis=0)
        W = ext_pre[:, rows[groups]].reshape(N, groups.size, -1)
        c[:, groups] += np.einsum("mdw,Nmw->Nmd", val.J[groups], W)
        return val.J, c

    def _initial_ext(self, sp_: _StepPlan, prefix: np.ndarray) -> np.ndarray | None:
        """Linearization point for "previous": shifted prediction, plan for new slots."""
        t, L, k = sp_.t, sp_.L, self.k
        ext = np.empty((k + L, self.n))
        ext[:k] = prefix
        ext[k:] = self.plan.x[t:t + L]
        if self._prev is not None and self._prev[0] == t - 1:
            shifted = self._prev[1][1:]
            m = min(len(shifted), L)
            ext[k:k + m] = shifted[:m]
        return ext

    def step_qp(self, t: int, prefix: np.ndarray,
                linearization_point: np.ndarray | None = None) -> StepQP:
        """The QP of step ``t`` (as the direct back-ends see it), without solving it.

        ``linearization_point``: optional ``(L, n)`` trajectory to linearize about
        (default: the configured one, i.e. the plan or the shifted previous prediction).
        """
        self.setup()
        prefix = self._check_step(t, prefix)
        structure, values, q_lin, extra = self._prepare(t, prefix, linearization_point)
        parts = structure.assemble(values, q_lin, extra, self.slack_weight,
                                   self.config.slack_quadratic)
        return structure.step_qp(parts)

    def _prepare(self, t: int, prefix: np.ndarray, lin: np.ndarray | None):
        sp_ = self._steps[t]
        if lin is not None:
            ext = np.vstack([prefix, np.asarray(lin, float).reshape(sp_.L, self.n)])
            term_values = self._linearize(sp_, ext)
        elif sp_.plan_values is not None:
            term_values = sp_.plan_values
        else:
            term_values = self._linearize(sp_, self._initial_ext(sp_, prefix))
        values, q_lin, extra = self._values(sp_, term_values, prefix)
        return sp_.structure, values, q_lin, extra

    def make_step(self, t: int, prefix: np.ndarray) -> StepResult:
        """Solve step ``t`` from the measured prefix ``x_{t-k:t-1}`` (``(k, n)``).

        Returns a :class:`StepResult` whose ``x`` is ``x_t``. Never raises on a solver
        failure (an exception, a non-optimal status or a non-finite answer): the documented
        fallback answers instead, is counted and warns once per kind
        (:class:`~acmpc_lib.errors.FallbackWarning`).
        """
        t_start = time.perf_counter()
        if not self._is_setup:
            self.setup()
        prefix = self._check_step(t, prefix)
        t = int(t)
        if t == 0:
            self._prev = None
        sp_ = self._steps[t]
        cfg = self.config
        nx = sp_.L * self.n
        if self._affine and cfg.sqp_iterations == 1:  # one QP from the prefix map
            raw = self._solve_mapped(t, prefix)
            it, solve_time, iters, status = 1, raw.solve_time_s, raw.iterations, raw.status
            failed = not raw.success
            sol = None if failed else (raw.y[:nx].reshape(sp_.L, self.n), raw)
        else:
            it, solve_time, iters, status, sol, failed = self._iterate(t, prefix)
        kind = None
        if sol is not None:
            pred, good = sol
            slack = good.y[nx:]
            if failed:
                kind = "sqp"
                status = (f"fallback (last good SQP iterate {it - 1}) after solver status "
                          f"'{status}' in iteration {it}")
            # (the largest slack by Python's max: a step has a few dozen slacks, where numpy's
            # reduction costs more in its call than in its work)
            result = StepResult(t, pred[0].copy(), pred, status, iters, it, solve_time, 0.0,
                                failed, max(slack.tolist(), default=0.0),
                                good.objective, sp_.shrinking, kind)
        else:
            pred, why = self._fallback(t, prefix, sp_.L)
            kind = "policy" if why == "cost-to-go policy" else "plan"
            result = StepResult(t, pred[0].copy(), pred, f"fallback ({why}) after solver "
                                f"status '{status}'", iters, it, solve_time, 0.0, True,
                                0.0, float("nan"), sp_.shrinking, kind)
        if kind is not None:
            self._warn(kind, t, status)
        self._prev = (t, result.prediction)
        result.step_time_s = time.perf_counter() - t_start
        self._records.append(result)
        return result

    def _solve_mapped(self, t: int, prefix: np.ndarray) -> RawSolution:
        """Step ``t``'s QP at the plan's linearization, its vectors ``u = u_0 + U z`` from the
        prefix map (``z``: the prefix, flattened)."""
        return self._work[t].solve_vector(self._U[t].dot(prefix.ravel()) + self._u0[t])

    def _iterate(self, t: int, prefix: np.ndarray
                 ) -> tuple[int, float, int | None, str, tuple | None, bool]:
        """The SQP iterations of step ``t``: ``(iterations, solver time [s], solver
        iterations, last status, (prediction, raw) of the last good iterate or None,
        whether an iteration failed)``."""
        sp_, ws, cfg = self._steps[t], self._work[t], self.config
        nx = sp_.L * self.n
        solve_time, iters, status, sol, failed, lin = 0.0, 0, "", None, False, None
        it = 0
        for it in range(1, cfg.sqp_iterations + 1):  # noqa: B007
            if it == 1 and self._affine:
                raw = self._solve_mapped(t, prefix)
            else:
                _, values, q_lin, extra = self._prepare(t, prefix, lin)
                raw = ws.solve_full(values, q_lin, extra)
            solve_time += raw.solve_time_s
            iters = None if (iters is None or raw.iterations is None) else iters + raw.iterations
            status = raw.status
            if not raw.success:
                failed = True
                break
            x_new = raw.y[:nx].reshape(sp_.L, self.n)
            change = np.inf if sol is None else float(np.max(np.abs(x_new - sol[0])))
            sol = (x_new, raw)
            lin = x_new
            if change < cfg.sqp_tolerance:
                break
        return it, solve_time, iters, status, sol, failed

    _FALLBACK_TEXT = {
        "policy": "the solver gave no usable answer; the cost-to-go policy answered",
        "plan": "the solver gave no usable answer and the cost-to-go policy is unavailable; "
                "the plan's x*_t answered",
        "sqp": "a later SQP iteration failed; the last good iterate answered",
    }

    def _warn(self, kind: str, t: int, status: str) -> None:
        """Warn once per controller and fallback kind (every fallback is counted)."""
        if kind in self._warned:
            return
        self._warned.add(kind)
        cfg = self.config
        user = cfg.extra_cost is not None
        cls = ExtraCostFallbackWarning if user else FallbackWarning
        warnings.warn(cls(
            f"ACMPC (H={cfg.H}, backend={cfg.backend}"
            + (f"/{cfg.solver}" if cfg.backend == "qpsolvers" else "")
            + f") at time step t={t}: {self._FALLBACK_TEXT[kind]} (solver status: {status}). "
            + ("The step carries your extra_cost: check its weights and scale (a term that "
               "swamps the task's unit-scale cost leaves the solver without an answer). "
               if user else "")
            + f"Counted in stats.fallback_count; further '{kind}' fallbacks of this controller "
            "are counted without another warning.", kind=kind, time_step=t, status=status),
            stacklevel=3)

    def _fallback(self, t: int, prefix: np.ndarray, L: int) -> tuple[np.ndarray, str]:
        """Cost-to-go policy rolled over the horizon; the plan if the policy fails."""
        z = prefix.copy()
        out = np.empty((L, self.n))
        try:
            for j in range(L):
                x = self.cost_to_go.policy(t + j, z)
                if not np.all(np.isfinite(x)):
                    raise np.linalg.LinAlgError("non-finite policy")
                out[j] = x
                z = np.vstack([z[1:], x[None]])
            return out, "cost-to-go policy"
        except (np.linalg.LinAlgError, IndexError, ValueError):
            return self.plan.x[t:t + L].copy(), "plan"

