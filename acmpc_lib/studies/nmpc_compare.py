"""ACMPC against nonlinear MPC in the closed loop (chapter 11).

    cmp = compare_controllers(scenarios=(2, 3), horizons=(1, 2, 5, 10, 50), seeds=8)
    cmp.rows            # one ComparisonRow per (scenario, family, H)
    cmp.markdown()      # the table

Families (each one controller name per horizon, run by :func:`~acmpc_lib.studies.scenarios.
run_scenario` on the same planned task and the same noise seeds):

* ``"acmpc"``: ``acmpc_h<H>``, the step QP on the direct Clarabel back-end (fast path);
* ``"acmpc_cvxpy"``: the same QP through cvxpy (the teaching path; same answers, slower);
* ``"acmpc_exact"``: ``acmpc_exact_h<H>``, the equality-constrained cost-to-go;
* ``"nmpc"``: ``nmpc_h<H>``, the same step problem solved without linearisation (IPOPT).

:func:`explain_step` (or a :class:`StepExplainer` for many steps) takes one measured
prefix and shows where the two steps differ: both answers scored on the true (nonlinear)
step problem, part by part, with the true table violation of each, and the table distance
ACMPC's linearised constraint saw.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from acmpc_lib.errors import ProblemDefinitionError
from acmpc_lib.mpc import ACMPC, CompiledSteps, MPCConfig
from acmpc_lib.mpc.nmpc import NMPC, NMPCOptions, sliding_symbolic
from acmpc_lib.studies.scenarios import (
    ClosedLoopResult,
    PlannedTask,
    planned_task,
    run_scenario,
    scenario_config,
)

FAMILIES = ("acmpc", "acmpc_cvxpy", "acmpc_exact", "nmpc")
_NAME = {"acmpc": "acmpc_h{H}", "acmpc_cvxpy": "acmpc_h{H}", "acmpc_exact": "acmpc_exact_h{H}",
         "nmpc": "nmpc_h{H}"}


@dataclass(frozen=True)
class ComparisonRow:
    """One controller at one horizon in one scenario, over the seeds.

    Attributes
    ----------
    scenario, family, H: which runs (see the module docstring for the families).
    seeds: number of seeds.
    cost_mean, cost_std: closed-loop cost (5.5) of the measured trajectory.
    eta_c_mean, eta_c_std: compliance ``eta_c = 1 / t_b`` [1/s] (finite values only).
    penetration_max_m: largest table penetration of the end-effector centre over all
        seeds and RK4 substeps [m] (0 when it never went below the table).
    force_mean_n, force_max_n: mean (over seeds) of the mean / of the largest contact force
        during the planned sliding phase [N].
    fallbacks: steps answered by a fallback, summed over the seeds.
    step_median_ms, step_p99_ms: wall time of one control step (the controller's
        ``make_step``, torque included) over all steps of all seeds [ms].
    """

    scenario: int
    family: str
    H: int
    seeds: int
    cost_mean: float
    cost_std: float
    eta_c_mean: float
    eta_c_std: float
    penetration_max_m: float
    force_mean_n: float
    force_max_n: float
    fallbacks: int
    step_median_ms: float
    step_p99_ms: float

    def as_dict(self) -> dict[str, Any]:
        from dataclasses import asdict

        return asdict(self)


@dataclass
class Comparison:
    """All rows, and the runs behind them: ``runs[(scenario, family, H)]`` (one per seed)."""

    rows: list[ComparisonRow]
    runs: dict[tuple[int, str, int], list[ClosedLoopResult]] = field(repr=False)
    planned: PlannedTask = field(repr=False)
    period_ms: float = 10.0

    def row(self, scenario: int, family: str, H: int) -> ComparisonRow:
        for r in self.rows:
            if (r.scenario, r.family, r.H) == (scenario, family, H):
                return r
        raise ProblemDefinitionError(f"no row for scenario {scenario}, {family}, H = {H}.",
                                     term="row", hint="see Comparison.rows")

    def markdown(self) -> str:
        """The comparison table in Markdown (one line per scenario, family and H)."""
        head = ("| scen. | controller | H | cost (mean ± std) | eta_c [1/s] | max penetration "
                "[mm] | force mean / max [N] | fallbacks | step median / p99 [ms] |\n"
                "|---|---|---|---|---|---|---|---|---|\n")
        lines = []
        for r in self.rows:
            lines.append(
                f"| {r.scenario} | {r.family} | {r.H} | {r.cost_mean:.5f} ± {r.cost_std:.5f} "
                f"| {r.eta_c_mean:.2f} | {1e3 * r.penetration_max_m:.2f} "
                f"| {r.force_mean_n:.0f} / {r.force_max_n:.0f} | {r.fallbacks} "
                f"| {r.step_median_ms:.2f} / {r.step_p99_ms:.2f} |")
        return head + "\n".join(lines)


def _finite_mean_std(vals: Iterable[float]) -> tuple[float, float]:
    v = np.asarray(list(vals), float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return float("nan"), float("nan")
    return float(np.mean(v)), float(np.std(v))


def compare_controllers(scenarios: Sequence[int] = (2, 3),
                        horizons: Sequence[int] = (1, 2, 5, 10, 50), seeds: int = 8, *,
                        families: Sequence[str] = FAMILIES, seed: int = 0,
                        n_jobs: int = 1, **overrides: Any) -> Comparison:
    """Run every family at every horizon in every scenario for ``seeds`` seeds.

    ``overrides`` go to :func:`~acmpc_lib.studies.scenarios.scenario_config` (e.g.
    ``noise_sigma``). ``n_jobs = 1`` (default) keeps the step times free of competing
    processes.
    """
    unknown = [f for f in families if f not in FAMILIES]
    if unknown:
        raise ProblemDefinitionError(f"unknown families {unknown}.", term="families",
                                     hint=f"choose from {FAMILIES}.")
    rows: list[ComparisonRow] = []
    runs: dict[tuple[int, str, int], list[ClosedLoopResult]] = {}
    planned = None
    compiled = CompiledSteps.default()  # the cvxpy family's steps, compiled once for all
    for sc in scenarios:
        base = scenario_config(sc, **overrides)
        for fam in families:
            # the families' back-ends are fixed here, whatever the scenarios' default
            cfg = replace(base, backend="cvxpy" if fam == "acmpc_cvxpy" else "clarabel")
            names = {_NAME[fam].format(H=int(H)): int(H) for H in horizons}
            if planned is None or float(planned.task.config.xi) != float(cfg.xi):
                planned = planned_task(cfg.xi)  # one plan for every scenario and family
            res = run_scenario(sc, names, cfg, seed=seed, seeds=seeds, n_jobs=n_jobs,
                               planned=planned, compiled=compiled)
            for name, H in names.items():
                rs, ms = res.runs[name], res.metrics[name]
                runs[(sc, fam, H)] = rs
                steps = np.concatenate([r.step_time_s for r in rs])
                cost = _finite_mean_std(m.cost for m in ms)
                eta = _finite_mean_std(m.eta_c for m in ms)
                pen = max(max(0.0, -float(np.min(r.gap_fine))) for r in rs)
                rows.append(ComparisonRow(
                    sc, fam, H, len(rs), *cost, *eta, pen,
                    _finite_mean_std(m.contact_force_mean for m in ms)[0],
                    _finite_mean_std(m.contact_force_max for m in ms)[0],
                    int(sum(m.fallbacks for m in ms)), 1e3 * float(np.median(steps)),
                    1e3 * float(np.percentile(steps, 99))))
    assert planned is not None
    return Comparison(rows, runs, planned, 1e3 * planned.task.config.tau)


# --------------------------------------------------------------------------- one step
@dataclass
class StepExplanation:
    """ACMPC's and NMPC's answers to one prefix, both scored on the true step problem.

    ``x_acmpc``, ``x_nmpc``: ``(L, n)`` predictions [rad]; ``parts_acmpc``, ``parts_nmpc``:
    :meth:`NMPC.step_cost_parts` of each (cost terms, cost-to-go, tube, slack penalty,
    ``"total"``, ``"violation"``: largest true constraint violation [m for the table]);
    ``table_acmpc``, ``table_nmpc``: ``(L,)`` true table distance ``D_c`` of each predicted
    configuration [m]; ``linearised_table_acmpc``: ``(L,)`` the distance ACMPC's QP saw (the
    table linearised at the plan) at its own answer [m].
    """

    t: int
    H: int
    x_acmpc: np.ndarray
    x_nmpc: np.ndarray
    parts_acmpc: dict[str, float]
    parts_nmpc: dict[str, float]
    table_acmpc: np.ndarray
    table_nmpc: np.ndarray
    linearised_table_acmpc: np.ndarray

    @property
    def step_difference(self) -> float:
        """``max |x_t^NMPC - x_t^ACMPC|`` [rad] (the applied step only)."""
        return float(np.max(np.abs(self.x_nmpc[0] - self.x_acmpc[0])))


def measured_prefix(result: ClosedLoopResult, t: int) -> np.ndarray:
    """The prefix the seam builds at step ``t``: the measured positions at ``t-1`` and ``t``
    (at ``t = 0`` the rest prefix ``[q_0; q_0]``), ``(2, n)`` [rad]."""
    q = result.q
    return np.stack([q[0], q[0]]) if t == 0 else np.stack([q[t - 1], q[t]])


class StepExplainer:
    """ACMPC and NMPC of one horizon, built once, answering the same prefixes side by side.

    ``explainer(t, prefix) -> StepExplanation``; both controllers are reset per call, so each
    answer is that of a fresh step (NMPC warm-started from the plan).
    """

    def __init__(self, planned: PlannedTask, H: int, *, rho: float = 1.0,
                 options: NMPCOptions | None = None) -> None:
        cfg = MPCConfig(H=int(H), rho=rho, backend="clarabel")
        self.planned, self.H = planned, int(H)
        self.acmpc = ACMPC(planned.plan, planned.cost_to_go, cfg).setup()
        self.nmpc = NMPC(planned.plan, planned.cost_to_go, cfg, options=options,
                         symbolic=sliding_symbolic(planned.task.config)).setup()

    def __call__(self, t: int, prefix: np.ndarray) -> StepExplanation:
        self.acmpc.reset()
        self.nmpc.reset()
        a, b = self.acmpc.make_step(t, prefix), self.nmpc.make_step(t, prefix)
        tc = self.planned.task.config
        arm, plan = tc.arm, self.planned.plan
        L = a.prediction.shape[0]
        xs = plan.x[t:t + L]
        dist = np.asarray(arm.table_distance(xs, tc.table_height), float)
        grad = np.asarray(arm.table_distance_jacobian(xs), float)
        lin = dist + np.einsum("ij,ij->i", grad, a.prediction - xs)
        return StepExplanation(
            int(t), self.H, a.prediction, b.prediction,
            self.nmpc.step_cost_parts(t, prefix, a.prediction),
            self.nmpc.step_cost_parts(t, prefix, b.prediction),
            np.asarray(arm.table_distance(a.prediction, tc.table_height), float),
            np.asarray(arm.table_distance(b.prediction, tc.table_height), float), lin)


def explain_step(planned: PlannedTask, H: int, t: int, prefix: np.ndarray, *,
                 rho: float = 1.0, options: NMPCOptions | None = None) -> StepExplanation:
    """Solve step ``t`` from ``prefix`` with ACMPC and NMPC and score both on the true step."""
    return StepExplainer(planned, H, rho=rho, options=options)(t, prefix)
