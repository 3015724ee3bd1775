"""The arm (thesis 5.2.1 and any serial arm): models, contact, the discrete/continuous seam,
simulator.

Knows nothing of optimisation; every later stage may import it.

* :mod:`~acmpc_lib.arm.model`: the :class:`ArmModel` protocol every stage above asks of an
  arm (``n`` joints, a 2-D or 3-D contact point, M, F, J, limits) and :class:`JointLimits`.
* :mod:`~acmpc_lib.arm.robot`: kinematics and Lagrange dynamics (:class:`TwoLinkArm`).
* :mod:`~acmpc_lib.arm.pinocchio_arm`: :class:`PinocchioArm`, any serial arm from a URDF
  through pinocchio (imported when an arm is built); the course's URDFs in ``data/robots``.
* :mod:`~acmpc_lib.arm.robots`: :func:`~acmpc_lib.arm.robots.robot_model`, a robot by name
  (``"two-link"``, ``"three-link-planar"``) or URDF path (the command line's ``--robot``).
* :mod:`~acmpc_lib.arm.lagrange`: the sympy derivation the numpy model is tested against.
* :mod:`~acmpc_lib.arm.contact`: the table as a spring-damper (:class:`TableContact`).
* :mod:`~acmpc_lib.arm.transcription`: positions <-> torques, measured state -> prefix.
* :mod:`~acmpc_lib.arm.seam`: :class:`ZeroOrderHoldSeam`, the controller's picture of the
  simulator's zero-order hold (prefix from measured positions, Newton torque that samples x_t).
* :mod:`~acmpc_lib.arm.simulator`: RK4 with zero-order-hold torques, noise, disturbances.
* :mod:`~acmpc_lib.arm.animation`: drawings and animations (imports matplotlib).
"""

from acmpc_lib.arm.contact import TableContact
from acmpc_lib.arm.model import ArmModel, JointLimits
from acmpc_lib.arm.pinocchio_arm import PinocchioArm, course_robot
from acmpc_lib.arm.robot import ArmParameters, TwoLinkArm
from acmpc_lib.arm.seam import SeamFallbackWarning, ZeroOrderHoldSeam
from acmpc_lib.arm.simulator import ForceDisturbance, SimulationLog, Simulator, simulate

__all__ = ["ArmModel", "ArmParameters", "ForceDisturbance", "JointLimits", "PinocchioArm",
           "SeamFallbackWarning", "SimulationLog", "Simulator", "TableContact", "TwoLinkArm",
           "ZeroOrderHoldSeam", "course_robot", "simulate"]
