"""The offline task (5.5) posed for the peers a user would pick instead of our solvers.

Two peers, both optional (``pip install -r benchmarks/requirements.txt``):

* **CasADi + IPOPT** (``casadi``): the same variables ``x_{0:T-1}``, the same cost
  ``sum_s ||x_{s-2} - 2 x_{s-1} + x_s||^2 + xi D_c(x_s)^2``, the same inequalities
  ``-D_c(x_s) <= 0`` with the contact point's height from the same kinematics (the two-link
  arm's closed form, or a URDF arm's chain through
  :func:`acmpc_lib.mpc.nmpc.casadi_contact_point`), the same final equalities written as
  ours (``x_{T-1} = x*``, ``x_{T-1} - x_{T-2} = 0``). Exact Hessian, interior point; ``xi``
  is a parameter so the NLP is built once and reused.
* **rai KOMO** (``robotic``): a planar two-link ``ry.Config`` (two ``hingeZ`` joints, links
  of length ``l1``, ``l2`` pointing down at ``q = 0``, so its ``position`` feature of the tip
  frame is our ``p(q)``). The acceleration cost is ``qItself`` of order 2; rai divides
  differences by its slice duration ``1/T`` (one phase of unit length), so its scale is
  ``(1/T)^2`` to give back our unitless second difference. Pull-to-table and table are the
  ``y`` row of ``position`` (scale matrix ``[[0, 1, 0]]``). The end condition is
  ``x_{T-1} = x*`` plus zero velocity ``x_{T-1} - x_{T-2} = 0``, as ours. rai's prefix is
  the configuration it is given, repeated ``k`` times, which is our prefix
  ``x_{-2} = x_{-1}`` (a prefix with two different rows cannot be posed and raises). It is
  posed for the two-link arm only (:data:`KOMO_TWO_LINK_ONLY`).

Every result is scored by the caller's own yardstick (``KOMOProblem.cost`` and
``constraint_violation``), so the costs of all solvers are measured by one function;
:meth:`TableOCPSpec.cost` is the peers' formula in numpy, and the tests check it against the
library's problem at random trajectories.
"""

from __future__ import annotations

import contextlib
import importlib
import importlib.util
import os
import tempfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from acmpc_lib.bench.timing import measure
from acmpc_lib.errors import ProblemDefinitionError, SolverError

#: Python module of each peer, as imported.
PEER_MODULES = {"ipopt": "casadi", "komo": "robotic"}
#: why rai KOMO does not run on another arm
KOMO_TWO_LINK_ONLY = ("skipped: rai KOMO's model here is the planar two-link ry.Config "
                      "(hinge joints and the thesis's link lengths)")


@dataclass(frozen=True)
class TableOCPSpec:
    """The numbers of task (5.5), everything a peer needs to pose the same problem.

    Attributes
    ----------
    T: number of steps (variables ``x_0 .. x_{T-1}``).
    prefix: ``(2, n)`` fixed ``x_{-2}, x_{-1}`` [rad].
    target: ``(n,)`` final configuration ``x*``, reached at rest at ``T-1`` [rad].
    xi: weight of the pull-to-table cost ``xi D_c^2`` [1/m^2].
    y_table: height of the table surface for the end-effector centre [m].
    l1, l2: link lengths of the two-link arm [m] (used when ``arm`` is ``None``).
    arm: a :class:`~acmpc_lib.arm.pinocchio_arm.PinocchioArm` whose contact point's height
        gives ``D_c`` (any ``n``), or ``None`` for the two-link arm of ``l1``, ``l2``.
    """

    T: int
    prefix: np.ndarray
    target: np.ndarray
    xi: float
    y_table: float
    l1: float = 0.5
    l2: float = 0.5
    arm: Any = None

    @property
    def n(self) -> int:
        """Joints: the arm's, or 2."""
        return 2 if self.arm is None else int(self.arm.n)

    def __post_init__(self) -> None:
        prefix = np.asarray(self.prefix, dtype=float)
        target = np.asarray(self.target, dtype=float).ravel()
        n = self.n
        if prefix.shape != (2, n) or target.shape != (n,):
            raise ProblemDefinitionError(
                f"prefix must be (2, {n}) and target ({n},), got {prefix.shape} and "
                f"{target.shape}.", term="TableOCPSpec",
                hint=f"task (5.5) is a k=2 problem of an arm with {n} joints.")
        if self.T < 3:
            raise ProblemDefinitionError(f"T must be at least 3, got {self.T}.",
                                         term="TableOCPSpec")
        object.__setattr__(self, "prefix", prefix)
        object.__setattr__(self, "target", target)

    def table_distance(self, x: np.ndarray) -> np.ndarray:
        """``D_c(x_s) = p_up(x_s) - y_table`` for ``x (T, n)`` -> ``(T,)`` [m]."""
        x = np.asarray(x, dtype=float)
        if self.arm is not None:
            return np.asarray(self.arm.forward_kinematics(x))[:, -1] - self.y_table
        from acmpc_lib.mpc.nmpc import two_link_height

        return two_link_height(self.l1, self.l2, x.T) - self.y_table

    def casadi_height(self, q: Any) -> Any:
        """The contact point's height [m] as a CasADi expression of ``q`` ``(n,)``."""
        from acmpc_lib.mpc.nmpc import casadi_height, two_link_height

        return (two_link_height(self.l1, self.l2, q) if self.arm is None
                else casadi_height(self.arm, q))

    def cost(self, x: np.ndarray) -> float:
        """The objective of (5.5) at ``x (T, n)`` (sum of squares, no factor 1/2)."""
        ext = np.vstack([self.prefix, np.asarray(x, dtype=float)])
        acc = ext[2:] - 2.0 * ext[1:-1] + ext[:-2]
        return float(np.sum(acc**2) + self.xi * np.sum(self.table_distance(x) ** 2))

    def violation(self, x: np.ndarray) -> float:
        """``max(max(-D_c, 0), |x_{T-1} - x*|, |x_{T-1} - x_{T-2}|)`` [rad or m]."""
        x = np.asarray(x, dtype=float)
        ends = max(np.abs(x[-1] - self.target).max(), np.abs(x[-1] - x[-2]).max())
        return float(max(np.max(-self.table_distance(x), initial=0.0), ends))

    @classmethod
    def from_task(cls, config: Any) -> TableOCPSpec:
        """The numbers of a :class:`acmpc_lib.tasks.sliding.TaskConfig`: the two-link arm's
        link lengths, or a URDF arm (:class:`~acmpc_lib.arm.pinocchio_arm.PinocchioArm`)
        itself; any other arm model is refused."""
        from acmpc_lib.arm.pinocchio_arm import PinocchioArm
        from acmpc_lib.arm.robot import TwoLinkArm

        common = {"T": int(config.T), "prefix": np.asarray(config.prefix, dtype=float),
                  "target": np.asarray(config.target, dtype=float), "xi": float(config.xi),
                  "y_table": float(config.table_height)}
        if isinstance(config.arm, TwoLinkArm):
            p = config.arm.params  # two-link only
            return cls(**common, l1=float(p.l1), l2=float(p.l2))
        if isinstance(config.arm, PinocchioArm):
            return cls(**common, arm=config.arm)
        raise ProblemDefinitionError(
            f"the peers need CasADi kinematics of {config.arm!r}.", term="TableOCPSpec",
            hint="use the two-link arm or an arm from a URDF (PinocchioArm).")

    def straight_line(self) -> np.ndarray:
        """A simple initial guess: joint-space line from ``x_{-1}`` to ``x*``, ``(T, n)``."""
        return np.linspace(self.prefix[-1], self.target, self.T + 1)[1:]


@dataclass
class PeerResult:
    """One solver's answer on the offline task, scored by the caller's yardstick.

    Attributes
    ----------
    name: ``"sqp"``, ``"al"``, ``"ipopt"``, ``"komo"``.
    available: ``False`` when the peer's package is not installed (all numbers ``None``).
    x: ``(T, n)`` solution or ``None``.
    cost, violation: yardstick values at ``x``.
    time_s: median wall time of one solve [s] (see ``note`` for what is timed).
    samples_s: every repeat [s].
    iterations: solver iterations (as the solver counts them).
    status: the solver's own status word.
    note: what was timed / why it was skipped.
    """

    name: str
    available: bool
    x: np.ndarray | None = None
    cost: float | None = None
    violation: float | None = None
    time_s: float | None = None
    samples_s: tuple[float, ...] = ()
    iterations: int | None = None
    status: str = ""
    note: str = ""
    extra: dict[str, Any] = field(default_factory=dict)

    def row(self) -> dict[str, Any]:
        """A JSON-able summary without the trajectory."""
        return {"name": self.name, "available": self.available, "cost": self.cost,
                "violation": self.violation, "time_s": self.time_s,
                "iterations": self.iterations, "status": self.status, "note": self.note}


Yardstick = Callable[[np.ndarray], tuple[float, float]]


def peer_available(name: str) -> tuple[bool, str]:
    """Whether a peer (``"ipopt"`` or ``"komo"``) can run here, and a note if not."""
    module = PEER_MODULES.get(name)
    if module is None:
        raise ProblemDefinitionError(f"unknown peer '{name}'.",
                                     hint=f"use one of {sorted(PEER_MODULES)}.")
    if importlib.util.find_spec(module) is None:
        return False, (f"skipped: {module} not installed "
                       "(pip install -r benchmarks/requirements.txt)")
    if name == "komo":
        try:
            _import_robotic()
        except ImportError as exc:  # robotic needs liblapack3 from the system
            return False, f"skipped: robotic does not load ({exc}; apt-get install liblapack3)"
    return True, ""


@contextlib.contextmanager
def _in_temp_dir() -> Iterator[None]:
    """rai writes a ``z.log.global`` into the working directory; keep it out of the repo."""
    old = os.getcwd()
    with tempfile.TemporaryDirectory(prefix="acmpc-rai-") as tmp:
        os.chdir(tmp)
        try:
            yield
        finally:
            os.chdir(old)


def _import_robotic():
    with _in_temp_dir():
        return importlib.import_module("robotic")


def _skipped(name: str, note: str) -> PeerResult:
    return PeerResult(name=name, available=False, note=note)


# --------------------------------------------------------------------------- IPOPT
class IpoptTableOCP:
    """Task (5.5) as a CasADi NLP solved by IPOPT; built once, ``xi`` is a parameter.

    Parameters
    ----------
    spec: the task numbers (``spec.xi`` is only the default of :meth:`solve`).
    tol: IPOPT's ``tol`` (scaled NLP error); ``bound_relax_factor = 0`` so the returned
        point satisfies the inequalities exactly, as ours do.
    """

    def __init__(self, spec: TableOCPSpec, *, tol: float = 1e-10) -> None:
        import casadi as ca

        self.spec = spec
        T, n = spec.T, spec.n
        z = ca.SX.sym("x", n * T)
        xi = ca.SX.sym("xi")
        X = ca.reshape(z, n, T).T  # row t is x_t
        ext = ca.vertcat(ca.DM(spec.prefix), X)
        f = 0
        table = []
        for s in range(T):
            acc = ext[s + 2, :] - 2 * ext[s + 1, :] + ext[s, :]
            py = spec.casadi_height(X[s, :].T)
            f += ca.sumsqr(acc) + xi * (py - spec.y_table) ** 2
            table.append(-(py - spec.y_table))
        target = ca.DM(spec.target).T
        g = ca.vertcat(*table, (X[T - 1, :] - target).T, (X[T - 1, :] - X[T - 2, :]).T)
        opts = {"print_time": False,
                "ipopt": {"print_level": 0, "sb": "yes", "tol": tol,
                          "bound_relax_factor": 0.0}}
        self._solver = ca.nlpsol("table_ocp", "ipopt", {"x": z, "p": xi, "f": f, "g": g}, opts)
        self._lbg = np.r_[-np.inf * np.ones(T), np.zeros(2 * n)]
        self._ubg = np.zeros(T + 2 * n)

    def solve(self, x_init: np.ndarray, xi: float | None = None) -> tuple[np.ndarray, int, str]:
        """Solve from ``x_init (T, n)``; returns ``(x (T, n), iterations, status)``."""
        xi = self.spec.xi if xi is None else float(xi)
        out = self._solver(x0=np.asarray(x_init, float).ravel(), p=xi,
                           lbg=self._lbg, ubg=self._ubg)
        stats = self._solver.stats()
        x = np.asarray(out["x"], dtype=float).reshape(self.spec.T, self.spec.n)
        return x, int(stats.get("iter_count", -1)), str(stats.get("return_status", ""))


def solve_with_ipopt(spec: TableOCPSpec, x_init: np.ndarray, yardstick: Yardstick, *,
                     repeats: int = 5, tol: float = 1e-10) -> PeerResult:
    """Median time of IPOPT solving task (5.5) from ``x_init``; the NLP build is not timed.

    Returns a skipped :class:`PeerResult` when ``casadi`` is not installed.
    """
    ok, note = peer_available("ipopt")
    if not ok:
        return _skipped("ipopt", note)
    import time

    t0 = time.perf_counter()
    nlp = IpoptTableOCP(spec, tol=tol)
    build_s = time.perf_counter() - t0
    timing = measure(lambda: nlp.solve(x_init), repeats=repeats, warmup=1)
    x, iters, status = timing.result
    cost, viol = yardstick(x)
    return PeerResult("ipopt", True, x, cost, viol, timing.median_s, timing.samples_s, iters,
                      status, note=f"solve call only; NLP build {1e3 * build_s:.0f} ms once",
                      extra={"build_s": build_s})


# --------------------------------------------------------------------------- rai KOMO
def _rai_two_link(ry, spec: TableOCPSpec):
    C = ry.Config()
    C.addFrame("base")
    C.addFrame("j1", "base").setJoint(ry.JT.hingeZ)
    C.addFrame("l1", "j1").setRelativePosition([0.0, -spec.l1, 0.0])
    C.addFrame("j2", "l1").setJoint(ry.JT.hingeZ)
    C.addFrame("ee", "j2").setRelativePosition([0.0, -spec.l2, 0.0])
    C.setJointState(spec.prefix[-1])
    return C


def rai_komo_problem(spec: TableOCPSpec, x_init: np.ndarray):
    """Task (5.5) as an ``ry.KOMO`` initialised with ``x_init (T, 2)`` (see module docstring)."""
    if not np.allclose(spec.prefix[0], spec.prefix[1]):
        raise ProblemDefinitionError(
            "rai's KOMO repeats the start configuration as its prefix; this prefix has two "
            "different rows.", term="prefix", hint="benchmark with a resting start.")
    ry = _import_robotic()
    C = _rai_two_link(ry, spec)
    komo = ry.KOMO(C, 1.0, spec.T, 2, False)
    pick_y = np.array([[0.0, 1.0, 0.0]])
    table = [0.0, spec.y_table, 0.0]
    komo.addObjective([], ry.FS.qItself, [], ry.OT.sos, [(1.0 / spec.T) ** 2], order=2)
    komo.addObjective([], ry.FS.position, ["ee"], ry.OT.sos, np.sqrt(spec.xi) * pick_y, table)
    komo.addObjective([], ry.FS.position, ["ee"], ry.OT.ineq, -pick_y, table)
    komo.addObjective([1.0], ry.FS.qItself, [], ry.OT.eq, [1.0], spec.target)
    komo.addObjective([1.0], ry.FS.qItself, [], ry.OT.eq, [1.0], [], order=1)
    komo.initWithPath(np.asarray(x_init, dtype=float))
    return komo


def _solve_rai(spec: TableOCPSpec, x_init: np.ndarray, damping: float, stop_tolerance: float):
    ry = _import_robotic()
    komo = rai_komo_problem(spec, x_init)
    solver = ry.NLP_Solver(komo.nlp(), verbose=0)
    solver.setOptions(damping=damping, stopTolerance=stop_tolerance,
                      stopFTolerance=1e-12, stopGTolerance=1e-9, stopEvals=5000)
    ret = solver.solve()
    return np.asarray(komo.getPath(), dtype=float), int(ret.evals), bool(ret.feasible)


def solve_with_rai_komo(spec: TableOCPSpec, x_init: np.ndarray, yardstick: Yardstick, *,
                        repeats: int = 5, damping: float = 1e-4,
                        stop_tolerance: float = 1e-8) -> PeerResult:
    """Median time of rai's KOMO (augmented Lagrangian, Gauss-Newton) on task (5.5).

    Timed: building the ``KOMO`` object and solving (rai has no separate re-solve).
    ``damping`` is lowered from rai's default 1 because the cost is not scaled to order 1
    (with damping 1 it stops after 1000 evaluations far from the optimum).
    """
    ok, note = peer_available("komo")
    if not ok:
        return _skipped("komo", note)
    if spec.arm is not None:
        return _skipped("komo", KOMO_TWO_LINK_ONLY)
    with _in_temp_dir():
        timing = measure(lambda: _solve_rai(spec, x_init, damping, stop_tolerance),
                         repeats=repeats, warmup=1)
    x, evals, feasible = timing.result
    if not np.all(np.isfinite(x)):
        raise SolverError("rai KOMO returned NaN.", hint="raise its damping.")
    cost, viol = yardstick(x)
    return PeerResult("komo", True, x, cost, viol, timing.median_s, timing.samples_s, evals,
                      "feasible" if feasible else "infeasible",
                      note=f"build + solve; damping={damping:g}; iterations = evaluations")
