"""Sweeps that scale out: independent jobs on a local process pool or a Dask cluster.

A sweep is a list of independent jobs (seeds, table offsets, horizons, ...). Each job is a
call ``fn(*args)`` of a module-level (picklable) function that builds everything it needs
(controllers own their solver workspaces, see :class:`~acmpc_lib.mpc.ACMPC`), so a job's
result does not depend on where or after what it ran: the local run, a process pool and a
Dask cluster give identical results (tested bit for bit).

    from acmpc_lib.studies.sweep import run_jobs, scenario_sweep
    results = run_jobs(fn, [(a, b), (c, d)], n_jobs=2)                 # joblib (loky)
    results = run_jobs(fn, jobs, scheduler="tcp://10.0.0.5:8786")     # Dask distributed
    rows = scenario_sweep(1, offsets=[0, 0.01], seeds=range(4), horizons=[5, 10])

``scheduler`` is the address of a running ``dask.distributed`` scheduler (``dask scheduler``
plus ``dask worker ADDRESS`` on each machine; the workers need this package importable)
or a ``distributed.Client``.
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from acmpc_lib.errors import ProblemDefinitionError

#: the most local worker processes a sweep starts (2 cores here; see issue 17 on --jobs)
MAX_LOCAL_JOBS = max(1, 4 * (os.cpu_count() or 1))


def run_jobs(fn: Callable[..., Any], jobs: Sequence[tuple], *, n_jobs: int | None = None,
             scheduler: Any = None, connect_timeout_s: float = 10.0) -> list[Any]:
    """``[fn(*job) for job in jobs]``, in order, run where asked.

    Parameters
    ----------
    fn: a module-level function (it is pickled to the workers).
    jobs: argument tuples, one per job.
    n_jobs: local worker processes (joblib's loky pool); ``None``: one per core, capped
        by the number of jobs; ``1`` runs in this process. Ignored with ``scheduler``.
    scheduler: ``None`` (local), the address of a Dask scheduler (``"tcp://host:8786"``)
        or a ``distributed.Client`` to submit to.
    connect_timeout_s: how long to wait for the scheduler [s].
    """
    jobs = [tuple(j) for j in jobs]
    if scheduler is not None:
        return _run_dask(fn, jobs, scheduler, connect_timeout_s)
    if n_jobs is None:
        n_jobs = min(os.cpu_count() or 1, len(jobs))
    if isinstance(n_jobs, bool) or int(n_jobs) != n_jobs or not 1 <= n_jobs <= MAX_LOCAL_JOBS:
        raise ProblemDefinitionError(
            f"n_jobs must be an integer in 1..{MAX_LOCAL_JOBS}, got {n_jobs}.", term="n_jobs",
            hint=f"more processes than 4 per core ({os.cpu_count()} here) only add overhead; "
                 "use a Dask scheduler to go beyond one machine.")
    if int(n_jobs) > 1 and len(jobs) > 1:
        from joblib import Parallel, delayed

        return list(Parallel(n_jobs=int(n_jobs))(delayed(fn)(*job) for job in jobs))
    return [fn(*job) for job in jobs]


def _run_dask(fn: Callable[..., Any], jobs: list[tuple], scheduler: Any,
              timeout_s: float) -> list[Any]:
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover - dask is pinned in environment.txt
        raise ProblemDefinitionError(
            "a Dask scheduler was given but dask.distributed is not installed.",
            term="scheduler", hint="pip install 'dask[distributed]' (see environment.txt).",
        ) from None
    if isinstance(scheduler, Client):
        return _gather(scheduler, fn, jobs)
    if not isinstance(scheduler, str) or not scheduler.strip():
        raise ProblemDefinitionError(f"the scheduler address must be a non-empty string, got "
                                     f"{scheduler!r}.", term="scheduler",
                                     hint="e.g. tcp://127.0.0.1:8786")
    try:
        client = Client(scheduler, timeout=f"{float(timeout_s)}s", set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise ProblemDefinitionError(
            f"cannot reach the Dask scheduler at {scheduler}: {exc}", term="scheduler",
            hint="start one with `dask scheduler` (and `dask worker ADDRESS`), or drop "
                 "--scheduler to run on this machine.") from None
    with client:
        return _gather(client, fn, jobs)


def _gather(client, fn: Callable[..., Any], jobs: list[tuple]) -> list[Any]:
    # pure=False: every job runs (equal arguments must not be merged into one task)
    futures = [client.submit(fn, *job, pure=False) for job in jobs]
    return client.gather(futures)


# ---------------------------------------------------------------------- scenario sweeps
@dataclass(frozen=True)
class SweepRow:
    """One closed-loop run of a scenario sweep: its coordinates and its metrics."""

    scenario: int
    controller: str
    table_offset: float
    H: int
    seed: int
    metrics: dict[str, float]


def _scenario_chunk(scenario: int, controller: str, H: int, table_offset: float,
                    seeds: tuple[int, ...], overrides: tuple[tuple[str, Any], ...]
                    ) -> list[SweepRow]:
    """Worker: one controller set up once, run for several seeds on one table offset."""
    from acmpc_lib.studies.scenarios import (
        evaluate,
        make_controller,
        make_simulator,
        planned_task,
        run_closed_loop,
        scenario_config,
    )

    config = scenario_config(scenario, table_offset=table_offset, H=H, **dict(overrides))
    planned = planned_task(config.xi)
    ctrl = make_controller(controller, planned, config, H)
    q0 = None if config.q0_sim is None else np.asarray(config.q0_sim, float)
    rows = []
    for seed in seeds:
        sim = make_simulator(planned, config, int(seed))
        res = run_closed_loop(ctrl, sim, planned.plan.x, planned.problem.prefix, q0=q0,
                              info={"seed": int(seed), "scenario": scenario})
        rows.append(SweepRow(scenario, controller, float(table_offset), int(H), int(seed),
                             evaluate(res, planned, config).as_dict()))
    return rows


def scenario_jobs(scenario: int, *, offsets: Iterable[float], seeds: Iterable[int],
                  horizons: Iterable[int], controller: str = "acmpc",
                  seeds_per_job: int = 5, **overrides: Any) -> list[tuple]:
    """The job list of :func:`scenario_sweep` (one job: one offset, one H, a few seeds)."""
    seeds = [int(s) for s in seeds]
    offsets, horizons = [float(o) for o in offsets], [int(h) for h in horizons]
    if not (seeds and offsets and horizons):
        raise ProblemDefinitionError("a sweep needs at least one offset, seed and horizon.",
                                     term="sweep")
    if int(seeds_per_job) < 1:
        raise ProblemDefinitionError("seeds_per_job must be >= 1.", term="seeds_per_job")
    extra = tuple(sorted(overrides.items()))
    chunks = [tuple(seeds[i:i + seeds_per_job]) for i in range(0, len(seeds), seeds_per_job)]
    return [(scenario, controller, H, off, part, extra)
            for off, H, part in itertools.product(offsets, horizons, chunks)]


def scenario_sweep(scenario: int, *, offsets: Iterable[float] = (0.0,),
                   seeds: Iterable[int] = (0,), horizons: Iterable[int] = (5,),
                   controller: str = "acmpc", n_jobs: int | None = None,
                   scheduler: Any = None, seeds_per_job: int = 5,
                   **overrides: Any) -> list[SweepRow]:
    """Closed-loop runs of ``scenario`` for every (table offset, H, seed), in that order.

    ``overrides`` are further :class:`~acmpc_lib.studies.scenarios.ScenarioConfig` fields
    (e.g. ``rho=2.0``). Runs go through :func:`run_jobs` (``n_jobs`` / ``scheduler``).
    """
    jobs = scenario_jobs(scenario, offsets=offsets, seeds=seeds, horizons=horizons,
                         controller=controller, seeds_per_job=seeds_per_job, **overrides)
    return [row for rows in run_jobs(_scenario_chunk, jobs, n_jobs=n_jobs,
                                     scheduler=scheduler) for row in rows]
