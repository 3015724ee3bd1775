"""The two-link arm's equations of motion derived symbolically with Lagrange's second method.

This is the teaching twin of :mod:`acmpc_lib.arm.robot`: the notebook of chapter 4 displays each
step (positions, energies, Lagrangian, Euler-Lagrange equations) and the tests compare the
lambdified result with the hand-written numpy code. It is slow (sympy) and never used at
runtime.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

from acmpc_lib.arm.robot import ArmParameters


@dataclass(frozen=True)
class SymbolicArm:
    """The symbolic derivation and numeric callables made from it.

    Attributes
    ----------
    q, dq: symbols ``(q1, q2)``, ``(dq1, dq2)``.
    positions: dict body -> sympy 2-vector of its centre (``link1``, ``link2``, ``ee``).
    kinetic, potential, lagrangian: sympy expressions [J].
    M: 2x2 sympy mass matrix; F: 2x1 sympy Coriolis+gravity vector.
    symbols: the parameter symbols substituted by ``params`` in the numeric callables.
    """

    q: tuple[sp.Symbol, sp.Symbol]
    dq: tuple[sp.Symbol, sp.Symbol]
    positions: dict[str, sp.Matrix]
    kinetic: sp.Expr
    potential: sp.Expr
    lagrangian: sp.Expr
    M: sp.Matrix
    F: sp.Matrix
    symbols: dict[str, sp.Symbol]
    params: ArmParameters

    def _numeric(self, expr):
        subs = {
            self.symbols["l1"]: self.params.l1, self.symbols["l2"]: self.params.l2,
            self.symbols["c1"]: self.params.c1, self.symbols["c2"]: self.params.c2,
            self.symbols["m1"]: self.params.m1, self.symbols["m2"]: self.params.m2,
            self.symbols["m_ee"]: self.params.m_ee, self.symbols["I1"]: self.params.inertia1,
            self.symbols["I2"]: self.params.inertia2,
            self.symbols["I_ee"]: self.params.inertia_ee, self.symbols["g"]: self.params.g,
        }
        return sp.lambdify([*self.q, *self.dq], expr.subs(subs), "numpy")

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Numeric ``M(q)`` for one configuration, ``(2,) -> (2, 2)``."""
        return np.array(self._numeric(self.M)(q[0], q[1], 0.0, 0.0), dtype=float)

    def bias(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Numeric ``F(q, dq)``, ``-> (2,)``."""
        return np.array(self._numeric(self.F)(q[0], q[1], dq[0], dq[1]), dtype=float).ravel()

    def energy(self, q: np.ndarray, dq: np.ndarray) -> float:
        """Numeric ``T + V`` [J]."""
        return float(self._numeric(self.kinetic + self.potential)(q[0], q[1], dq[0], dq[1]))


def derive_two_link(params: ArmParameters | None = None) -> SymbolicArm:
    """Derive ``M(q) ddq + F(q, dq) = u`` for the arm with Lagrange's second method.

    Steps: centre positions of link 1, link 2 and the EE sphere; their velocities by the chain
    rule; ``T`` = translational + rotational kinetic energy (link 2 and the sphere rotate with
    the absolute angle ``q1 + q2``); ``V = sum m g y``; ``L = T - V``;
    ``d/dt dL/ddq - dL/dq = u`` split into ``M ddq`` and the rest ``F``.
    """
    params = ArmParameters() if params is None else params
    q1, q2, dq1, dq2, ddq1, ddq2 = sp.symbols("q1 q2 dq1 dq2 ddq1 ddq2", real=True)
    names = "l1 l2 c1 c2 m1 m2 m_ee I1 I2 I_ee g"
    s = dict(zip(names.split(), sp.symbols(names, positive=True), strict=True))
    q, dq, ddq = sp.Matrix([q1, q2]), sp.Matrix([dq1, dq2]), sp.Matrix([ddq1, ddq2])

    def down(angle):  # unit vector along a link at absolute angle `angle` from straight down
        return sp.Matrix([sp.sin(angle), -sp.cos(angle)])

    elbow = s["l1"] * down(q1)
    positions = {
        "link1": s["c1"] * down(q1),
        "link2": elbow + s["c2"] * down(q1 + q2),
        "ee": elbow + s["l2"] * down(q1 + q2),
    }
    masses = {"link1": s["m1"], "link2": s["m2"], "ee": s["m_ee"]}
    omega = {"link1": dq1, "link2": dq1 + dq2, "ee": dq1 + dq2}
    inertia = {"link1": s["I1"], "link2": s["I2"], "ee": s["I_ee"]}
    kinetic = sp.Integer(0)
    potential = sp.Integer(0)
    for body, pos in positions.items():
        vel = pos.jacobian(q) * dq
        kinetic += sp.Rational(1, 2) * masses[body] * (vel.T * vel)[0]
        kinetic += sp.Rational(1, 2) * inertia[body] * omega[body] ** 2
        potential += masses[body] * s["g"] * pos[1]
    kinetic = sp.trigsimp(sp.expand(kinetic))
    lagrangian = kinetic - potential
    # d/dt dL/d(dq) via the chain rule on (q, dq) -> (dq, ddq)
    dL_ddq = sp.Matrix([sp.diff(lagrangian, v) for v in dq])
    ddt = dL_ddq.jacobian(q) * dq + dL_ddq.jacobian(dq) * ddq
    eom = (ddt - sp.Matrix([sp.diff(lagrangian, v) for v in q])).expand()
    M = eom.jacobian(ddq)
    F = (eom - M * ddq).expand()
    return SymbolicArm(q=(q1, q2), dq=(dq1, dq2), positions=positions, kinetic=kinetic,
                       potential=potential, lagrangian=lagrangian, M=M, F=F,
                       symbols=s, params=params)
