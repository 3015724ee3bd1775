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

import asyncio
import itertools
import os
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from acmpc_lib.errors import ProblemDefinitionError

#: the most local worker processes a sweep starts (2 cores here; see issue 17 on --jobs)
MAX_LOCAL_JOBS = max(1, 4 * (os.cpu_count() or 1))


#: default deadline of the Dask connection: the handshake and the first worker [s]
CONNECT_TIMEOUT_S = 10.0
#: default deadline of each job's result on a Dask cluster [s]
RESULT_TIMEOUT_S = 3600.0


def run_jobs(fn: Callable[..., Any], jobs: Sequence[tuple], *, n_jobs: int | None = None,
             scheduler: Any = None, connect_timeout_s: float = CONNECT_TIMEOUT_S,
             result_timeout_s: float = RESULT_TIMEOUT_S) -> list[Any]:
    """``[fn(*job) for job in jobs]``, in order, run where asked.

    Parameters
    ----------
    fn: a module-level function (it is pickled to the workers).
    jobs: argument tuples, one per job.
    n_jobs: local worker processes (joblib's loky pool); ``None``: one per core, capped
        by the number of jobs; ``1`` runs in this process. Ignored with ``scheduler``.
    scheduler: ``None`` (local), the address of a Dask scheduler (``"tcp://host:8786"``)
        or a ``distributed.Client`` to submit to.
    connect_timeout_s: deadline [s] for reaching the scheduler (connection *and*
        handshake) and for it to have a worker.
    result_timeout_s: deadline [s] for each job's result on the cluster.

    Every network wait has its deadline; a scheduler that does not answer, has no worker or
    does not deliver a result in time raises :class:`ProblemDefinitionError` naming the
    address. An error raised by ``fn`` itself on a worker is re-raised as it is.
    """
    jobs = [tuple(j) for j in jobs]
    if scheduler is not None:
        for name, value in (("connect_timeout_s", connect_timeout_s),
                            ("result_timeout_s", result_timeout_s)):
            if isinstance(value, bool) or not isinstance(value, int | float) \
                    or not 0 < value < float("inf"):
                raise ProblemDefinitionError(f"{name} must be a positive finite number of "
                                             f"seconds, got {value!r}.", term=name)
        return _run_dask(fn, jobs, scheduler, float(connect_timeout_s),
                         float(result_timeout_s))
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


def check_scheduler(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """Reach the Dask scheduler at ``address`` (connection, handshake, at least one worker)
    within ``timeout_s`` and disconnect; raise :class:`ProblemDefinitionError` naming the
    address otherwise. Lets a caller check the scheduler before any work starts."""
    run_jobs(abs, [], scheduler=address, connect_timeout_s=timeout_s,
             result_timeout_s=timeout_s)


_START_HINT = ("start one with `dask scheduler` (and `dask worker ADDRESS`), or drop "
               "--scheduler to run on this machine.")


def _run_dask(fn: Callable[..., Any], jobs: list[tuple], scheduler: Any,
              connect_s: float, result_s: float) -> list[Any]:
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover - dask is pinned in environment.txt
        raise ProblemDefinitionError(
            "a Dask scheduler was given but dask.distributed is not installed.",
            term="scheduler", hint="pip install 'dask[distributed]' (see environment.txt).",
        ) from None
    if isinstance(scheduler, Client):
        return _gather(scheduler, fn, jobs, result_s, str(scheduler.scheduler.address))
    if not isinstance(scheduler, str) or not scheduler.strip():
        raise ProblemDefinitionError(f"the scheduler address must be a non-empty string, got "
                                     f"{scheduler!r}.", term="scheduler",
                                     hint="e.g. tcp://127.0.0.1:8786")
    # an asynchronous client on a fresh event loop of its own thread: every await has a
    # deadline (the synchronous Client's timeout does not cover the handshake), and it also
    # works where a loop is running already (a notebook)
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(1, thread_name_prefix="acmpc-dask") as pool:
        return pool.submit(asyncio.run, _dask_session(fn, jobs, scheduler.strip(), connect_s,
                                                      result_s)).result()


async def _dask_session(fn: Callable[..., Any], jobs: list[tuple], address: str,
                        connect_s: float, result_s: float) -> list[Any]:
    from distributed import Client

    def unreachable(why: str) -> ProblemDefinitionError:
        return ProblemDefinitionError(f"cannot reach the Dask scheduler at {address}: {why}",
                                      term="scheduler", hint=_START_HINT)

    try:
        client = Client(address, asynchronous=True, timeout=f"{connect_s}s",
                        set_as_default=False)
    except Exception as exc:  # noqa: BLE001 - a bad address of any kind: one clean error
        raise unreachable(f"{type(exc).__name__}: {exc}") from None
    try:
        try:
            await asyncio.wait_for(client, connect_s)  # connection and handshake
        except TimeoutError:
            raise unreachable(f"no answer within {connect_s:g} s (connection and "
                              "handshake).") from None
        except Exception as exc:  # noqa: BLE001 - refused, bad protocol, bad address ...
            raise unreachable(f"{type(exc).__name__}: {exc}") from None
        try:
            await asyncio.wait_for(client.wait_for_workers(1), connect_s)
        except TimeoutError:
            raise ProblemDefinitionError(
                f"the Dask scheduler at {address} has no worker (waited {connect_s:g} s).",
                term="scheduler", hint="start one with `dask worker ADDRESS`.") from None
        futures = [client.submit(fn, *job, pure=False) for job in jobs]
        results = []
        for i, future in enumerate(futures):
            try:
                results.append(await asyncio.wait_for(future, result_s))
            except TimeoutError:
                await client.cancel(futures)
                raise ProblemDefinitionError(
                    f"job {i + 1} of {len(jobs)} on the Dask scheduler at {address} gave no "
                    f"result within {result_s:g} s.", term="scheduler",
                    hint="check the workers (`dask worker` logs), or run locally without "
                         "--scheduler.") from None
        return results
    finally:
        try:
            await asyncio.wait_for(client.close(), connect_s)
        except Exception:  # noqa: BLE001, S110 - closing a dead connection may fail
            pass


def _gather(client, fn: Callable[..., Any], jobs: list[tuple], result_s: float,
            address: str) -> list[Any]:
    # pure=False: every job runs (equal arguments must not be merged into one task)
    futures = [client.submit(fn, *job, pure=False) for job in jobs]
    results = []
    for i, future in enumerate(futures):
        try:
            results.append(future.result(timeout=result_s))
        except TimeoutError:
            client.cancel(futures)
            raise ProblemDefinitionError(
                f"job {i + 1} of {len(jobs)} on the Dask scheduler at {address} gave no "
                f"result within {result_s:g} s.", term="scheduler",
                hint="check the workers, or run locally without a scheduler.") from None
    return results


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
                    seeds: tuple[int, ...], overrides: tuple[tuple[str, Any], ...],
                    planned: Any) -> list[SweepRow]:
    """Worker: one controller set up once, run for several seeds on one table offset, on
    ``planned`` (the sweep's one plan)."""
    from acmpc_lib.studies.scenarios import (
        evaluate,
        make_controller,
        make_simulator,
        run_closed_loop,
        scenario_config,
    )

    config = scenario_config(scenario, table_offset=table_offset, H=H, **dict(overrides))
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
    """The job list of :func:`scenario_sweep` (one job: one offset, one H, a few seeds, and
    the sweep's plan, made once here and sent with every job)."""
    from acmpc_lib.studies.scenarios import planned_task, scenario_config

    seeds = [int(s) for s in seeds]
    offsets, horizons = [float(o) for o in offsets], [int(h) for h in horizons]
    if not (seeds and offsets and horizons):
        raise ProblemDefinitionError("a sweep needs at least one offset, seed and horizon.",
                                     term="sweep")
    if int(seeds_per_job) < 1:
        raise ProblemDefinitionError("seeds_per_job must be >= 1.", term="seeds_per_job")
    extra = tuple(sorted(overrides.items()))
    chunks = [tuple(seeds[i:i + seeds_per_job]) for i in range(0, len(seeds), seeds_per_job)]
    planned = planned_task(scenario_config(scenario, **overrides).xi)
    return [(scenario, controller, H, off, part, extra, planned)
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
