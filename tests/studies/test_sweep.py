"""Sweeps on joblib and on a Dask LocalCluster give the local run's results bit for bit."""

from __future__ import annotations

import math

import pytest

from acmpc_lib.errors import ProblemDefinitionError
from acmpc_lib.studies.sweep import run_jobs, scenario_jobs, scenario_sweep

TIMING = ("max_step_time_s",)


def _power(a: float, b: int) -> float:
    return a ** b


def _comparable(rows):
    return [(r.controller, r.table_offset, r.H, r.seed,
             {k: v for k, v in r.metrics.items() if k not in TIMING}) for r in rows]


def _same_bits(a, b):
    """Equal, NaN equal to NaN (an undefined metric is NaN in both runs)."""
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same_bits(a[k], b[k]) for k in a)
    if isinstance(a, (tuple, list)):
        return len(a) == len(b) and all(_same_bits(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and math.isnan(a):
        return isinstance(b, float) and math.isnan(b)
    return a == b and type(a) is type(b)


@pytest.fixture(scope="module")
def cluster_client():
    distributed = pytest.importorskip("distributed")
    # one in-process worker, reached over TCP on loopback (so an address works too)
    cluster = distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                       protocol="tcp://", host="127.0.0.1",
                                       dashboard_address=None)
    client = distributed.Client(cluster)
    yield client
    client.close()
    cluster.close()


def test_run_jobs_keeps_order_everywhere(cluster_client):
    jobs = [(1.5, b) for b in range(6)]
    expected = [1.5 ** b for b in range(6)]
    assert run_jobs(_power, jobs, n_jobs=1) == expected
    assert run_jobs(_power, jobs, n_jobs=2) == expected
    assert run_jobs(_power, jobs, scheduler=cluster_client) == expected
    address = cluster_client.scheduler.address
    assert run_jobs(_power, jobs, scheduler=address) == expected  # by address, new client


def test_scenario_sweep_is_identical_locally_on_joblib_and_on_dask(cluster_client):
    kw = dict(offsets=[0.0, 0.01], seeds=[0, 1], horizons=[3], seeds_per_job=1)
    local = scenario_sweep(1, n_jobs=1, **kw)
    assert len(local) == 4 and [r.seed for r in local] == [0, 1, 0, 1]
    assert local[0].metrics != local[1].metrics  # the seeds differ: a real sweep
    pool = scenario_sweep(1, n_jobs=2, **kw)
    dask = scenario_sweep(1, scheduler=cluster_client, **kw)
    assert _same_bits(_comparable(local), _comparable(pool))
    assert _same_bits(_comparable(local), _comparable(dask))


def test_run_scenario_on_dask_equals_local(cluster_client):
    from acmpc_lib.studies.scenarios import run_scenario, scenario_config

    cfg = scenario_config(1, H=3)
    local = run_scenario(1, {"acmpc": 3}, cfg, seeds=2, n_jobs=1)
    dask = run_scenario(1, {"acmpc": 3}, cfg, seeds=2, n_jobs=2, scheduler=cluster_client)
    a = [{k: v for k, v in m.as_dict().items() if k not in TIMING} for m in local.metrics["acmpc"]]
    b = [{k: v for k, v in m.as_dict().items() if k not in TIMING} for m in dask.metrics["acmpc"]]
    assert _same_bits(a, b)


def test_sweep_errors_are_explained():
    with pytest.raises(ProblemDefinitionError, match="n_jobs must be an integer"):
        run_jobs(_power, [(1.0, 1)], n_jobs=0)
    with pytest.raises(ProblemDefinitionError, match="n_jobs must be an integer"):
        run_jobs(_power, [(1.0, 1)], n_jobs=10 ** 6)
    with pytest.raises(ProblemDefinitionError, match="at least one offset"):
        scenario_jobs(1, offsets=[], seeds=[0], horizons=[3])
    with pytest.raises(ProblemDefinitionError, match="cannot reach the Dask scheduler"):
        run_jobs(_power, [(1.0, 1)], scheduler="tcp://127.0.0.1:9", connect_timeout_s=0.3)


def _without_timing(d):
    if isinstance(d, dict):
        return {k: _without_timing(v) for k, v in d.items() if k not in TIMING}
    return d


def test_scenario_repeats_are_bit_identical_in_one_process_and_across_jobs():
    """Issue 17.5: same scenario twice in one process, --jobs 1 vs --jobs 2: same metrics."""
    from acmpc_lib.studies.scenarios import run_scenario, scenario_config

    controllers = {"acmpc": 3, "aclqr": 1}
    cfg = scenario_config(3, H=3)
    once = run_scenario(3, controllers, cfg, seeds=3, n_jobs=1).to_json()
    twice = run_scenario(3, controllers, cfg, seeds=3, n_jobs=1).to_json()
    jobs2 = run_scenario(3, controllers, cfg, seeds=3, n_jobs=2).to_json()
    assert _same_bits(_without_timing(once), _without_timing(twice))
    assert _same_bits(_without_timing(once), _without_timing(jobs2))


# longer than the suite's 120 s: a fresh process imports the library, plans the task and runs
# two seeds of scenario 1 (about 5 s on an idle machine, over 30 s on a loaded one), with its
# own 140 s deadline
@pytest.mark.timeout(300)
def test_scenario_cli_gives_the_same_json_in_two_processes(capsys):
    """The CLI's JSON in this worker (after whatever ran here before, --jobs 1) and in a fresh
    process with its own hash seed (--jobs 2, two more processes): the same bits."""
    import json
    import os
    import subprocess
    import sys

    from acmpc_lib.cli import main

    args = ["scenario", "1", "--H", "3", "--seeds", "2", "--controllers", "acmpc", "--json"]
    assert main(args + ["--jobs", "1"]) == 0
    here = json.loads(capsys.readouterr().out)
    cmd = [sys.executable, "-c", "import sys; from acmpc_lib.cli import main; sys.exit(main())"]
    res = subprocess.run(cmd + args + ["--jobs", "2"], capture_output=True, text=True,
                         env=dict(os.environ), timeout=140, check=True)
    assert _same_bits(_without_timing(here), _without_timing(json.loads(res.stdout)))


# ------------------------------------------------ every network wait has a deadline (25.3)
@pytest.fixture(scope="module")
def silent_address():
    """A loopback listener that accepts every connection and never answers."""
    import socket
    import threading

    srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    held = []

    def serve():
        while True:
            try:
                conn, _ = srv.accept()
            except OSError:
                return
            held.append(conn)

    threading.Thread(target=serve, daemon=True).start()
    yield f"127.0.0.1:{srv.getsockname()[1]}"
    srv.close()


@pytest.mark.parametrize("scheme", ["", "tcp://"])
def test_a_silent_scheduler_is_a_clean_error_within_the_deadline(silent_address, scheme):
    import time

    start = time.perf_counter()
    with pytest.raises(ProblemDefinitionError, match=f"{silent_address}: no answer within 0.3 s"):
        run_jobs(_power, [(1.0, 1)], scheduler=scheme + silent_address, connect_timeout_s=0.3)
    assert time.perf_counter() - start < 5.0  # 0.3 s deadline (+ the import of distributed)


@pytest.mark.parametrize("address", ["inproc://127.0.0.1/1", "ucx://127.0.0.1:1",
                                     "tls://127.0.0.1:1", "http://127.0.0.1:1"])
def test_any_scheduler_string_is_a_clean_error(address):
    with pytest.raises(ProblemDefinitionError, match="cannot reach the Dask scheduler at "
                       + address.replace(".", r"\.")):
        run_jobs(_power, [(1.0, 1)], scheduler=address, connect_timeout_s=1.0)


def test_a_scheduler_without_workers_and_a_late_result_are_clean_errors():
    import time

    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=0, processes=False, protocol="tcp://",
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        with pytest.raises(ProblemDefinitionError, match="has no worker"):
            run_jobs(_power, [(1.0, 1)], scheduler=cluster.scheduler_address,
                     connect_timeout_s=0.3)
        cluster.scale(1)
        assert run_jobs(_power, [(2.0, 3)], scheduler=cluster.scheduler_address,
                        connect_timeout_s=10.0) == [8.0]
        # a job of 1 s against a deadline of 0.2 s (the cluster's close waits for the job)
        with pytest.raises(ProblemDefinitionError, match="gave no result within 0.2 s"):
            run_jobs(time.sleep, [(1.0,)], scheduler=cluster.scheduler_address,
                     connect_timeout_s=10.0, result_timeout_s=0.2)
        with distributed.Client(cluster) as client:
            with pytest.raises(ProblemDefinitionError, match="gave no result within 0.2 s"):
                run_jobs(time.sleep, [(1.0,)], scheduler=client, result_timeout_s=0.2)


def test_the_deadlines_must_be_positive_and_finite():
    for bad in (0, -1.0, float("inf"), float("nan"), "5", True):
        with pytest.raises(ProblemDefinitionError, match="positive finite number of seconds"):
            run_jobs(_power, [(1.0, 1)], scheduler="127.0.0.1:1", connect_timeout_s=bad)


def test_the_pids_of_a_run_share_one_executable_reference_with_the_same_numbers(monkeypatch):
    """In one process a run makes the PIDs' noise-free reference loop once for both PIDs;
    each PID then runs exactly as when it is alone in a run and makes its own."""
    from acmpc_lib.studies import scenarios

    made = []
    real = scenarios.executable_reference
    monkeypatch.setattr(scenarios, "executable_reference",
                        lambda *a, **kw: made.append(1) or real(*a, **kw))
    cfg = scenarios.scenario_config(3)
    both = scenarios.run_scenario(3, {"pid": None, "pid_ct": None}, cfg, seeds=2, n_jobs=1)
    assert len(made) == 1
    for name in ("pid", "pid_ct"):
        alone = scenarios.run_scenario(3, {name: None}, cfg, seeds=2, n_jobs=1)
        assert _same_bits(_without_timing(alone.to_json()["controllers"][name]),
                          _without_timing(both.to_json()["controllers"][name]))
    assert len(made) == 3
