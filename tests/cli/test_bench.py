"""``acmpc bench --json``: the shape of the JSON object, with peers present or missing.

Never asserts a time: only that every figure is there (a number, or ``null`` with a reason).
"""

from __future__ import annotations

import json

import pytest

from acmpc_lib.bench import ocp_peers
from acmpc_lib.cli import main

OCP_KEYS = {"sqp_s", "al_s", "al_sqp_s", "ipopt_s", "komo_s", "costs"}
OURS = ("sqp", "al", "al_sqp")


def _run(capsys, *argv: str) -> dict:
    code = main(["bench", "--json", *argv])
    out = capsys.readouterr().out
    assert code == 0
    lines = [line for line in out.splitlines() if line.strip()]
    assert len(lines) == 1, "--json must print exactly one JSON object"
    return json.loads(lines[0])


def _check_ocp(ocp: dict) -> None:
    assert OCP_KEYS <= set(ocp)
    assert {k for k in ocp["costs"] if not k.endswith("_reason")} == {*OURS, "ipopt", "komo"}
    for name in ("ipopt", "komo"):   # a peer that did not run: null with its reason beside
        assert (ocp["costs"][name] is None) == (f"{name}_reason" in ocp["costs"])
    for name in OURS:
        assert isinstance(ocp[f"{name}_s"], float) and ocp[f"{name}_s"] > 0
        assert isinstance(ocp["costs"][name], float)


def _check_scaling(scaling: dict, peers_present: bool) -> None:
    """The ``ocp_scaling`` object: one entry per T for every solver, null for a missing peer."""
    assert scaling["T"] == [50, 100, 200]
    for name in (*OURS, "ipopt", "komo"):
        assert len(scaling[f"{name}_s"]) == 3
    for name in OURS:
        assert all(isinstance(t, float) and t > 0 for t in scaling[f"{name}_s"])
        assert all(k <= 1e-8 for k in scaling["kkt_scaled"][name])
    # the library's pick on task (5.5): SQP on 100 variables (T = 50), AL-then-SQP beyond
    assert scaling["auto"] == ["sqp", "al_sqp", "al_sqp"]
    for name in ("ipopt", "komo"):
        if peers_present:
            assert all(t > 0 for t in scaling[f"{name}_s"])
        else:
            assert scaling[f"{name}_s"] == [None, None, None]
            assert "not installed" in scaling[f"{name}_s_reason"]
            assert scaling["ratio_to_ipopt"]["sqp"] == [None, None, None]
            assert scaling["best_to_ipopt"] == [None, None, None]
    if peers_present:  # every ratio is its time over IPOPT's, the best the smallest
        for i in range(3):
            ratios = [scaling["ratio_to_ipopt"][n][i] for n in OURS]
            for n, r in zip(OURS, ratios, strict=True):
                assert r == pytest.approx(scaling[f"{n}_s"][i] / scaling["ipopt_s"][i])
            assert scaling["best_to_ipopt"][i] == min(ratios)
            assert scaling["auto_to_ipopt"][i] == scaling["ratio_to_ipopt"][
                scaling["auto"][i]][i]


def test_bench_json_with_peers_missing(capsys, monkeypatch):
    """A missing peer gives null and a clear 'skipped: <package> not installed' note."""
    def missing(name: str) -> tuple[bool, str]:
        return False, f"skipped: {ocp_peers.PEER_MODULES[name]} not installed"

    monkeypatch.setattr(ocp_peers, "peer_available", missing)
    out = _run(capsys, "--only", "ocp", "--repeats", "1")
    assert {"ocp", "ocp_scaling", "step", "sweep_s", "closed_loop_realtime_factor",
            "skipped"} <= set(out)
    ocp = out["ocp"]
    _check_ocp(ocp)
    assert ocp["ipopt_s"] is None and ocp["komo_s"] is None
    assert ocp["costs"]["ipopt"] is None and ocp["time_ratio"] is None
    assert out["skipped"]["ocp.ipopt"] == "skipped: casadi not installed"
    assert out["skipped"]["ocp.komo"] == "skipped: robotic not installed"
    _check_scaling(out["ocp_scaling"], peers_present=False)
    assert out["skipped"]["ocp_scaling.ipopt"] == "skipped: casadi not installed"
    # sections not asked for stay null
    assert out["step"] is None and out["sweep_s"] is None


def test_bench_json_with_installed_peers(capsys):
    """With the peers installed, their cost matches ours (same problem, same optimum)."""
    for name in ("ipopt", "komo"):
        if not ocp_peers.peer_available(name)[0]:
            pytest.skip(f"peer {name} not installed")
    out = _run(capsys, "--only", "ocp", "--repeats", "1")
    ocp = out["ocp"]
    _check_ocp(ocp)
    for name in ("ipopt", "komo"):
        assert ocp[f"{name}_s"] > 0
        assert ocp["costs"][name] == pytest.approx(ocp["costs"]["sqp"], rel=1e-6)
    assert isinstance(ocp["time_ratio"], float)
    assert ocp["cost_ok"] is True
    assert not any(k.startswith("ocp.") for k in out["skipped"])
    _check_scaling(out["ocp_scaling"], peers_present=True)
    scaling = out["ocp_scaling"]
    for i in range(3):  # the same optimum at every T
        assert scaling["costs"]["ipopt"][i] == pytest.approx(scaling["costs"]["al"][i],
                                                             rel=1e-6)


def test_bench_text_output_names_skipped_sections(capsys, monkeypatch):
    monkeypatch.setattr(ocp_peers, "peer_available",
                        lambda name: (False, "skipped: casadi not installed"))
    assert main(["bench", "--only", "ocp", "--repeats", "1"]) == 0
    text = capsys.readouterr().out
    assert "ipopt" in text and "not run" in text and "skipped: casadi not installed" in text


def test_bench_unknown_section_exits_2(capsys):
    assert main(["bench", "--only", "nonsense"]) == 2


def test_bench_step_ratios_are_each_path_against_its_bare_solver(capsys):
    """The ratios issue 26 asks for, each from numbers of the same run: the cvxpy step
    against Clarabel on cvxpy's matrices and on the direct QP's, the DAQP step against a bare
    ``daqp.solve`` of its matrices."""
    out = _run(capsys, "--only", "step", "--horizons", "1,10", "--no-peers")
    step = out["step"]
    assert step["H"] == [1, 10]
    for key in ("cvxpy_to_bare_clarabel", "cvxpy_to_bare_clarabel_direct", "fast_to_bare_daqp"):
        assert len(step[key]) == 2 and all(v > 0 for v in step[key]), key
    direct = [c / b for c, b in zip(step["cvxpy_ms"], step["clarabel_bare_ms"], strict=True)]
    assert step["cvxpy_to_bare_clarabel_direct"] == pytest.approx(direct, rel=1e-12)
    fast = [f / b for f, b in zip(step["fast_ms"], step["fast_bare_ms"], strict=True)]
    assert step["fast_to_bare_daqp"] == pytest.approx(fast, rel=1e-12)
    assert out["closed_loop_backends"] is None and out["closed_loop_backends_reason"]


# ------------------------------------------------------------------ --robot (issue 27.6)
def test_bench_step_on_another_robot(capsys):
    """``--robot``: the step timing runs on that arm's task and the JSON says which arm. A
    solver that gives no usable answer at a step is warned about and counted in
    ``solvers_fallbacks`` (on this arm ProxQP fails the last step's QP, which PIQP, OSQP,
    DAQP and Clarabel solve)."""
    import re
    import warnings

    from acmpc_lib.errors import FallbackWarning

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out = _run(capsys, "--only", "step", "--horizons", "1", "--robot", "three-link-planar")
    assert out["robot"] == "three-link-planar" and out["n_joints"] == 3
    step = out["step"]
    assert step["H"] == [1]
    assert all(v > 0 for v in step["cvxpy_ms"] + step["fast_ms"] + step["clarabel_bare_ms"])
    assert set(step["solvers_fallbacks"]) == set(step["solvers_ms"])
    warned = {m.group(1) for w in caught if issubclass(w.category, FallbackWarning)
              for m in [re.search(r"backend=qpsolvers/(\w+)", str(w.message))] if m}
    counted = {name for name, counts in step["solvers_fallbacks"].items() if any(counts)}
    assert warned == counted  # every warned fallback is counted, and every count warned


def test_offline_comparison_on_another_robot_runs_ipopt_and_all_reach_one_optimum():
    """On the three-link task SQP, AL and CasADi + IPOPT (its kinematics built from the URDF)
    reach the same optimum, scored by the library's own problem; rai KOMO, posed for the
    two-link arm, is skipped with that reason."""
    pytest.importorskip("casadi", reason="casadi is pinned in environment.txt")
    from acmpc_lib.arm.robots import robot_model
    from acmpc_lib.bench.ocp import PEERS, PEERS_TWO_LINK_ONLY, compare_ocp
    from acmpc_lib.tasks.three_link import course_task

    cmp = compare_ocp(0.025, repeats=1, peers=PEERS,
                      config=course_task(robot_model("three-link-planar")))
    sqp, al, ipopt = cmp.results["sqp"], cmp.results["al"], cmp.results["ipopt"]
    assert sqp.x.shape == (50, 3) and ipopt.x.shape == (50, 3)
    assert abs(sqp.cost - al.cost) <= 1e-8 * abs(al.cost)
    assert abs(ipopt.cost - al.cost) <= 1e-6 * abs(al.cost) and ipopt.violation <= 1e-8
    from acmpc_lib.bench.ocp_peers import peer_available

    komo_installed, missing = peer_available("komo")
    assert cmp.skipped()["komo"] == (PEERS_TWO_LINK_ONLY if komo_installed else missing)
    d = cmp.as_dict()
    assert d["ipopt_s"] > 0 and d["cost_gap_rel"] is not None


def test_bench_nmpc_runs_on_another_robot(capsys):
    """``--only nmpc --robot three-link-planar``: NMPC's CasADi features come from the URDF
    (``casadi_contact_point``), shot from the plan's own start; the JSON says which arm."""
    out = _run(capsys, "--only", "nmpc", "--horizons", "1", "--robot", "three-link-planar")
    nm = out["nmpc_step_ms"]
    assert out["robot"] == "three-link-planar" and out["n_joints"] == 3
    assert nm["H"] == [1] and nm["median"][0] > 0 and nm["fallbacks"] == [0]
