"""Evaluation of the sliding extension against plain ACMPC on a misplaced table (chapter 9).

For every simulator table offset ``d`` [m] (positive = table higher than the controller
believes) and noise seed, scenario 4 is run with ``acmpc`` (H = 5, rho = 1) and with
``acmpc_extended`` (the same MPC inside :class:`~acmpc_lib.controllers.sliding_extension.
SlidingExtension`). Metrics (definitions in :mod:`acmpc_lib.studies.metrics`): fraction of
the planned sliding phase in contact, mean / max contact force in that phase [N], the largest
force of the whole run [N] (impacts before the phase included), task cost, final joint error [rad].
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from acmpc_lib.controllers.sliding_extension import SlidingExtension, SlidingExtensionConfig

CONTROLLERS = ("acmpc", "acmpc_extended")


@dataclass(frozen=True)
class OffsetRun:
    """One closed-loop run of the study.

    Attributes
    ----------
    controller: ``"acmpc"`` or ``"acmpc_extended"``; offset: table offset [m]; seed.
    sliding_fraction: share of the planned sliding steps in contact.
    force_mean, force_max: contact force in the planned sliding phase [N].
    force_max_run: largest contact force of the whole run [N].
    cost: task cost of the measured trajectory; final_error: ``max |q(T tau) - x*_{T-1}|``
        [rad].
    times, force: ``(N,)`` simulation instants [s] and contact force [N] (for plots).
    """

    controller: str
    offset: float
    seed: int
    sliding_fraction: float
    force_mean: float
    force_max: float
    force_max_run: float
    cost: float
    final_error: float
    times: np.ndarray
    force: np.ndarray


def run_offset_study(offsets: Sequence[float], seeds: Sequence[int] = (0,), *,
                     extension: SlidingExtensionConfig | None = None, H: int = 5,
                     noise_sigma: float = 25.0, xi: float = 0.025,
                     controllers: Sequence[str] = CONTROLLERS) -> list[OffsetRun]:
    """Run plain ACMPC and the extension for every offset [m] and seed (sequentially).

    The extension's contact sensor (used by ``mode="adapt"``) reads the simulator's normal
    force at the last control instant. ``controllers``: which of :data:`CONTROLLERS` to run
    (the exercise checks of chapter 9 run only ``"acmpc_extended"``).
    """
    from acmpc_lib.errors import ProblemDefinitionError

    unknown = [n for n in controllers if n not in CONTROLLERS]
    if unknown or not controllers:
        raise ProblemDefinitionError(f"controllers = {list(controllers)!r} must name some of "
                                     f"{CONTROLLERS}.", term="controllers",
                                     hint=f"pass a subset of {CONTROLLERS}.")
    from acmpc_lib.studies.scenarios import (
        evaluate,
        make_controller,
        make_simulator,
        planned_task,
        run_closed_loop,
        scenario_config,
    )

    planned = planned_task(xi)
    c = planned.task.config
    plan = planned.plan
    out = []
    for offset in offsets:
        config = scenario_config(4, table_offset=float(offset), H=H, noise_sigma=noise_sigma,
                                 xi=xi)
        plain = make_controller("acmpc", planned, config)
        current: list = [None]  # the running simulator, read by the contact sensor
        extended = SlidingExtension(
            make_controller("acmpc", planned, config), c.arm, plan.x, plan.problem.prefix,
            c.table_height, c.tau, extension,
            contact_sensor=lambda current=current: float(current[0].log.contact_force[-1]))
        extended.setup()
        for name, ctrl in zip(CONTROLLERS, (plain, extended), strict=True):
            if name not in controllers:
                continue
            for seed in seeds:
                sim = make_simulator(planned, config, int(seed))
                current[0] = sim
                res = run_closed_loop(ctrl, sim, plan.x, plan.problem.prefix)
                m = evaluate(res, planned, config)
                out.append(OffsetRun(
                    name, float(offset), int(seed), m.sliding_fraction, m.contact_force_mean,
                    m.contact_force_max, float(np.max(res.contact_force_fine, initial=0.0)),
                    m.cost, float(np.max(np.abs(res.q[-1] - plan.x[-1]))), res.times_fine,
                    res.contact_force_fine))
    return out


def study_table(runs: Sequence[OffsetRun]) -> list[dict[str, float | str]]:
    """One row per (controller, offset): means over the seeds, worst cases (min fraction,
    max forces and final error)."""
    rows = []
    keys = sorted({(r.controller, r.offset) for r in runs},
                  key=lambda k: (CONTROLLERS.index(k[0]) if k[0] in CONTROLLERS else 9, k[1]))
    for name, offset in keys:
        sel = [r for r in runs if r.controller == name and r.offset == offset]
        rows.append({
            "controller": name, "offset": offset, "seeds": len(sel),
            "sliding_fraction_mean": float(np.mean([r.sliding_fraction for r in sel])),
            "sliding_fraction_min": float(np.min([r.sliding_fraction for r in sel])),
            "force_mean": float(np.mean([r.force_mean for r in sel])),
            "force_max": float(np.max([r.force_max for r in sel])),
            "force_max_run": float(np.max([r.force_max_run for r in sel])),
            "cost": float(np.mean([r.cost for r in sel])),
            "final_error_max": float(np.max([r.final_error for r in sel])),
        })
    return rows


@dataclass(frozen=True)
class TargetCheck:
    """The chapter-9 target per offset in the target range (see :func:`check_targets`)."""

    offset: float
    contact_ok: bool
    force_ok: bool
    final_ok: bool
    sliding_fraction_min: float
    force_max: float
    final_error_max: float

    @property
    def ok(self) -> bool:
        return self.contact_ok and self.force_ok and self.final_ok


def check_targets(runs: Sequence[OffsetRun], *, force_limit: float,
                  offset_range: tuple[float, float] = (-0.03, 0.05), min_fraction: float = 0.9,
                  final_tol: float = 0.01) -> list[TargetCheck]:
    """The extension's target at every offset in ``offset_range`` [m], worst seed:
    contact for ``>= min_fraction`` of the planned sliding phase, in-phase maximum force
    below ``force_limit`` [N], final joint error below ``final_tol`` [rad]."""
    out = []
    for row in study_table([r for r in runs if r.controller == "acmpc_extended"]):
        if not offset_range[0] - 1e-9 <= row["offset"] <= offset_range[1] + 1e-9:
            continue
        out.append(TargetCheck(
            float(row["offset"]), row["sliding_fraction_min"] >= min_fraction,
            row["force_max"] < force_limit, row["final_error_max"] < final_tol,
            float(row["sliding_fraction_min"]), float(row["force_max"]),
            float(row["final_error_max"])))
    return out
