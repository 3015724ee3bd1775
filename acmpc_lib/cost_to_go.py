"""Quadratic cost-to-go from the fixed (augmented) Lagrangian (thesis 4.2, (4.3)-(4.4), 5.1).

CONTRACT (implementation in progress): the :class:`CostToGo` dataclass below is what the
controller and the shooting code consume.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class CostToGo:
    """``J_t(z) = z^T V_t z + 2 v_t^T z + theta_t`` over separators ``z = x_{t-k:t-1}``.

    Attributes
    ----------
    V: ``(T+1, k n, k n)``, symmetric PSD; ``V[T] = 0``.
    v: ``(T+1, k n)``; ``v[T] = 0``.
    theta: ``(T+1,)``; ``theta[T] = 0``.
    E: ``(T, n, n)`` the ``E_t`` blocks of (4.3).
    C: ``(T, k n, n)`` the ``C_t`` blocks of (4.3).
    e: ``(T, n)`` the ``e_t`` vectors of (4.3).
    mode: ``"penalised"`` (fixed augmented Lagrangian, penalty ``nu``/``mu``),
        ``"fixed"`` (plain fixed Lagrangian) or ``"exact"`` (equalities kept as constraints).
    A, b: for ``mode="exact"``: per ``t`` an affine constraint ``A[t] z = b[t]`` on the
        separator (``(m_t, k n)``, ``(m_t,)``; ``m_t = 0`` when unconstrained), which holds
        where the remaining equalities cannot be met by the future alone.
    mu, nu: penalties used (``None`` when not used).
    k, n: order and configuration size.
    """

    V: np.ndarray
    v: np.ndarray
    theta: np.ndarray
    E: np.ndarray
    C: np.ndarray
    e: np.ndarray
    k: int
    n: int
    mode: str = "penalised"
    A: list[np.ndarray] = field(default_factory=list)
    b: list[np.ndarray] = field(default_factory=list)
    mu: float | None = None
    nu: float | None = None

    @property
    def T(self) -> int:
        return self.V.shape[0] - 1

    def value(self, t: int, z: np.ndarray) -> float:
        """``J_t(z)`` for ``z = x_{t-k:t-1}`` given as ``(k, n)`` or ``(k n,)``."""
        z = np.asarray(z, dtype=float).ravel()
        return float(z @ self.V[t] @ z + 2.0 * self.v[t] @ z + self.theta[t])

    def policy(self, t: int, z: np.ndarray) -> np.ndarray:
        """The recursion's minimiser ``x_t = -E_t^{-1} (C_t^T z + e_t)``, shape ``(n,)``."""
        z = np.asarray(z, dtype=float).ravel()
        return -np.linalg.solve(self.E[t], self.C[t].T @ z + self.e[t])
