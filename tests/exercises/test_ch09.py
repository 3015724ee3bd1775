"""Exercise checks of chapter 9: verdicts on synthetic runs, malformed answers without a
simulation, the chapter's own default against 9.1's requirement, and the hand-over (the
grader gets the settings and re-runs the study itself)."""

import json

import numpy as np
import pytest

from acmpc_lib.controllers.sliding_extension import SlidingExtensionConfig
from acmpc_lib.course.grade import NOT_YET, _grader_verdict
from acmpc_lib.exercises.ch09 import (
    REQUIRED_MEAN_FORCE,
    _press_verdict,
    _reconciliation_verdict,
    check_lower_table_force,
    check_reconciliation_mode,
    force_limit,
)
from acmpc_lib.studies.sliding import OffsetRun, run_offset_study

LIMIT = 7000.0


def _run(offset, fraction, fmax, seed=0, fmean=None):
    fmean = 0.5 * fmax if fmean is None else fmean
    return OffsetRun("acmpc_extended", offset, seed, fraction, fmean, fmax, fmax, 0.05,
                     0.01, np.zeros(1), np.zeros(1))


def test_press_verdict_on_synthetic_runs():
    good = [_run(-0.03, 0.96, 6000.0, s, fmean=2100.0) for s in range(3)]
    fb = _press_verdict(good, 2100.0, 1800.0, LIMIT)
    assert fb.solved and "largest force of 6000 N" in fb.message
    weak = good[:2] + [_run(-0.03, 0.96, 5000.0, 2, fmean=1550.0)]   # one seed presses softly
    fb = _press_verdict(weak, 1500.0, 800.0, LIMIT)
    assert not fb.solved and "mean pressing force in the phase is 1550 N" in fb.message
    assert "about F_target" in fb.message
    hard = good[:2] + [_run(-0.03, 0.96, 8600.0, 2, fmean=2100.0)]
    fb = _press_verdict(hard, 2000.0, 800.0, LIMIT)
    assert not fb.solved and "exceeds the limit" in fb.message and "2.5 m/s" in fb.message
    bounce = good[:2] + [_run(-0.03, 0.81, 6000.0, 2, fmean=2100.0)]
    fb = _press_verdict(bounce, 2100.0, 1800.0, LIMIT)
    assert not fb.solved and "only 81%" in fb.message and "bounces" in fb.message
    fb = _press_verdict([_run(0.05, 0.96, 2700.0)], 2100.0, 1800.0, LIMIT)
    assert not fb.solved and "no finite" in fb.message
    fb = _press_verdict([_run(-0.03, np.nan, 2700.0)], 2100.0, 1800.0, LIMIT)
    assert not fb.solved and "no finite" in fb.message


@pytest.mark.parametrize(("answer", "words"), [
    ((None,), "still None"), (("strong",), "string"), ((np.nan,), "not a finite"),
    ((1e9,), "out of range"), ((-5.0,), "out of range"), ((0.0,), "out of range"),
    ((np.array([1.0, 2.0]),), "collection"), ((2000.0, "soft"), "normal_damping"),
    ((2000.0, -1.0), "out of range"), ((2000.0, 1e9), "out of range"),
    ((2000.0, np.inf), "not a finite")])
def test_lower_table_force_malformed_answers_are_told_without_a_simulation(answer, words):
    fb = check_lower_table_force(*answer)
    assert not fb.solved and words in fb.message


def test_the_chapter_default_presses_too_softly():
    # the extension's default target force (1.5 kN) cannot meet a 2 kN mean: the regulator
    # presses with about F_target; one seed (0.9 s) shows it
    default = SlidingExtensionConfig()
    assert default.target_force < REQUIRED_MEAN_FORCE
    runs = run_offset_study([-0.03], (0,), extension=default, controllers=("acmpc_extended",))
    assert [r.controller for r in runs] == ["acmpc_extended"]
    fb = _press_verdict(runs, default.target_force, default.normal_damping, force_limit())
    assert not fb.solved and "below the required" in fb.message
    assert abs(runs[0].force_mean / default.target_force - 1) < 0.1


def test_force_limit_is_the_thesis_s_largest_scenario_4_force():
    from pathlib import Path

    ref = json.loads((Path(__file__).resolve().parents[2] / "data" /
                      "thesis_reference.json").read_text())
    assert force_limit() == ref["scenario4"]["table_up_0.05"]["contact_force_max"]


def test_reconciliation_verdict_on_synthetic_runs():
    project = [_run(-0.03, 0.96, 2700.0), _run(0.05, 1.0, 1700.0)]
    fb = _reconciliation_verdict(project, "project")
    assert fb.solved and "projecting" in fb.message
    adapt = [_run(-0.03, 0.0, 0.0), _run(0.05, 1.0, 1650.0)]  # the lower table is never found
    fb = _reconciliation_verdict(adapt, "adapt")
    assert not fb.solved and "lower table" in fb.message and "project" not in fb.message
    fb = _reconciliation_verdict(project[:1], "project")
    assert not fb.solved and "need runs of the extension" in fb.message
    fb = _reconciliation_verdict([_run(-0.03, 0.96, 2700.0), _run(0.05, 0.5, 1700.0)], "adapt")
    assert not fb.solved and "higher table" in fb.message


@pytest.mark.parametrize(("mode", "words"), [
    (None, "still None"), ("both", "not one of"), (3, "not one of"), (["project"], "not one of")])
def test_reconciliation_mode_malformed(mode, words):
    fb = check_reconciliation_mode(mode)
    assert not fb.solved and words in fb.message


def test_the_grader_gets_settings_and_runs_the_study_itself():
    # the payload holds only the student's settings; no simulation for these (malformed)
    for check, args in ((check_lower_table_force, ("strong",)),
                        (check_reconciliation_mode, (None,))):
        fb = check(*args)
        answer = json.loads(json.dumps(fb.answer, allow_nan=False))
        assert answer["args"] == list(args)
        assert _grader_verdict(check, answer) == (NOT_YET, fb.message)
    # a study's results in place of the choice (as a forged payload would carry) do not score
    forged = {"check": "check_reconciliation_mode",
              "args": [{"$dict": [["mode", "project"], ["solved", True]]}], "kwargs": {}}
    assert _grader_verdict(check_reconciliation_mode, forged)[0] == NOT_YET


def test_force_limit_is_found_where_a_sandboxed_kernel_sees_the_data(tmp_path, monkeypatch):
    # the grader's sandbox mounts the library and data/ apart: the limit is then looked up
    # from the current folder up, as the chapters look for their data
    import acmpc_lib.exercises.ch09 as ch09
    from acmpc_lib.errors import ACMPCError

    monkeypatch.setattr(ch09, "__file__", str(tmp_path / "lib" / "acmpc_lib" / "exercises" /
                                              "ch09.py"))
    (tmp_path / "notebooks").mkdir()
    monkeypatch.chdir(tmp_path / "notebooks")
    with pytest.raises(ACMPCError, match="cannot be read"):
        force_limit()
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "thesis_reference.json").write_text(json.dumps(
        {"scenario4": {"table_up_0.05": {"contact_force_max": 1234.5}}}))
    assert force_limit() == 1234.5


@pytest.mark.parametrize("controllers", [("pid",), (), ("acmpc", "nmpc")])
def test_run_offset_study_names_an_unknown_controller(controllers):
    from acmpc_lib.errors import ProblemDefinitionError

    with pytest.raises(ProblemDefinitionError, match="must name some of"):
        run_offset_study([-0.03], (0,), controllers=controllers)


def test_a_diverging_force_law_gets_a_verdict_in_words():
    # a damper far past the sampled feedback's stability bound: the loop blows up in the
    # first milliseconds (three short runs)
    fb = check_lower_table_force(2000.0, 1e5)
    assert not fb.solved and "closed loop fails" in fb.message and "diverges" in fb.message
    assert "Traceback" not in fb.message
