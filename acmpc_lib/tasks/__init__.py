"""Problems built from :mod:`acmpc_lib.komo` terms: the 1D example (5.1), the sliding task (5.5).

* :mod:`~acmpc_lib.tasks.oned`: :func:`oned_problem`.
* :mod:`~acmpc_lib.tasks.sliding`: :func:`table_task`, :func:`generate_trajectory` (multistart).
* :mod:`~acmpc_lib.tasks.three_link`: :func:`three_link_task`, the sliding task for the
  three-link planar arm (any n-joint arm runs through the same functions).

May import ``arm`` and ``komo``, and ``solvers`` for trajectory generation.
"""

from acmpc_lib.tasks.oned import oned_problem
from acmpc_lib.tasks.sliding import TaskConfig, generate_trajectory, table_task
from acmpc_lib.tasks.three_link import three_link_task

__all__ = ["TaskConfig", "generate_trajectory", "oned_problem", "table_task",
           "three_link_task"]
