"""The benchmark helpers: peers pose the same problem, QP solvers agree, timing bookkeeping.

No wall-clock assertions: only that the numbers measured are the right numbers.
"""

from __future__ import annotations

import numpy as np
import pytest
import qpsolvers
import scipy.sparse as sp

from acmpc_lib.bench.ocp_peers import TableOCPSpec, peer_available
from acmpc_lib.bench.qp_compare import (
    compare_qp_solvers,
    constraint_matrix,
    qp_size,
    solve_clarabel_bare,
)
from acmpc_lib.bench.suite import parse_junit
from acmpc_lib.bench.timing import measure, ratio
from acmpc_lib.errors import ProblemDefinitionError
from acmpc_lib.tasks.sliding import TaskConfig, initial_guesses, table_task


@pytest.fixture(scope="module")
def task():
    config = TaskConfig(xi=0.025, T=12)
    return config, table_task(config), TableOCPSpec.from_task(config)


def test_peer_formula_is_the_library_problem(task):
    """The formula the peers are given equals the KOMOProblem at random trajectories."""
    _, problem, spec = task
    rng = np.random.default_rng(3)
    for _ in range(5):
        x = rng.uniform(-3, 3, size=(problem.T, 2))
        assert spec.cost(x) == pytest.approx(problem.cost(x), rel=1e-12)
        assert spec.violation(x) == pytest.approx(problem.constraint_violation(x), abs=1e-12)


def test_the_peers_pose_the_ur5_wipe_as_the_library_does():
    """On a URDF arm the peers' formula (its D_c from the arm's kinematics) is the library's
    problem at random trajectories, and IPOPT, with the CasADi chain of the URDF, reaches our
    optimum of the UR5's wipe (one solve each from the straight line)."""
    pytest.importorskip("pinocchio", reason="pin is pinned in environment.txt")
    pytest.importorskip("casadi")
    from acmpc_lib.bench.ocp_peers import IpoptTableOCP
    from acmpc_lib.solvers import solve
    from acmpc_lib.tasks.ur5 import ur5_wipe_task

    config = ur5_wipe_task()
    problem, spec = table_task(config), TableOCPSpec.from_task(config)
    rng = np.random.default_rng(4)
    for _ in range(3):
        x = rng.uniform(-3, 3, size=(problem.T, 6))
        assert spec.cost(x) == pytest.approx(problem.cost(x), rel=1e-12)
        assert spec.violation(x) == pytest.approx(problem.constraint_violation(x), abs=1e-12)
    guess = initial_guesses(config)["straight_line"]
    x_ipopt, _, status = IpoptTableOCP(spec).solve(guess)
    plan = solve(problem, method="al", x0=guess)
    assert "Succeeded" in status and problem.constraint_violation(x_ipopt) < 1e-8
    assert problem.cost(x_ipopt) == pytest.approx(plan.cost, rel=1e-6)


def test_spec_rejects_wrong_shapes():
    with pytest.raises(ProblemDefinitionError, match="prefix"):
        TableOCPSpec(10, np.zeros((3, 2)), np.zeros(2), 0.1, -0.65)


def test_ipopt_reaches_our_sqp_cost(task):
    """Another method on the same problem: IPOPT's optimum is ours (same local optimum)."""
    pytest.importorskip("casadi")
    from acmpc_lib.bench.ocp_peers import IpoptTableOCP
    from acmpc_lib.solvers import solve

    config, problem, spec = task
    guess = initial_guesses(config)["elbow_down"]
    x_ipopt, _, status = IpoptTableOCP(spec).solve(guess)
    plan = solve(problem, method="sqp", x0=guess)
    assert "Succeeded" in status
    assert problem.constraint_violation(x_ipopt) < 1e-8
    assert problem.cost(x_ipopt) == pytest.approx(plan.cost, rel=1e-7)
    assert np.max(np.abs(x_ipopt - plan.x)) < 1e-4


def test_rai_komo_scales_give_our_cost(task):
    """rai's own sum-of-squares total at its solution equals our cost there."""
    ok, _ = peer_available("komo")
    if not ok:
        pytest.skip("robotic not installed")
    from acmpc_lib.bench.ocp_peers import _import_robotic, _in_temp_dir, rai_komo_problem

    config, problem, spec = task
    ry = _import_robotic()
    with _in_temp_dir():
        komo = rai_komo_problem(spec, initial_guesses(config)["elbow_down"])
        ret = ry.NLP_Solver(komo.nlp(), verbose=0).setOptions(damping=1e-4,
                                                              stopTolerance=1e-8).solve()
    x = np.asarray(komo.getPath())
    assert x.shape == (problem.T, 2)
    assert ret.sos == pytest.approx(problem.cost(x), rel=1e-9)
    assert problem.constraint_violation(x) < 1e-6


def _random_qp(seed: int, n: int = 15):
    rng = np.random.default_rng(seed)
    M = rng.standard_normal((n, n))
    P = sp.csc_matrix(M @ M.T + np.eye(n))
    G = sp.csc_matrix(rng.standard_normal((8, n)))
    A = sp.csc_matrix(rng.standard_normal((2, n)))
    lb, ub = -0.2 * np.ones(n), np.full(n, np.inf)
    ub[:3] = 0.05
    return qpsolvers.Problem(P, rng.standard_normal(n), G, np.ones(8), A, np.zeros(2), lb, ub)


def test_clarabel_bare_matches_bounds_written_as_rows():
    """Box bounds handed as lb/ub give the same optimum as the same bounds as G rows."""
    pb = _random_qp(0)
    n = pb.P.shape[0]
    finite = np.isfinite(pb.ub)
    G2 = sp.vstack([pb.G, -sp.eye(n), sp.eye(n, format="csc")[finite]]).tocsc()
    h2 = np.concatenate([pb.h, 0.2 * np.ones(n), pb.ub[finite]])
    as_rows = qpsolvers.Problem(pb.P, pb.q, G2, h2, pb.A, pb.b)
    x1, it, _ = solve_clarabel_bare(pb)
    x2, _, _ = solve_clarabel_bare(as_rows)
    assert it > 0
    assert np.max(np.abs(x1 - x2)) < 1e-7
    assert np.all(x1 >= -0.2 - 1e-8) and np.all(x1[:3] <= 0.05 + 1e-8)


def test_qp_solvers_agree_on_a_random_qp():
    pb = _random_qp(1)
    runs = compare_qp_solvers(pb, ("daqp", "piqp", "proxqp"), repeats=1)
    assert runs[0].solver == "clarabel_bare"
    for run in runs:
        assert run.found, run.solver
        assert run.x_error < 1e-6, run
        assert run.primal_residual < 1e-6, run
    size = qp_size(pb)
    assert (size.n, size.m_eq, size.m_ineq, size.m_box) == (15, 2, 8, 18)
    assert constraint_matrix(pb).shape == (10, 15)


def test_measure_counts_calls_and_ratio_handles_missing():
    calls = []
    timing = measure(lambda: calls.append(1) or len(calls), repeats=4, warmup=2)
    assert len(calls) == 6 and len(timing.samples_s) == 4 and timing.result == 6
    assert timing.min_s <= timing.median_s
    assert ratio(None, 1.0) is None and ratio(1.0, 0.0) is None
    assert ratio(3.0, 1.5) == pytest.approx(2.0)
    with pytest.raises(ProblemDefinitionError):
        measure(lambda: None, repeats=0)


def test_the_cpu_clock_leaves_out_waiting_and_the_wall_clock_does_not():
    import time

    wall = measure(lambda: time.sleep(0.02), repeats=2, warmup=0)
    cpu = measure(lambda: time.sleep(0.02), repeats=2, warmup=0, clock="cpu")
    assert (wall.clock, cpu.clock) == ("wall", "cpu")
    assert wall.min_s >= 0.02 and cpu.median_s < 0.01
    with pytest.raises(ProblemDefinitionError, match="clock"):
        measure(lambda: None, clock="sundial")


def test_parse_junit_sums_cells_per_notebook():
    from pathlib import Path

    xml = """<testsuites><testsuite>
      <testcase classname="notebooks.01_a.ipynb" name="Cell 0" time="1.5"/>
      <testcase classname="notebooks.01_a.ipynb" name="Cell 1" time="0.25"/>
      <testcase classname="notebooks.solutions.01_a_solutions.ipynb" name="Cell 0" time="2"/>
      <testcase classname="notebooks.02_b.ipynb" name="Cell 0" time="0.5">
        <failure message="x"/></testcase>
    </testsuite></testsuites>"""
    nbs = [Path("notebooks/01_a.ipynb"), Path("notebooks/02_b.ipynb"),
           Path("notebooks/solutions/01_a_solutions.ipynb")]
    out = {t.path: t for t in parse_junit(xml, nbs)}
    assert out["notebooks/01_a.ipynb"].seconds == pytest.approx(1.75)
    assert out["notebooks/01_a.ipynb"].cells == 2
    assert out["notebooks/02_b.ipynb"].failures == 1
    assert out["notebooks/solutions/01_a_solutions.ipynb"].seconds == pytest.approx(2.0)
