"""Offline solvers: KKT residuals, agreement of SQP and AL, the 1D example vs a linear solve."""

from __future__ import annotations

import numpy as np
import pytest

from acmpc_lib.errors import ACMPCError, SolverError
from acmpc_lib.komo import (
    KOMOProblem,
    PointFeature,
    acceleration,
    cost,
    equality,
    inequality,
    position,
    velocity,
)
from acmpc_lib.solvers import kkt_residuals, solve, straight_line_guess
from acmpc_lib.tasks.oned import oned_problem

TOL = 1e-8


def _linear_kkt_solution(problem: KOMOProblem):
    """Brute-force: the equality-constrained least squares (5.1) as one KKT linear system."""
    x0 = np.zeros((problem.T, problem.n))
    ev = problem.evaluate(x0)  # everything is affine: r = Jr x + r0, h = Jh x + h0
    A, C = ev.Jr.toarray(), ev.Jh.toarray()
    N, m = A.shape[1], C.shape[0]
    K = np.block([[2 * A.T @ A, C.T], [C, np.zeros((m, m))]])
    sol = np.linalg.solve(K, np.concatenate([-2 * A.T @ ev.r, -ev.h]))
    return sol[:N].reshape(problem.T, problem.n), sol[N:]


def _disk_problem(T: int = 30) -> KOMOProblem:
    """Move a point from (0,0) to (2,0) at rest around a disk: an active nonlinear inequality."""
    c, R = np.array([1.0, 0.1]), 0.5
    disk = PointFeature(lambda q: (R**2 - ((q - c) ** 2).sum(1))[:, None],
                        lambda q: (-2 * (q - c))[:, None, :], n=2, dim=1,
                        hess=lambda q: np.broadcast_to(-2 * np.eye(2), (q.shape[0], 1, 2, 2)),
                        name="disk")
    return KOMOProblem(T, np.zeros((2, 2)), [
        cost("acceleration", acceleration(2), range(T)),
        inequality("obstacle", disk, range(T)),
        equality("final_position", position(2), T - 1, target=np.array([2.0, 0.0])),
        equality("final_velocity", velocity(2), T - 1),
    ])


@pytest.fixture(scope="module")
def disk_plans():
    p = _disk_problem()
    x0 = straight_line_guess(p, [2.0, 0.0])
    return p, solve(p, "sqp", x0), solve(p, "al", x0)


@pytest.mark.parametrize("method", ["sqp", "al"])
@pytest.mark.parametrize("k", [1, 2, 3])
def test_oned_matches_linear_kkt_solve(method, k):
    p = oned_problem(T=40, k=k)
    plan = solve(p, method)
    x_ref, kappa_ref = _linear_kkt_solution(p)
    assert plan.kkt.max <= TOL
    # the jerk Hessian is ill-conditioned (smallest eigenvalue ~ (pi/T)^6), so a KKT residual
    # of 1e-8 bounds the error in x less tightly for k = 3
    np.testing.assert_allclose(plan.x, x_ref, atol=1e-7 if k < 3 else 1e-6)
    np.testing.assert_allclose(plan.kappa, kappa_ref, rtol=1e-5, atol=1e-9)
    assert plan.cost == pytest.approx(p.cost(x_ref), rel=1e-6)
    # the plan's residuals are recomputed from scratch, not copied from the solver
    assert kkt_residuals(p, plan.x, plan.lam, plan.kappa).max <= TOL


def test_oned_solution_is_symmetric_and_monotone():
    plan = solve(oned_problem(T=50), "sqp")
    x = plan.x[:, 0]
    # rest-to-rest with zero-acceleration ends: x_{t} + x_{T-3-t} = 1 (point symmetry)
    np.testing.assert_allclose(x[:-2] + x[:-2][::-1], 1.0, atol=1e-7)
    assert np.all(np.diff(x) >= -1e-9)


@pytest.mark.parametrize("index", [1, 2])
def test_disk_problem_kkt(disk_plans, index):
    p, plan = disk_plans[0], disk_plans[index]
    kkt = kkt_residuals(p, plan.x, plan.lam, plan.kappa)
    assert kkt.stationarity <= TOL and kkt.primal <= TOL
    assert kkt.dual <= TOL and kkt.complementarity <= TOL
    assert np.all(plan.lam >= 0)
    assert plan.lam.max() > 1e-4  # the obstacle is really active
    assert plan.active_inequalities().sum() >= 1


def test_sqp_and_al_agree_on_disk_problem(disk_plans):
    _, sqp, al = disk_plans
    np.testing.assert_allclose(sqp.x, al.x, atol=1e-6)
    np.testing.assert_allclose(sqp.lam, al.lam, atol=1e-6 * sqp.lam.max())
    np.testing.assert_allclose(sqp.kappa, al.kappa, rtol=1e-5, atol=1e-8)
    assert sqp.cost == pytest.approx(al.cost, rel=1e-7)


def test_disk_plan_is_a_local_minimum(disk_plans):
    """Feasible perturbations along the active constraint do not lower the cost."""
    p, plan, _ = disk_plans
    rng = np.random.default_rng(1)
    for _ in range(20):
        x = plan.x + 1e-3 * rng.normal(size=plan.x.shape)
        x[-2:] = plan.x[-2:]  # keep the final equalities
        if p.constraint_violation(x) == 0.0:
            assert p.cost(x) >= plan.cost - 1e-12


def test_al_returns_penalties_and_sqp_does_not(disk_plans):
    _, sqp, al = disk_plans
    assert sqp.mu is None and sqp.nu is None
    assert al.mu > 0 and al.nu > 0
    assert al.log[-1]["mu"] == al.mu and al.log[-1]["nu"] == al.nu


def test_straight_line_guess_endpoints():
    p = _disk_problem(T=10)
    x0 = straight_line_guess(p, [2.0, 0.0])
    assert x0.shape == (10, 2)
    np.testing.assert_allclose(x0[-1], [2.0, 0.0])
    np.testing.assert_allclose(np.diff(x0, axis=0), [[0.2, 0.0]] * 9)


def test_multipliers_per_term(disk_plans):
    p, plan, _ = disk_plans
    lam = plan.multipliers("obstacle")
    assert lam.shape == (p.T, 1)
    assert plan.multipliers("final_position").shape == (1, 2)


def test_sqp_converges_quadratically_at_the_end(disk_plans):
    """The last SQP iterations use the exact (convexified) Hessian model."""
    _, sqp, _ = disk_plans
    models = [e.get("hessian", "") for e in sqp.log[:-1]]
    assert models[-1].startswith("exact")
    res = [e["stationarity"] for e in sqp.log]
    assert res[-1] < 1e-3 * res[-2] or res[-1] < 1e-12


@pytest.mark.parametrize("method", ["sqp", "al"])
@pytest.mark.parametrize("T", [30, 300, 1000, 3000])
def test_oned_reaches_the_closed_form(method, T):
    """Rest-to-rest with an acceleration penalty: the optimum is 12 / ((T-1) T (T+1)).

    The cost falls like T^-3 (4.4e-10 at T = 3000), so only a scaled convergence test
    reaches it; an absolute 1e-9 on the gradient stopped far above it (issue 17.2).
    """
    plan = solve(oned_problem(T=T), method)
    closed = 12.0 / ((T - 1) * T * (T + 1))
    assert plan.info["converged"] and plan.kkt.scaled_max <= 1e-9
    assert plan.cost == pytest.approx(closed, rel=1e-6)


def test_scaled_convergence_does_not_depend_on_the_cost_unit():
    """Multiplying every cost weight by 1e-4 changes the unit, not the optimum (AL)."""
    p = _disk_problem()
    c = 1e-4
    small = p.with_terms([t if t.kind.value != "cost" else
                          cost(t.name, t.feature, t.times, weight=c * t.weight)
                          for t in p.terms])
    x0 = straight_line_guess(p, [2.0, 0.0])
    ref, tiny = solve(p, "al", x0), solve(small, "al", x0)
    assert tiny.info["converged"] and tiny.kkt.scaled_max <= 1e-9
    np.testing.assert_allclose(tiny.x, ref.x, atol=1e-6)
    assert tiny.cost == pytest.approx(c * ref.cost, rel=1e-7)
    np.testing.assert_allclose(tiny.lam, c * ref.lam, atol=1e-5 * c * ref.lam.max())


@pytest.mark.parametrize("method,limit", [("sqp", {"max_iter": 2}), ("al", {"max_outer": 3})])
def test_unconverged_result_is_never_reported_converged(method, limit):
    p = _disk_problem()
    x0 = straight_line_guess(p, [2.0, 0.0])
    with pytest.raises(ACMPCError):  # did not reach tol (or cannot reduce the violation)
        solve(p, method, x0, **limit)
    plan = solve(p, method, x0, strict=False, **limit)
    assert plan.info["converged"] is False and plan.kkt.scaled_max > 1e-9


@pytest.mark.parametrize("method", ["sqp", "al"])
@pytest.mark.parametrize("tol", [0.0, 1e-16, 1.0, float("inf"), float("nan")])
def test_tolerance_outside_its_range_is_rejected(method, tol):
    with pytest.raises(SolverError, match="tol"):
        solve(oned_problem(T=10), method, tol=tol)


def test_long_horizon_sliding_task_sqp_and_al_agree():
    """T = 200: a long, weakly active sliding contact (multipliers ~1e-8). The three methods
    converge on the scaled criterion to the same plan (three methods, one optimum)."""
    from acmpc_lib.tasks.sliding import TaskConfig, initial_guesses, table_task

    config = TaskConfig(T=200)
    problem = table_task(config)
    x0 = initial_guesses(config)["straight_line"]
    sqp, al, al_sqp = (solve(problem, m, x0) for m in ("sqp", "al", "al_sqp"))
    for plan in (sqp, al, al_sqp):
        assert plan.info["converged"] and plan.kkt.scaled_max <= 1e-9
    assert al.cost == pytest.approx(sqp.cost, rel=1e-8)
    assert al_sqp.cost == pytest.approx(sqp.cost, rel=1e-10)
    np.testing.assert_allclose(al_sqp.x, sqp.x, atol=1e-6)
    np.testing.assert_allclose(al.x, sqp.x, atol=1e-5)
    np.testing.assert_allclose(al.multipliers("table"), sqp.multipliers("table"), atol=1e-6)
    np.testing.assert_allclose(al.kappa, sqp.kappa, rtol=1e-5, atol=1e-9)


@pytest.fixture(scope="module")
def stiff_sliding():
    """Task (5.5) at xi = 1e6: the pull-to-table weight is 1e6 times the smoothness weight
    (and as large as the AL's penalty_max); a feasible, badly scaled problem."""
    from acmpc_lib.tasks.sliding import TaskConfig, initial_guesses, table_task

    config = TaskConfig(xi=1e6)
    return config, table_task(config), initial_guesses(config)


@pytest.fixture(scope="module")
def stiff_al(stiff_sliding):
    """The AL's plan of the stiff task from the straight line."""
    _, problem, guesses = stiff_sliding
    return solve(problem, "al", guesses["straight_line"])


def test_stiff_sliding_task_al_converges_to_a_kkt_point(stiff_sliding, stiff_al):
    """The KOMO active set chatters along the contact (every inner solve runs out of steps)
    while the outer loop still halves the violation: the AL must not give up (it used to
    stop after 4 outer iterations with a false 'infeasible' diagnosis). IPOPT, from the same
    start, finds the same optimum."""
    from acmpc_lib.bench.ocp_peers import IpoptTableOCP, TableOCPSpec

    config, problem, guesses = stiff_sliding
    plan = stiff_al
    assert plan.info["converged"] and plan.kkt.scaled_max <= 1e-9
    kkt = kkt_residuals(problem, plan.x, plan.lam, plan.kappa)
    assert kkt.scaled_max <= 1e-9 and kkt.primal <= 1e-9
    assert np.all(plan.lam >= 0)
    x_ipopt, _, status = IpoptTableOCP(TableOCPSpec.from_task(config)).solve(
        guesses["straight_line"])
    assert status == "Solve_Succeeded", status
    assert problem.constraint_violation(x_ipopt) <= 1e-8
    assert plan.cost == pytest.approx(problem.cost(x_ipopt), rel=1e-9)
    assert np.max(np.abs(plan.x - x_ipopt)) < 1e-4
    assert (plan.mu, plan.nu) == (1e6, 1e6)


def test_stiff_sliding_task_generate_trajectory(stiff_sliding, stiff_al):
    """The multistart's best start on the stiff task is the straight line's optimum."""
    from acmpc_lib.tasks.sliding import KKT_TOLERANCE, generate_trajectory

    config, problem, _ = stiff_sliding
    res = generate_trajectory(config)
    assert res.optimum == "elbow-down"
    assert res.plan.cost == pytest.approx(stiff_al.cost, rel=1e-9)
    kkt = kkt_residuals(problem, res.plan.x, res.plan.lam, res.plan.kappa)
    assert kkt.scaled_max <= KKT_TOLERANCE


@pytest.mark.parametrize("method,limit", [("al", {"max_outer": 4}), ("sqp", {"max_iter": 5})])
def test_stalled_solve_of_a_feasible_problem_is_not_called_infeasible(stiff_sliding, method,
                                                                       limit):
    """Cut short on a feasible problem, a solver reports non-convergence (and the scaling),
    never an infeasibility."""
    _, problem, guesses = stiff_sliding
    with pytest.raises(SolverError) as exc:
        solve(problem, method, guesses["straight_line"], **limit)
    assert "infeasib" not in str(exc.value).lower()
    assert "contradict" not in str(exc.value).replace("nothing shows the constraints to "
                                                      "contradict", "")
    assert "badly scaled" in str(exc.value) and "pull_to_table" in str(exc.value)


def test_the_infeasible_statuses_are_cvxpys():
    """sqp imports cvxpy only in its infeasibility diagnosis; its status names are cvxpy's."""
    import cvxpy as cp

    from acmpc_lib.solvers import sqp

    assert sqp._INFEASIBLE == {cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE}


# --------------------------------------------------------------------------- QP solvers
def test_sqp_reaches_the_same_plan_with_piqp_and_clarabel(disk_plans):
    """The QP subproblems solved by PIQP (default) or Clarabel: one optimum, the same
    multipliers, no fallback."""
    problem, sqp, _ = disk_plans
    x0 = straight_line_guess(problem, [2.0, 0.0])
    other = solve(problem, "sqp", x0, qp_solver="clarabel")
    assert sqp.info["qp_solver"] == "piqp" and other.info["qp_solver"] == "clarabel"
    assert sqp.info["qp_fallbacks"] == 0 == other.info["qp_fallbacks"]
    assert other.kkt.scaled_max <= 1e-9
    assert other.cost == pytest.approx(sqp.cost, rel=1e-10)
    np.testing.assert_allclose(other.x, sqp.x, atol=1e-7)
    np.testing.assert_allclose(other.lam, sqp.lam, atol=1e-7)


def test_a_qp_piqp_leaves_unsolved_goes_to_clarabel_counted_and_warned(disk_plans,
                                                                       monkeypatch):
    """Every QP PIQP 'fails' is answered by Clarabel: the plan is Clarabel's own, every
    fallback is counted and the first one warns (once per solve)."""
    from acmpc_lib.errors import FallbackWarning
    from acmpc_lib.solvers import sqp as sqp_module

    problem, _, _ = disk_plans
    x0 = straight_line_guess(problem, [2.0, 0.0])
    reference = solve(problem, "sqp", x0, qp_solver="clarabel")
    real = sqp_module._PIQPQP.solve

    def failing(self, P, q, A, b):
        dx, z, _ = real(self, P, q, A, b)
        return dx, z, "PIQP_MAX_ITER_REACHED"

    monkeypatch.setattr(sqp_module._PIQPQP, "solve", failing)
    with pytest.warns(FallbackWarning, match="Clarabel solved it instead") as record:
        plan = solve(problem, "sqp", x0)
    assert len([w for w in record if issubclass(w.category, FallbackWarning)]) == 1
    assert record[0].message.kind == "qp"
    assert record[0].message.status == "PIQP_MAX_ITER_REACHED"
    assert plan.info["qp_fallbacks"] == reference.iterations
    np.testing.assert_array_equal(plan.x, reference.x)


@pytest.mark.parametrize("method", ["sqp", "al_sqp"])
def test_an_unknown_qp_solver_is_named(disk_plans, method):
    """Bad input, not a solver failure: al_sqp must not fall back to the AL over a typo."""
    from acmpc_lib.errors import ProblemDefinitionError

    problem, _, _ = disk_plans
    with pytest.raises(ProblemDefinitionError, match="unknown QP solver 'osqp'") as exc:
        solve(problem, method, qp_solver="osqp")
    assert exc.value.term == "qp_solver"
    assert "clarabel" in exc.value.hint and "piqp" in exc.value.hint


# --------------------------------------------------------------------------- warm starts
def test_a_solver_started_at_a_kkt_point_stops_at_once(disk_plans):
    """Given a plan's own trajectory and multipliers, SQP certifies them without a step; the
    AL (with the plan's penalties) needs one Newton step (its first multiplier update moves
    lambda by 2 mu g, g ~ 1e-10, which the next inner problem absorbs)."""
    from acmpc_lib.solvers import solve_al, solve_sqp

    problem, sqp, al = disk_plans
    for plan in (sqp, al):
        again = solve_sqp(problem, plan.x, lam0=plan.lam, kappa0=plan.kappa)
        assert again.iterations == 0
        np.testing.assert_array_equal(again.x, plan.x)
    again = solve_al(problem, al.x, lam0=al.lam, kappa0=al.kappa, mu0=al.mu, nu0=al.nu)
    assert again.info["inner_steps"] <= 1 and again.iterations <= 2
    assert again.kkt.scaled_max <= 1e-9
    np.testing.assert_allclose(again.x, al.x, atol=1e-9)


@pytest.mark.parametrize("method", ["sqp", "al"])
@pytest.mark.parametrize("bad,what", [("short", "lam0"), ("negative", "lam0"),
                                      ("nan", "kappa0")])
def test_bad_initial_multipliers_are_rejected(disk_plans, bad, what, method):
    from acmpc_lib.errors import ProblemDefinitionError

    problem, sqp, _ = disk_plans
    lam, kappa = sqp.lam.copy(), sqp.kappa.copy()
    if bad == "short":
        lam = lam[:-1]
    elif bad == "negative":
        lam[0] = -1.0
    else:
        kappa[0] = np.nan
    with pytest.raises(ProblemDefinitionError, match=what) as exc:
        solve(problem, method, sqp.x, lam0=lam, kappa0=kappa)
    assert exc.value.term == what


@pytest.fixture(scope="module")
def sliding_100():
    from acmpc_lib.tasks.sliding import TaskConfig, initial_guesses, table_task

    config = TaskConfig(T=100)
    return table_task(config), initial_guesses(config)["straight_line"]


def test_al_then_sqp_needs_fewer_sqp_iterations_than_sqp_alone(sliding_100):
    """T = 100: two AL outer iterations find the contact; SQP from the AL's iterate and
    multipliers then needs fewer iterations than SQP from the guess, to the same optimum."""
    problem, x0 = sliding_100
    sqp, hybrid = solve(problem, "sqp", x0), solve(problem, "al_sqp", x0)
    assert hybrid.method == "al_sqp" and hybrid.info["converged"]
    assert hybrid.kkt.scaled_max <= 1e-9
    assert hybrid.info["al_outer"] == 2 and hybrid.iterations < sqp.iterations
    assert [e["phase"] for e in hybrid.log] == ["al"] * 2 + ["sqp"] * (hybrid.iterations + 1)
    assert hybrid.cost == pytest.approx(sqp.cost, rel=1e-10)
    assert hybrid.mu is None and hybrid.nu is None


def test_auto_picks_by_the_number_of_variables(sliding_100):
    from acmpc_lib.solvers import choose_method
    from acmpc_lib.solvers.hybrid import AUTO_SQP_MAX_VARS

    problem, x0 = sliding_100
    assert problem.num_vars > AUTO_SQP_MAX_VARS and choose_method(problem) == "al_sqp"
    assert solve(problem, "auto", x0).method == "al_sqp"
    small = _disk_problem()
    assert small.num_vars <= AUTO_SQP_MAX_VARS and choose_method(small) == "sqp"
    assert solve(small, "auto", straight_line_guess(small, [2.0, 0.0])).method == "sqp"


def test_sqp_converges_on_the_six_joint_arm_and_meets_the_al():
    """The UR5's sliding task at T = 50: convexified QPs whose predicted active set holds
    rows an interior point left with tiny multipliers; SQP must still reach a KKT point (it
    used to stall at a scaled stationarity of 3e-7), the same one as the AL."""
    from acmpc_lib.arm.robots import robot_model
    from acmpc_lib.tasks.sliding import initial_guesses, table_task
    from acmpc_lib.tasks.three_link import course_task

    config = course_task(robot_model("ur5"))
    problem, x0 = table_task(config), initial_guesses(config)["straight_line"]
    sqp, al = solve(problem, "sqp", x0), solve(problem, "al", x0)
    assert sqp.info["converged"] and sqp.kkt.scaled_max <= 1e-9
    assert any(e.get("hessian", "").startswith("exact+rho") for e in sqp.log)
    assert sqp.cost == pytest.approx(al.cost, rel=1e-7)


def test_al_sqp_returns_the_al_plan_when_the_al_converges_first():
    """An equality-only problem the AL solves within its outer iterations: no SQP runs."""
    problem = oned_problem(T=10)
    al = solve(problem, "al")
    plan = solve(problem, "al_sqp", al_outer=al.iterations)
    assert plan.method == "al_sqp" and plan.iterations == 0
    assert plan.info["converged"] and plan.info["al_outer"] == al.iterations
    np.testing.assert_array_equal(plan.x, al.x)


def test_al_sqp_answers_with_the_al_where_its_sqp_phase_fails(stiff_sliding, stiff_al):
    """Task (5.5) at xi = 1e6: SQP from the AL's iterate stalls (its scaled KKT residual
    does not halve in 5 iterations); the AL then solves the problem from the start, so the
    answer is the AL's plan bit for bit, and a FallbackWarning says so."""
    from acmpc_lib.errors import FallbackWarning

    _, problem, guesses = stiff_sliding
    with pytest.warns(FallbackWarning, match="solved the problem from the start") as record:
        plan = solve(problem, "al_sqp", guesses["straight_line"])
    assert [(w.message.kind, w.message.status) for w in record
            if issubclass(w.category, FallbackWarning)] == [("al_sqp", "stalled")]
    assert plan.method == "al_sqp" and plan.info["fallback"] == "al"
    assert plan.info["sqp_stalled"] and plan.info["converged"]
    sqp_phase = [e for e in plan.log if e["phase"] == "sqp"]
    assert len(sqp_phase) == plan.info["sqp_iterations"] + 1 < 25
    last, before = sqp_phase[-1]["scaled_max"], sqp_phase[-6]["scaled_max"]
    assert last > 0.5 * before > 0
    np.testing.assert_array_equal(plan.x, stiff_al.x)
    np.testing.assert_array_equal(plan.lam, stiff_al.lam)
    assert (plan.mu, plan.nu) == (stiff_al.mu, stiff_al.nu)
    assert {e["phase"] for e in plan.log} == {"al", "sqp", "al-from-start"}


@pytest.mark.parametrize("option,value", [("al_outer", 0), ("max_iter", -1), ("stall", 2.5),
                                          ("stall", True)])
def test_al_sqp_rejects_bad_phase_limits(disk_plans, option, value):
    from acmpc_lib.errors import ProblemDefinitionError

    problem, _, _ = disk_plans
    with pytest.raises(ProblemDefinitionError, match=option) as exc:
        solve(problem, "al_sqp", **{option: value})
    assert exc.value.term == option
