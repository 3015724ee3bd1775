"""The hand-over of exercises whose inputs are library objects (chapters 1, 2, 3, 5, 6, 10).

For every such check: its payload survives JSON, the grader's re-check (decoding rebuilds the
objects and recomputes plans, trajectories and shooting curves in the grader's process) gives
the verdict the student saw for a solved and for an unsolved answer, and a forged payload or a
forged object (a plan or a sweep that does not come from the handed-over parameters) does not
score. Objects are built directly (no notebook runs); the sliding-task ones share one module
fixture, so the file takes a few seconds."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from acmpc_lib.course.grade import NOT_YET, SOLVED, _grader_verdict
from acmpc_lib.exercises import (
    AnswerEncodingError,
    ch01,
    ch02,
    ch03,
    ch05,
    ch06,
    ch10,
    decode_answer,
    encode_answer,
)
from acmpc_lib.exercises.ch06 import PERTURBED_START
from acmpc_lib.exercises.objects import MAX_VARIABLES
from acmpc_lib.komo import Difference, cost, equality, velocity
from acmpc_lib.mpc import ACMPC, MPCConfig
from acmpc_lib.mpc.cost_to_go import build_cost_to_go
from acmpc_lib.solvers import solve
from acmpc_lib.studies.shooting_task import shoot_task
from acmpc_lib.tasks.oned import oned_problem
from acmpc_lib.tasks.sliding import (
    TableDistanceFeature,
    TaskConfig,
    generate_trajectory,
    initial_guesses,
    table_distance_feature,
    table_task,
)


def wire(fb):
    """The feedback's answer as the grader receives it (through JSON)."""
    assert fb.answer is not None and "unencodable" not in fb.answer, fb.answer
    return json.loads(json.dumps(fb.answer, allow_nan=False))


def regrade(check, fb, answer=None) -> tuple[str, str]:
    return _grader_verdict(check, wire(fb) if answer is None else answer)


def same_verdict(check, fb) -> str:
    verdict, message = regrade(check, fb)
    assert verdict == (SOLVED if fb.solved else NOT_YET), (fb.message, message)
    return message


def roundtrip(value):
    return decode_answer(json.loads(json.dumps(encode_answer(value), allow_nan=False)))


def claims_solved(answer: dict) -> dict:
    """A payload edited to say the exercise is solved (the grader must not read it)."""
    return answer | {"solved": True, "verdict": "solved", "message": "Correct. (forged)"}


# --- chapter 1 and 2: the 1D problem --------------------------------------------------------

def velocity_problem(weight=0.01):
    return oned_problem().add(cost("velocity_penalty", velocity(1), range(50), weight=weight))


def test_a_problem_travels_as_its_terms_and_a_plan_is_solved_again():
    problem = velocity_problem()
    back = roundtrip(problem)
    assert encode_answer(back) == encode_answer(problem)
    assert [type(t.feature) for t in back.terms] == [Difference] * 4

    class Lying(Difference):  # a feature subclass arrives as the library's own feature
        def value(self, xs):
            return 0 * super().value(xs)

    forged = oned_problem().with_terms([dataclasses.replace(oned_problem().terms[0],
                                                            feature=Lying(2, 1))]
                                       + oned_problem().terms[1:])
    assert type(roundtrip(forged).terms[0].feature) is Difference
    plan = solve(problem, "sqp")
    p2, pl2 = roundtrip([problem, dataclasses.replace(plan, x=np.zeros_like(plan.x))])
    assert pl2.problem is p2, "one decode: the plan's problem is the problem handed with it"
    assert np.allclose(pl2.x, plan.x, atol=1e-8), "the grader's plan is its own solve"
    big = encode_answer(oned_problem(T=MAX_VARIABLES + 1))
    with pytest.raises(AnswerEncodingError, match="more than the grader rebuilds"):
        decode_answer(big)
    assert roundtrip(range(15, 41, 2)) == range(15, 41, 2)
    for bad in ({"$range": [1, 5, 0]}, {"$range": [1.5, 5, 1]}, {"$range": [1, 5]}):
        with pytest.raises(AnswerEncodingError):
            decode_answer(bad)


def test_1_1_jerk_penalty():
    same_verdict(ch01.check_jerk_penalty, ch01.check_jerk_penalty(oned_problem(k=3)))
    unsolved = ch01.check_jerk_penalty(oned_problem(k=2))
    same_verdict(ch01.check_jerk_penalty, unsolved)
    assert regrade(ch01.check_jerk_penalty, unsolved, claims_solved(wire(unsolved)))[0] == NOT_YET


def test_1_2_velocity_penalty_and_a_plan_of_another_problem():
    problem = velocity_problem()
    same_verdict(ch01.check_velocity_penalty,
                 ch01.check_velocity_penalty(problem, solve(problem, "sqp")))
    # the nominal problem's plan handed next to the edited problem: not its plan
    stale = ch01.check_velocity_penalty(problem, solve(oned_problem(), "sqp"))
    assert "does not belong" in same_verdict(ch01.check_velocity_penalty, stale)
    # forged: the plan's problem edited to the solved one, the problem itself without the term
    zero = velocity_problem(weight=0.0)
    answer = wire(ch01.check_velocity_penalty(zero, solve(zero, "sqp")))
    answer["args"][1]["fields"]["problem"] = encode_answer(problem)
    assert regrade(ch01.check_velocity_penalty, None, answer)[0] == NOT_YET


def test_2_1_jerk_cost_to_go_and_forged_values():
    problem = oned_problem(k=3)
    plan = solve(problem, "sqp")
    ctg = build_cost_to_go(problem, plan, mode="penalised", nu=1e4)
    assert np.array_equal(roundtrip(ctg).V, ctg.V)
    same_verdict(ch02.check_jerk_cost_to_go, ch02.check_jerk_cost_to_go(problem, ctg))
    flat = build_cost_to_go(problem, plan, mode="fixed")
    same_verdict(ch02.check_jerk_cost_to_go, ch02.check_jerk_cost_to_go(problem, flat))
    # a cost-to-go with made-up V_t (right shape, PSD) is compared with the grader's own
    forged = dataclasses.replace(ctg, V=2.0 * ctg.V)
    fb = ch02.check_jerk_cost_to_go(problem, forged)
    assert not fb.solved and same_verdict(ch02.check_jerk_cost_to_go, fb)


def test_2_2_definite_E():
    problem = oned_problem()
    same_verdict(ch02.check_definite_E,
                 ch02.check_definite_E(problem, mode="penalised", nu=1e3))
    unsolved = ch02.check_definite_E(problem, mode="penalised", nu=1e-3)
    same_verdict(ch02.check_definite_E, unsolved)
    assert regrade(ch02.check_definite_E, unsolved, claims_solved(wire(unsolved)))[0] == NOT_YET


def test_3_2_other_start_shoots_with_the_grader_s_cost_to_go():
    problem = oned_problem()
    plan = solve(problem, "sqp")
    exact = build_cost_to_go(problem, plan, mode="exact")
    soft = build_cost_to_go(problem, plan, mode="penalised", nu=10.0)
    same_verdict(ch03.check_other_start, ch03.check_other_start(problem, plan, exact, H=1))
    same_verdict(ch03.check_other_start, ch03.check_other_start(problem, plan, soft, H=1))
    # forged: the soft cost-to-go carrying the exact one's policy; only V_t, v_t are compared
    # and the shooting uses the check's own cost-to-go, so it stays unsolved
    forged = dataclasses.replace(soft, K=exact.K, kff=exact.kff, E=exact.E, C=exact.C,
                                 e=exact.e)
    assert regrade(ch03.check_other_start,
                   ch03.check_other_start(problem, plan, forged, H=1))[0] == NOT_YET
    # cheating: the cost-to-go of the other start's own solution
    other = problem.with_terms(problem.terms, prefix=np.full((2, 1), -0.5))
    cheat = build_cost_to_go(other, solve(other, "sqp"), mode="penalised", nu=10.0)
    same_verdict(ch03.check_other_start, ch03.check_other_start(problem, plan, cheat, H=1))


# --- chapters 5, 6 and 10: the sliding task -------------------------------------------------

@pytest.fixture(scope="module")
def sliding():
    """The trajectories the chapters' exercises start from (about 1 s in all)."""
    base = generate_trajectory(TaskConfig(xi=0.025))
    return {"base": base, "long": generate_trajectory(TaskConfig(xi=0.07)),
            "direct": generate_trajectory(TaskConfig(xi=0.025, start=PERTURBED_START)),
            "flat": generate_trajectory(TaskConfig(xi=0.0))}


def test_5_1_sliding_phase_and_a_result_with_a_forged_plan(sliding):
    config = sliding["long"].config
    assert encode_answer(roundtrip(config)) == encode_answer(config)
    same_verdict(ch05.check_sliding_phase, ch05.check_sliding_phase(sliding["long"]))
    same_verdict(ch05.check_sliding_phase, ch05.check_sliding_phase(sliding["base"]))
    # forged: the xi = 0.025 task carrying the xi = 0.07 plan fools the kernel, not the grader
    forged = dataclasses.replace(sliding["base"], plan=sliding["long"].plan)
    fb = ch05.check_sliding_phase(forged)
    assert fb.solved and regrade(ch05.check_sliding_phase, fb)[0] == NOT_YET


def forced_problem(config, window):
    problem = table_task(config, table_times=[s for s in range(config.T) if s not in window])
    return problem.add(equality("table_contact",
                                table_distance_feature(config.arm, config.table_height),
                                window))


def test_5_2_forced_contact_and_a_forged_trajectory(sliding):
    config, window = sliding["flat"].config, range(15, 41)
    start = sliding["flat"].plan.x
    plan = solve(forced_problem(config, window), method="al", x0=start)
    back = roundtrip([plan.problem, window])
    assert encode_answer(back[0]) == encode_answer(plan.problem) and back[1] == window
    assert type(back[0].term("table_contact").feature) is TableDistanceFeature
    same_verdict(ch05.check_forced_contact, ch05.check_forced_contact(plan, config, window))
    plain = solve(table_task(config), method="al", x0=start)
    unsolved = ch05.check_forced_contact(plain, config, window)
    same_verdict(ch05.check_forced_contact, unsolved)
    # forged: the contact trajectory handed as the plain task's plan; the grader solves the
    # plain task itself (from there) and the arm leaves the table again
    answer = wire(unsolved)
    answer["args"][0]["fields"]["x"] = encode_answer(plan.x)
    assert regrade(ch05.check_forced_contact, None, answer)[0] == NOT_YET


def test_6_1_tube_term_and_a_forged_sweep(sliding):
    base, direct = sliding["base"], sliding["direct"]
    free = shoot_task(base, [2], rho=0.0, start=PERTURBED_START, direct=direct)
    tube = shoot_task(base, [2], rho=1.0, start=PERTURBED_START, direct=direct)
    same_verdict(ch06.check_tube_term, ch06.check_tube_term(free))
    same_verdict(ch06.check_tube_term, ch06.check_tube_term(tube))
    # forged: the rho = 1 curve carrying the rho = 0 trajectories; the grader shoots again
    forged = dataclasses.replace(tube, sweep=free.sweep, cost=free.cost)
    fb = ch06.check_tube_term(forged)
    assert fb.solved and regrade(ch06.check_tube_term, fb)[0] == NOT_YET


def test_6_2_smallest_horizon(sliding):
    """About 2 s on an idle machine: the solved case shoots every horizon up to the answer
    three times (the scan that finds it, the kernel's check, the grader's); nothing cheaper
    solves 6.2."""
    base, direct = sliding["base"], sliding["direct"]
    unsolved = ch06.check_smallest_horizon(2, base, direct=direct, rho=1.0)
    same_verdict(ch06.check_smallest_horizon, unsolved)
    assert regrade(ch06.check_smallest_horizon, unsolved,
                   claims_solved(wire(unsolved)))[0] == NOT_YET
    # the solved H is the smallest within 1 %: found by scanning (up to 10, where the chapter
    # finds it), never stored
    scan = shoot_task(base, range(1, 11), rho=1.0, start=PERTURBED_START, direct=direct)
    ok = np.nonzero((np.abs(scan.relative_excess) <= ch06.REL_TOL) & scan.feasible())[0]
    assert ok.size, "no horizon up to 10 within 1 %: widen the scan"
    same_verdict(ch06.check_smallest_horizon,
                 ch06.check_smallest_horizon(int(scan.Hs[ok[0]]), base, direct=direct,
                                             rho=1.0))


@pytest.fixture(scope="module")
def step_qps():
    config = TaskConfig(xi=0.1)
    problem = table_task(config)
    plan = solve(problem, method="al", x0=initial_guesses(config)["elbow_down"])
    ctg = build_cost_to_go(problem, plan)
    return {H: ACMPC(plan, ctg, MPCConfig(H=H)).step_qp(0, problem.prefix) for H in (1, 2, 5)}


def sizes_of(qps):
    """The predictor that reads the sizes off the QPs (computed, not typed in)."""
    from acmpc_lib.bench.qp_compare import as_qp_problem, qp_size

    def predict(H):
        s = qp_size(as_qp_problem(qps[H]))
        return {"variables": s.n, "inequalities": s.m_ineq, "equalities": s.m_eq}
    return predict


def test_10_1_qp_size_by_evaluations(step_qps):
    qp = roundtrip(step_qps[2])
    assert (qp.P != step_qps[2].P).nnz == 0 and np.array_equal(qp.h, step_qps[2].h)
    right = sizes_of(step_qps)
    same_verdict(ch10.check_qp_size, ch10.check_qp_size(right, step_qps))
    for wrong in (lambda H: {**right(H), "variables": right(H)["variables"] - 1},
                  lambda H: None, lambda H: 1 / 0, "not a function"):
        assert not same_verdict(ch10.check_qp_size, ch10.check_qp_size(wrong, step_qps)
                                ).startswith("Correct")
    # the payload carries values, not the function: the grader measures the QPs itself, so
    # predictions edited into the payload after the fact are judged against those sizes
    fb = ch10.check_qp_size(right, step_qps)
    answer = wire(fb)
    predictions = decode_answer(answer["kwargs"]["predictions"])
    predictions[0][1]["sizes"]["variables"] = 999
    answer["kwargs"]["predictions"] = encode_answer(predictions)
    assert regrade(ch10.check_qp_size, fb, answer)[0] == NOT_YET
    unsolved = ch10.check_qp_size(lambda H: None, step_qps)
    assert regrade(ch10.check_qp_size, unsolved, claims_solved(wire(unsolved)))[0] == NOT_YET


def test_10_2_osqp_accuracy(step_qps):
    loose = ch10.check_osqp_accuracy(step_qps[5], {"eps_abs": 1e-3, "eps_rel": 1e-3})
    same_verdict(ch10.check_osqp_accuracy, loose)
    tight = ch10.check_osqp_accuracy(step_qps[5], {"eps_abs": 1e-10, "eps_rel": 1e-10,
                                                   "max_iter": 200000})
    same_verdict(ch10.check_osqp_accuracy, tight)
    assert loose.solved is False and regrade(ch10.check_osqp_accuracy, loose,
                                             claims_solved(wire(loose)))[0] == NOT_YET


def test_judged_by_hands_over_values_and_the_grader_runs_its_own_judge():
    from acmpc_lib.exercises import correct, judged_by, not_yet

    def judge(value):
        return correct("9.9 demo", "fine.") if value == 4 else not_yet("9.9 demo", "no.", "h.")

    @judged_by(judge)
    def check_demo(fn):
        return {"value": fn(2)}

    fb = check_demo(lambda x: x * x)
    assert fb == judge(4) and fb.answer == {"check": "check_demo", "args": [],
                                            "kwargs": {"value": 4}}
    assert _grader_verdict(check_demo, wire(fb))[0] == SOLVED
    assert _grader_verdict(check_demo, {"check": "check_demo", "args": [],
                                        "kwargs": {"value": 5}})[0] == NOT_YET
    # the payload cannot choose what runs: no "judge" key is read, the grader's own is used
    assert _grader_verdict(check_demo, {"check": "check_demo", "judge": "correct",
                                        "args": [], "kwargs": {"value": 3}})[0] == NOT_YET
    assert "no JSON form" in check_demo(lambda x: object).answer["unencodable"]


@pytest.fixture(scope="module")
def soft_start():
    """Chapter 8's controllers with H = 1 (unsolved) and H = 10 (solved) and their points."""
    from acmpc_lib.studies import scenarios
    from acmpc_lib.studies.stiffness import mpc_stiffness_along_plan

    planned = scenarios.planned_task(0.025)
    cfg = planned.task.config
    out = {}
    for H in (1, 10):
        mpc = ACMPC(planned.plan, planned.cost_to_go, MPCConfig(H=H, rho=1.0,
                                                                backend="clarabel")).setup()
        out[H] = (mpc, mpc_stiffness_along_plan(mpc, cfg.arm, cfg.tau, [5]))
    return out


def test_8_2_soft_start_points_are_computed_again(soft_start):
    from acmpc_lib.exercises import ch08

    for H in (1, 10):
        fb = ch08.check_soft_start(soft_start[H][1])
        assert fb.solved is (H == 10)
        # the grader's plan is its own solve (2e-9 rad from the kernel's), so the stiffness
        # agrees to about 1e-4 relative, not digit for digit
        assert same_verdict(ch08.check_soft_start, fb).split(" N/m")[1:] == \
            fb.message.split(" N/m")[1:]
    # forged: the H = 1 point carrying the H = 10 ellipse fools the kernel, not the grader
    forged = dataclasses.replace(soft_start[1][1][0], ellipse=soft_start[10][1][0].ellipse)
    fb = ch08.check_soft_start([forged])
    assert fb.solved and regrade(ch08.check_soft_start, fb)[0] == NOT_YET
    # a controller with a made-up cost-to-go travels as how it was built: the grader builds
    # the plan's own, so the verdict is the genuine H = 1 one
    mpc = soft_start[1][0]
    fake = ACMPC(mpc.plan, dataclasses.replace(mpc.cost_to_go, V=0 * mpc.cost_to_go.V),
                 mpc.config)
    p = dataclasses.replace(soft_start[1][1][0], source=dataclasses.replace(
        soft_start[1][1][0].source, mpc=fake))
    assert regrade(ch08.check_soft_start, ch08.check_soft_start([p]))[0] == NOT_YET
    # a point built by hand has no parameters to compute it from
    bare = dataclasses.replace(forged, source=None)
    assert "no plain-data form" in ch08.check_soft_start([bare]).answer["unencodable"]
    assert _grader_verdict(ch08.check_soft_start,
                           ch08.check_soft_start([bare]).answer)[0] == NOT_YET
