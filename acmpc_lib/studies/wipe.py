"""The UR5 wipes a table in the closed loop (chapter 12): scenario 3 on six joints.

    planned = plan_wipe()                       # the offline part, at WIPE_TAU
    run = wipe_scenario(planned, seed=0)        # Table 5.1's controllers, the push on the tool
    use = torque_use(planned)                   # (6,) the plan's peak torque / rating

The task is :func:`~acmpc_lib.tasks.ur5.ur5_wipe_task`; the closed loop is the thesis's
scenario 3 (:func:`~acmpc_lib.studies.scenarios.run_scenario`) with what a six-axis arm
changes, each for a stated reason (numbers in :mod:`acmpc_lib.tasks.ur5`):

* **Period** ``WIPE_TAU = 0.025`` s (the 50 steps take 1.25 s): at the thesis's 0.01 s
  the 0.5 s swing asks twice the UR5's rated shoulder torque; at 0.025 s the plan stays
  within every rating (:func:`torque_use`; chapter 12's Exercise 12.2 asks for the shortest
  period at which it does), and so do the closed loops' torques, whose largest is the first
  period's start from rest.
* **Noise per joint**: ``NOISE_FRACTION`` of each joint's rated torque (0.75 N m on joints
  1-3, 0.14 N m on the wrist). One number for every joint, as on the thesis's two-link arm,
  would shake the wrist, whose inertia is about a hundred times the shoulder's smaller.
* **The push** ``PUSH_FORCE`` on the tool during ``PUSH_WINDOW`` (the thesis's 0.07-0.08 s),
  along the table against the wipe's motion: a 3-D force (the thesis's is planar).
* **PID bandwidth**: ``omega tau`` kept at the thesis's ``2 pi 5 Hz x 10 ms`` (the PID's
  loop gain per period), so ``omega = 2 pi 2 Hz`` at 25 ms; the thesis's 5 Hz makes both
  PIDs unstable on the UR5 at 40 ms.
* **Band of** ``t_b``: ``WIPE_TOLERANCE = 0.02`` rad; the push moves the UR5's joints a few
  hundredths of a radian, so the thesis's 0.05 rad would count most controllers as never
  leaving the band.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from acmpc_lib.arm.transcription import trajectory_torques
from acmpc_lib.errors import ProblemDefinitionError
from acmpc_lib.studies.scenarios import (
    PlannedTask,
    ScenarioConfig,
    ScenarioRun,
    plan_task,
    run_scenario,
    scenario_config,
    scenario_controllers,
)
from acmpc_lib.tasks.ur5 import NOISE_FRACTION, PUSH_FORCE, PUSH_WINDOW, WIPE_TAU, ur5_wipe_task

#: The band of ``t_b`` in joint space [rad] (module docstring).
WIPE_TOLERANCE = 0.02
#: The thesis's PID bandwidth times its period: ``2 pi 5 Hz x 0.01 s``.
PID_OMEGA_TAU = 2 * np.pi * 5.0 * 0.01


def plan_wipe(arm: Any = None, tau: float = WIPE_TAU, **overrides: Any) -> PlannedTask:
    """Plan the UR5's wipe at period ``tau`` [s] (default the wipe's, ``WIPE_TAU``) and build
    its cost-to-go (nothing cached).

    ``arm``: a six-joint 3-D arm (default a fresh ``course_robot("ur5")``); ``overrides``:
    other :class:`~acmpc_lib.tasks.sliding.TaskConfig` fields (``xi``, ``T``...)."""
    return plan_task(ur5_wipe_task(arm, tau=tau, **overrides))


def wipe_config(planned: PlannedTask, scenario: int = 3, **overrides: Any) -> ScenarioConfig:
    """The :class:`ScenarioConfig` of scenario 1, 3 or 4 for the wipe of ``planned`` (module
    docstring): the noise per joint from the arm's torque ratings, the PID's bandwidth for
    the plan's period and the band, and in scenario 3 the push on the tool (scenario 4 moves
    the simulator's table as for the thesis's arm). ``overrides`` replace any field
    (``noise_sigma=0.0``...); ``None`` values are ignored, as by :func:`scenario_config`.
    Scenario 2 starts the simulator at the two-link arm's pose and is refused."""
    if scenario not in (1, 3, 4):
        raise ProblemDefinitionError(
            f"scenario {scenario} has no version on the wipe: scenario 2 starts the simulator "
            "at the two-link arm's pose (1.3, -0.26) rad.", term="scenario",
            hint="run scenario 1, 3 or 4 on this arm.")
    c = planned.task.config
    fields: dict[str, Any] = {
        "xi": c.xi, "noise_sigma": tuple(NOISE_FRACTION * _ratings(c.arm, "wipe_config")),
        "pid_omega": PID_OMEGA_TAU / float(c.tau), "tolerance": WIPE_TOLERANCE}
    if scenario == 3:
        fields.update(disturbance_force=PUSH_FORCE, disturbance_window=PUSH_WINDOW)
    fields.update({k: v for k, v in overrides.items() if v is not None})
    return scenario_config(scenario, **fields)


def scenario_config_for(planned: PlannedTask, scenario: int, **overrides: Any
                        ) -> ScenarioConfig:
    """The configuration of ``scenario`` for the arm of ``planned``: the thesis's
    (:func:`scenario_config`) on a planar arm, the wipe's (:func:`wipe_config`) on an arm
    with a 3-D contact point."""
    if int(planned.task.config.arm.dim) == 3:
        return wipe_config(planned, scenario, **overrides)
    return scenario_config(scenario, **overrides)


def wipe_scenario(planned: PlannedTask, *, seed: int = 0, seeds: int = 1,
                  controllers: dict[str, int | None] | None = None, n_jobs: int | None = 1,
                  **overrides: Any) -> ScenarioRun:
    """Run ``controllers`` (default: scenario 3's, Table 5.1) on the wipe of ``planned``
    for seeds ``seed .. seed + seeds - 1`` with :func:`wipe_config` (``overrides``)."""
    return run_scenario(3, dict(scenario_controllers(3) if controllers is None else controllers),
                        wipe_config(planned, 3, **overrides), seed=seed, seeds=seeds,
                        n_jobs=n_jobs, planned=planned)


def torque_use(planned: PlannedTask, tau: float | None = None) -> np.ndarray:
    """``(n,)`` each joint's largest plan torque over its rating (1 is the rating): the
    centred inverse dynamics of the plan's positions
    (:func:`~acmpc_lib.arm.transcription.trajectory_torques`) at period ``tau`` [s]
    (default the plan's). The positions of the plan do not depend on ``tau``: its cost has no
    ``tau`` in it (``tests/studies/test_wipe.py`` re-plans to check), so one plan answers
    for every period."""
    c = planned.task.config
    tau = float(c.tau) if tau is None else tau
    u = trajectory_torques(c.arm, planned.problem.prefix, planned.plan.x, tau)
    return np.max(np.abs(u), axis=0) / _ratings(c.arm, "torque_use")


def _ratings(arm: Any, term: str) -> np.ndarray:
    torque = arm.joint_limits.torque
    if torque is None:
        raise ProblemDefinitionError(
            f"{arm!r} states no torque ratings (its URDF's effort limits).", term=term,
            hint="give every joint a positive effort limit, or pass noise_sigma yourself.")
    return np.asarray(torque, float)
