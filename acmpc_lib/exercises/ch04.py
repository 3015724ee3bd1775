"""Exercise checks of chapter 4 (modelling the two-link arm).

* 4.1 ``check_static_torque``: the EE carries a tool (heavier sphere); predict the torque that
  holds the arm at rest on the table while it presses with a given force. Checked by
  simulating that torque: the arm must not move.
* 4.2 ``check_stiffness_for_step``: choose table constants for which a single RK4 step per
  10 ms control period is stable, yet as stiff as possible (at least half the largest stable
  stiffness at the same damping ratio). Checked with the linearised contact mode and a
  simulation.
"""

from __future__ import annotations

import re

import numpy as np

from acmpc_lib.arm.contact import TableContact, effective_mass, stable_step_size
from acmpc_lib.arm.robot import TwoLinkArm
from acmpc_lib.arm.simulator import simulate
from acmpc_lib.errors import ACMPCError, SimulationDivergedError, SolverError
from acmpc_lib.exercises import ExerciseFeedback, correct, handover, not_yet
from acmpc_lib.exercises.answers import AnswerError, parse_array, parse_number, require_type

TOOL_MASS = 8.4
"""End-effector mass [kg] with the 3 kg tool of exercise 4.1."""
PRESS_FORCE = 150.0
"""Normal force [N] the EE presses on the table with in exercise 4.1."""
TABLE_X = 0.3
"""x-position [m] of the EE centre on the table in exercise 4.1."""
CONTROL_PERIOD = 0.01
"""The control period [s] of exercise 4.2: one RK4 step per period."""


def _divergence(err: ACMPCError) -> str:
    """The physical part of a :class:`SimulationDivergedError`: ``"after 0.12 s (the
    end-effector is 0.12 m inside the table ...)"``; the whole message if it has another form."""
    m = re.search(r"diverged at t = (\S+) s \(RK4 substep [^)]*\): (.*?); ", err.bare_message)
    if m is None:
        return f"({err.bare_message})"
    return f"after {float(m.group(1)):.3g} s ({m.group(2)})"


def pose_on_table(arm: TwoLinkArm, x: float, y: float, elbow: int = 1) -> np.ndarray:
    """Inverse kinematics of the EE centre ``(x, y)`` [m]; ``elbow=+1`` bends ``q2 > 0``."""
    l1, l2 = arm.params.l1, arm.params.l2
    c2 = np.clip((x * x + y * y - l1**2 - l2**2) / (2 * l1 * l2), -1.0, 1.0)
    q2 = elbow * np.arccos(c2)
    q1 = np.arctan2(x, -y) - np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2))
    return np.array([q1, q2])


def exercise_41_pose(arm: TwoLinkArm, table: TableContact) -> np.ndarray:
    """The pose of exercise 4.1: EE at ``TABLE_X``, sunk ``PRESS_FORCE / k`` into the table."""
    return pose_on_table(arm, TABLE_X, table.height - PRESS_FORCE / table.stiffness)


@handover
def check_static_torque(arm: TwoLinkArm, u_pred: np.ndarray,
                        table: TableContact | None = None) -> ExerciseFeedback:
    """Exercise 4.1: does ``u_pred`` [N m] hold the tool-carrying arm at rest on the table?"""
    name = "4.1 static torque on the table"
    try:
        require_type(arm, "arm_tool", TwoLinkArm, "TwoLinkArm(ArmParameters(...))")
        table = TableContact() if table is None else require_type(
            table, "table", TableContact, "TableContact(...)")
        u_pred = parse_array(u_pred, "u_pred", (2,), unit=" of torques [N m]")
    except AnswerError as err:
        return err.feedback(name)
    if not np.isclose(arm.params.m_ee, TOOL_MASS):
        return not_yet(name, f"the arm's end-effector mass is {arm.params.m_ee} kg.",
                       "the tool changes the end-effector's mass: build arm_tool with the "
                       "tool-carrying mass TOOL_MASS (the ArmParameters docstring lists the "
                       "field names).")
    if table != TableContact():
        return not_yet(name, "the table was changed; the exercise uses the default table.",
                       "leave the table argument out.")
    q = exercise_41_pose(arm, table)
    try:
        log = simulate(arm, q, np.zeros(2), np.tile(u_pred, (20, 1)), contact=table)
    except SimulationDivergedError as err:  # the arm is flung out of its physical bounds
        return not_yet(name, f"holding u = {np.round(u_pred, 2)} N m the arm does not stay "
                       "put: it moves by so much that the simulation left its physical bounds "
                       f"{_divergence(err)}; torques of this size throw the arm around.",
                       "at rest only gravity and the table's reaction are left for the "
                       "torque to balance (section 5 of the chapter, the table).")
    except ACMPCError as err:
        return not_yet(name, f"the arm cannot be simulated with u = {np.round(u_pred, 2)} N m: "
                       f"{err.bare_message}", "check the arm and the torque you pass.")
    drift = float(np.abs(log.q - q).max())
    force = float(log.contact_force[-1])
    if drift >= 1e-6 and np.allclose(u_pred, arm.gravity(q), rtol=1e-6, atol=1e-6):
        return not_yet(name, f"u = {np.round(u_pred, 2)} N m is the torque that holds the arm in "
                       f"free air; on the table the arm moves by {drift:.2e} rad in 0.2 s.",
                       "the arm presses on the table with a given force, so the table pushes "
                       "back: which torque does that reaction force produce at the joints?")
    if drift < 1e-6:
        return correct(name, f"the arm stays put (drift {drift:.1e} rad) pressing with "
                             f"{force:.1f} N; u = {np.round(u_pred, 2)} N m.")
    return not_yet(name, f"holding u = {np.round(u_pred, 2)} N m the arm moves by {drift:.2e} "
                         "rad in 0.2 s.",
                   "at rest the table carries part of the weight: which joint torques "
                   "does its reaction produce? (Section 5 of the chapter, the table.)")


def damping_ratio(arm: TwoLinkArm, q: np.ndarray, table: TableContact) -> float:
    """Damping ratio ``d / (2 sqrt(k m_eff))`` of the contact mode at ``q``."""
    return float(table.damping / (2.0 * np.sqrt(table.stiffness * effective_mass(arm, q))))


def max_stable_stiffness(arm: TwoLinkArm, q: np.ndarray, zeta: float, h: float) -> float:
    """Largest stiffness [N/m] whose contact mode, with damping ratio ``zeta``, RK4 with step
    ``h`` [s] integrates stably at ``q``. At fixed ``zeta`` the eigenvalues scale with
    ``sqrt(k / m_eff)``, so the stable step scales with ``1/sqrt(k)``."""
    k_ref = 1e6
    m = float(effective_mass(arm, q))
    ref = TableContact(stiffness=k_ref, damping=2.0 * zeta * np.sqrt(k_ref * m))
    return k_ref * (stable_step_size(arm, q, ref) / h) ** 2


@handover
def check_stiffness_for_step(arm: TwoLinkArm, table: TableContact,
                             h: float = 0.01) -> ExerciseFeedback:
    """Exercise 4.2: is ``table`` stable with one RK4 step of ``h`` [s], yet stiff enough?

    Solved when the contact mode is stable at ``h``, its damping ratio lies in [0.1, 1], and
    the stiffness is at least half the largest stable one at that damping ratio.
    """
    name = "4.2 stiffness and step size"
    try:
        require_type(arm, "arm", TwoLinkArm, "TwoLinkArm()")
        require_type(table, "table_42", TableContact, "TableContact(stiffness=..., damping=...)")
        h = parse_number(h, "h", low=0.0, low_open=True, unit=" [s]")
        parse_number(table.stiffness, "stiffness", low=0.0, low_open=True, unit=" [N/m]",
                     why="a table without a spring does not hold the arm up.")
    except AnswerError as err:
        return err.feedback(name)
    if not np.isclose(h, CONTROL_PERIOD):
        return not_yet(name, f"h = {1e3 * h:g} ms: the exercise is about one RK4 step per "
                       f"{1e3 * CONTROL_PERIOD:.0f} ms control period; a smaller step makes "
                       "the question go away instead of answering it.",
                       "leave h at its default.")
    if not np.isclose(table.height, TableContact().height):
        return not_yet(name, f"the table height was moved to {table.height:g} m; the exercise "
                       "changes only the spring and the damper.",
                       "keep the default height.")
    q = pose_on_table(arm, TABLE_X, table.height)
    zeta = damping_ratio(arm, q, table)
    if not 0.1 <= zeta <= 1.0:
        return not_yet(name, f"the damping ratio is {zeta:.2f}.",
                       "Scale the damping with sqrt(stiffness) to keep it between 0.1 and 1 "
                       "(the default is about 0.45 at this pose).")
    k_max = max_stable_stiffness(arm, q, zeta, h)
    h_stab = stable_step_size(arm, q, table)
    if h_stab < h:
        return not_yet(name, f"with k = {table.stiffness:.3g} N/m RK4 is stable only up to "
                             f"h = {1e3 * h_stab:.2f} ms < {1e3 * h:.0f} ms.",
                       "Lower the stiffness (and the damping with sqrt(k)): the stable step "
                       "scales like sqrt(m_eff / k).")
    if table.stiffness < 0.5 * k_max:
        return not_yet(name, f"k = {table.stiffness:.3g} N/m is stable but soft: the bound is "
                             f"about {k_max:.3g} N/m.", "Stiffer tables approximate rigid "
                                                        "contact better; go closer to the bound.")
    q0 = pose_on_table(arm, TABLE_X, table.height + 0.05)
    try:
        log = simulate(arm, q0, np.zeros(2), np.zeros((50, 2)), contact=table, substeps=1,
                       tau=h)
    except SimulationDivergedError as err:
        return not_yet(name, f"the simulation of a 5 cm drop onto this table diverged "
                       f"{_divergence(err)}.", "Stay below the stability bound.")
    except SolverError as err:
        return not_yet(name, f"the simulation of a 5 cm drop onto this table failed: "
                       f"{err.bare_message}", "Stay below the stability bound.")
    return correct(name, f"k = {table.stiffness:.3g} N/m (bound {k_max:.3g} N/m at damping "
                         f"ratio {zeta:.2f}) runs with one {1e3 * h:.0f} ms step; the EE sinks "
                         f"{1e3 * max(0.0, table.height - log.ee[:, 1].min()):.1f} mm into the "
                         "table after a 5 cm drop.")
