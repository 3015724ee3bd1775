"""CompiledSteps(directory=...): compiled step maps written to a folder and read back by
controllers that never compiled them, with the same results bit for bit; and the
reduction of cvxpy's auxiliary variables against its sparse-algebra twin."""

from __future__ import annotations

import pickle
import warnings
from importlib import metadata

import cvxpy as cp
import numpy as np
import pytest

from acmpc_lib.errors import CompiledStoreWarning, ProblemDefinitionError
from acmpc_lib.mpc import ACMPC, CompiledSteps, MPCConfig, build_cost_to_go
from acmpc_lib.mpc import store as store_module
from acmpc_lib.mpc.store import CompiledStore
from acmpc_lib.studies.shooting import forward_shoot
from acmpc_lib.tasks.sliding import TaskConfig, generate_trajectory


@pytest.fixture(scope="module")
def planned():
    res = generate_trajectory(TaskConfig(xi=0.025))
    start = res.problem.prefix + np.array([[0.02, -0.01], [0.02, -0.01]])  # off the plan
    return res.plan, res.problem, start


def _shoot(plan, ctg, start, compiled, **cfg):
    return forward_shoot(ACMPC(plan, ctg, MPCConfig(H=4, **cfg), compiled=compiled), start)


@pytest.mark.parametrize("mode", ["penalised", "exact"])
def test_maps_read_from_the_folder_give_the_compiled_run_bit_for_bit(planned, tmp_path, mode):
    plan, problem, start = planned
    ctg = build_cost_to_go(problem, plan, mode=mode)
    reference = _shoot(plan, ctg, start, CompiledSteps())
    writer = CompiledSteps(directory=tmp_path)
    written = _shoot(plan, ctg, start, writer)
    n = len(writer.problems)
    assert writer.store.counts == {"loaded": 0, "compiled": n, "saved": n, "rejected": 0,
                                   "unwritten": 0}
    assert len(list(tmp_path.glob("*.npz"))) == n and not list(tmp_path.glob("*.tmp"))
    reader = CompiledSteps(directory=tmp_path)  # new Parameters: other cvxpy ids
    read = _shoot(plan, ctg, start, reader)
    assert reader.store.counts == {"loaded": n, "compiled": 0, "saved": 0, "rejected": 0,
                                   "unwritten": 0}
    # read maps need no cvxpy problem (a process that reads them all never imports cvxpy)
    assert not any("problem" in step.__dict__ for step in reader.problems.values())
    for run in (written, read):
        assert np.array_equal(run.x, reference.x) and run.cost == reference.cost
    # the maps themselves: every array as compiled
    for key, step in writer.problems.items():
        a, b = step.compiled.arrays(), reader.problems[key].compiled.arrays()
        assert a.keys() == b.keys()
        assert all(np.array_equal(a[name], b[name]) for name in a)
        ra, rb = step.compiled.reduction, reader.problems[key].compiled.reduction
        assert all(getattr(ra, f).dtype == getattr(rb, f).dtype for f in type(ra).FIELDS)


def test_a_students_term_is_never_written(planned, tmp_path):
    plan, problem, start = planned
    ctg = build_cost_to_go(problem, plan)
    store = CompiledSteps(directory=tmp_path)
    ACMPC(plan, ctg, MPCConfig(H=3, extra_cost=lambda x: cp.sum_squares(x[:, 1])),
          compiled=store).setup()
    assert store.store.counts["saved"] == 0 and not list(tmp_path.iterdir())


def test_an_unusable_file_is_compiled_again_with_a_warning(planned, tmp_path):
    plan, problem, start = planned
    ctg = build_cost_to_go(problem, plan)
    reference = _shoot(plan, ctg, start, CompiledSteps(directory=tmp_path))
    files = sorted(tmp_path.glob("*.npz"))
    files[0].write_bytes(b"not a zip file")
    np.savez(files[1], x_cols=np.arange(3))  # a readable file that does not fit
    again = CompiledSteps(directory=tmp_path)
    with pytest.warns(CompiledStoreWarning, match="compiling it again") as caught:
        run = _shoot(plan, ctg, start, again)
    assert len(caught) == 2 and np.array_equal(run.x, reference.x)
    assert again.store.counts["rejected"] == 2 and again.store.counts["saved"] == 2
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # replaced: read without complaint now
        _shoot(plan, ctg, start, CompiledSteps(directory=tmp_path))


def test_other_code_or_libraries_read_other_files(planned, tmp_path, monkeypatch):
    plan, problem, start = planned
    ctg = build_cost_to_go(problem, plan)
    first = CompiledSteps(directory=tmp_path)
    _shoot(plan, ctg, start, first)
    step = next(iter(first.problems.values()))
    real = store_module._version
    monkeypatch.setattr(store_module, "_version",
                        lambda p: real(p) + (".other" if p == "cvxpy" else ""))
    other_cvxpy = CompiledStore(tmp_path)
    paths = [other_cvxpy.path(step)]  # the name is fixed when first asked for
    monkeypatch.undo()
    monkeypatch.setattr(store_module, "_SOURCES", store_module._SOURCES[:-1])  # other code
    other_code = CompiledStore(tmp_path)
    paths.append(other_code.path(step))
    monkeypatch.undo()
    assert first.store.path(step).exists() and CompiledStore(tmp_path).path(step).exists()
    for other, path in zip((other_cvxpy, other_code), paths, strict=True):
        assert path != first.store.path(step) and not path.exists()
        assert other.load(step) is None and other.counts["rejected"] == 0


def test_the_versions_in_the_name_are_the_installed_ones():
    """A package's ``__version__`` (taken when it is imported) is its installed version, the
    one its metadata gives (taken when it is not: cvxpy in a process that only reads)."""
    import importlib

    for package in store_module._PACKAGES:
        importlib.import_module(package)
        assert store_module._version(package) == metadata.version(package), package


def test_a_copy_for_a_worker_keeps_the_folder_not_the_problems(planned, tmp_path):
    plan, problem, start = planned
    ctg = build_cost_to_go(problem, plan)
    store = CompiledSteps(directory=tmp_path)
    _shoot(plan, ctg, start, store)
    for copy in (store.fresh(), pickle.loads(pickle.dumps(store.fresh()))):
        assert copy.directory == tmp_path and not copy.problems
        assert copy.store.counts == dict.fromkeys(copy.store.counts, 0)


def test_a_folder_that_cannot_be_written_is_the_librarys_error(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(ProblemDefinitionError, match="cannot write compiled steps") as err:
        CompiledSteps(directory=blocker / "sub")
    assert err.value.term == "directory"
    with pytest.raises(ProblemDefinitionError, match="must be a path"):
        CompiledSteps(directory=3)


def test_the_reduction_equals_its_sparse_algebra_twin(planned):
    """The index plans of Reduction.matrices against the same reduction as sparse products,
    on random data in every step's pattern (both penalised and exact cost-to-go)."""
    plan, problem, _ = planned
    rng = np.random.default_rng(0)
    for mode in ("penalised", "exact"):
        ctrl = ACMPC(plan, build_cost_to_go(problem, plan, mode=mode), MPCConfig(H=5)).setup()
        for ws in ctrl._work:
            red, maps = ws.reduction, ws.maps
            P = rng.standard_normal(len(maps.P_indices))
            A = rng.standard_normal(len(maps.A_indices))
            fast, slow = red.matrices(maps, P, A), red.matrices_reference(maps, P, A)
            scale = np.max(np.abs(slow[0]))
            assert np.max(np.abs(fast[0] - slow[0])) <= 1e-14 * scale
            assert np.array_equal(fast[1], slow[1]) and np.array_equal(fast[3], slow[3])
            M = red.m_matrix(fast[2])
            assert abs(M - slow[2]).max() <= 1e-15 * abs(slow[2]).max()
            for w in (rng.standard_normal(len(red.E)), rng.standard_normal((len(red.E), 3))):
                ref = slow[2].T @ w
                assert np.max(np.abs(red.mt_dot(fast[2], w) - ref)) <= 1e-14 * np.max(
                    np.abs(ref), initial=1.0)


def test_the_studies_default_folder_follows_the_environment(tmp_path, monkeypatch):
    monkeypatch.setenv("ACMPC_COMPILED_DIR", str(tmp_path / "compiled"))
    assert CompiledSteps.default().directory == tmp_path / "compiled"
    monkeypatch.setenv("ACMPC_COMPILED_DIR", "")
    assert CompiledSteps.default().directory is None  # switched off: compile in memory
    monkeypatch.delenv("ACMPC_COMPILED_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    assert store_module.default_directory() == tmp_path / "cache" / "acmpc" / "compiled"
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv("ACMPC_COMPILED_DIR", str(blocker / "sub"))
    with pytest.warns(CompiledStoreWarning, match="ACMPC_COMPILED_DIR"):
        assert CompiledSteps.default().directory is None


def test_a_scenario_without_compiled_fills_the_default_folder(tmp_path, monkeypatch):
    from acmpc_lib.studies.scenarios import ScenarioConfig, planned_task, run_scenario

    monkeypatch.setenv("ACMPC_COMPILED_DIR", str(tmp_path))
    cfg = ScenarioConfig(noise_sigma=0.0)
    assert cfg.backend == "cvxpy"
    run = run_scenario(1, {"acmpc_h2": 2}, cfg, n_jobs=1, planned=planned_task(cfg.xi))
    assert list(tmp_path.glob("*.npz")) and run.metrics["acmpc_h2"]


def test_a_folder_only_read_serves_and_is_never_written(planned, tmp_path):
    plan, problem, start = planned
    ctg = build_cost_to_go(problem, plan)
    shared = tmp_path / "graders"
    reference = _shoot(plan, ctg, start, CompiledSteps(directory=shared))
    before = sorted(p.name for p in shared.iterdir())
    assert all(p.stat().st_mode & 0o044 == 0o044 for p in shared.iterdir())  # others read
    own = CompiledSteps(directory=tmp_path / "own", also_read=(shared,))
    run = _shoot(plan, ctg, start, own)
    assert np.array_equal(run.x, reference.x)
    assert own.store.counts["loaded"] == len(before) and own.store.counts["compiled"] == 0
    assert sorted(p.name for p in shared.iterdir()) == before
    assert not list((tmp_path / "own").iterdir())
    copy = pickle.loads(pickle.dumps(own.fresh()))
    assert copy.also_read == (shared,)
