"""Features: vector functions of the k-order tuple ``x_{t-k:t}`` with analytic derivatives.

Every feature works on a *batch* of windows so a whole horizon is one numpy call:

* ``xs`` has shape ``(m, k+1, n)``; row ``j`` of a window is ``x_{t-k+j}`` (so the last
  row is ``x_t``).
* :meth:`Feature.value` returns ``(m, d)``.
* :meth:`Feature.jacobian` returns ``(m, d, (k+1)*n)``, columns ordered like the window
  flattened row by row.
* :meth:`Feature.hessian` returns ``(m, (k+1)*n, (k+1)*n)``: the weighted sum
  ``sum_i w_i * d^2 phi_i / dxs^2`` for weights ``w`` of shape ``(m, d)``.

Each analytic derivative has a numerical twin in :mod:`acmpc_lib.komo.finite_differences`
that the tests compare against.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from math import comb

import numpy as np

from acmpc_lib.errors import ProblemDefinitionError


class Feature(ABC):
    """A smooth map ``phi: R^{(k+1) x n} -> R^d`` of the window ``x_{t-k:t}``.

    Attributes
    ----------
    order:
        ``k``, how many past steps the feature looks at.
    n:
        Dimension of one configuration ``x_t``.
    dim:
        Output dimension ``d``.
    linear:
        ``True`` when ``phi`` is affine (its Hessian is zero).
    name:
        Short human-readable name.
    """

    order: int
    n: int
    dim: int
    linear: bool = False
    name: str = "feature"

    @property
    def window_size(self) -> int:
        """Number of scalars in one window, ``(k+1)*n``."""
        return (self.order + 1) * self.n

    @abstractmethod
    def value(self, xs: np.ndarray) -> np.ndarray:
        """Feature values, ``(m, k+1, n) -> (m, d)``."""

    @abstractmethod
    def jacobian(self, xs: np.ndarray) -> np.ndarray:
        """Analytic Jacobian, ``(m, k+1, n) -> (m, d, (k+1)*n)``."""

    def hessian(self, xs: np.ndarray, w: np.ndarray) -> np.ndarray:
        """Weighted Hessian ``sum_i w_i nabla^2 phi_i``, shape ``(m, (k+1)n, (k+1)n)``.

        Affine features return zeros. A nonlinear feature without an analytic Hessian
        falls back to central finite differences of its analytic Jacobian (tested).
        """
        m = xs.shape[0]
        if self.linear:
            return np.zeros((m, self.window_size, self.window_size))
        from acmpc_lib.komo.finite_differences import numerical_hessian

        return numerical_hessian(self, xs, w)


class Difference(Feature):
    """The k-th backward difference ``sum_j (-1)^(k-j) C(k, j) x_{t-k+j}``.

    ``order=0`` is the position ``x_t``, ``1`` the velocity ``x_t - x_{t-1}``, ``2`` the
    acceleration ``x_{t-2} - 2 x_{t-1} + x_t`` and ``3`` the jerk. Unitless: divide by
    ``tau^k`` yourself (through the term weight) if you want physical units.
    """

    linear = True

    def __init__(self, order: int, n: int) -> None:
        if order < 0:
            raise ProblemDefinitionError(
                f"a difference feature needs order >= 0, got {order}.",
                hint="use order 1 for velocity, 2 for acceleration, 3 for jerk.",
            )
        self.order = int(order)
        self.n = int(n)
        self.dim = self.n
        self.name = {0: "position", 1: "velocity", 2: "acceleration", 3: "jerk"}.get(
            self.order, f"difference{self.order}"
        )
        k = self.order
        self.coefficients = np.array(
            [(-1) ** (k - j) * comb(k, j) for j in range(k + 1)], dtype=float
        )
        self._jac = np.kron(self.coefficients[None, :], np.eye(self.n))

    def value(self, xs: np.ndarray) -> np.ndarray:
        return np.einsum("j,mjn->mn", self.coefficients, xs)

    def jacobian(self, xs: np.ndarray) -> np.ndarray:
        return np.broadcast_to(self._jac, (xs.shape[0], *self._jac.shape)).copy()


def position(n: int) -> Difference:
    """Feature ``x_t`` (order 0)."""
    return Difference(0, n)


def velocity(n: int) -> Difference:
    """Feature ``x_t - x_{t-1}`` (order 1)."""
    return Difference(1, n)


def acceleration(n: int) -> Difference:
    """Feature ``x_{t-2} - 2 x_{t-1} + x_t`` (order 2)."""
    return Difference(2, n)


def jerk(n: int) -> Difference:
    """Feature ``-x_{t-3} + 3 x_{t-2} - 3 x_{t-1} + x_t`` (order 3)."""
    return Difference(3, n)


class PointFeature(Feature):
    """A feature of the current configuration only: ``phi(x_t)``, order 0.

    Built from plain functions of one configuration so that a robot model can supply them
    without knowing anything about optimisation.

    Parameters
    ----------
    fun:
        ``q (m, n) -> (m, d)``.
    jac:
        ``q (m, n) -> (m, d, n)``.
    hess:
        Optional ``q (m, n) -> (m, d, n, n)``; without it the Hessian falls back to finite
        differences of ``jac``.
    n, dim, name:
        Sizes and a name for messages.
    """

    order = 0

    def __init__(
        self,
        fun: Callable[[np.ndarray], np.ndarray],
        jac: Callable[[np.ndarray], np.ndarray],
        *,
        n: int,
        dim: int,
        hess: Callable[[np.ndarray], np.ndarray] | None = None,
        name: str = "point",
    ) -> None:
        self._fun, self._jac, self._hess = fun, jac, hess
        self.n, self.dim, self.name = int(n), int(dim), name

    def value(self, xs: np.ndarray) -> np.ndarray:
        return np.asarray(self._fun(xs[:, -1, :]), dtype=float).reshape(xs.shape[0], self.dim)

    def jacobian(self, xs: np.ndarray) -> np.ndarray:
        return np.asarray(self._jac(xs[:, -1, :]), dtype=float).reshape(
            xs.shape[0], self.dim, self.n
        )

    def hessian(self, xs: np.ndarray, w: np.ndarray) -> np.ndarray:
        if self._hess is None:
            return super().hessian(xs, w)
        h = np.asarray(self._hess(xs[:, -1, :]), dtype=float)  # (m, d, n, n)
        return np.einsum("md,mdij->mij", w, h)


class AffineFeature(Feature):
    """``phi(x_{t-k:t}) = A @ vec(x_{t-k:t}) + b`` for a fixed matrix ``A (d, (k+1)n)``."""

    linear = True

    def __init__(self, A: np.ndarray, b: np.ndarray | None = None, *, order: int, n: int,
                 name: str = "affine") -> None:
        A = np.atleast_2d(np.asarray(A, dtype=float))
        if A.shape[1] != (order + 1) * n:
            raise ProblemDefinitionError(
                f"affine feature matrix has {A.shape[1]} columns, expected (k+1)*n = "
                f"{(order + 1) * n}.", term=name)
        self.A = A
        self.b = np.zeros(A.shape[0]) if b is None else np.asarray(b, dtype=float).ravel()
        self.order, self.n, self.dim, self.name = int(order), int(n), A.shape[0], name

    def value(self, xs: np.ndarray) -> np.ndarray:
        return xs.reshape(xs.shape[0], -1) @ self.A.T + self.b

    def jacobian(self, xs: np.ndarray) -> np.ndarray:
        return np.broadcast_to(self.A, (xs.shape[0], *self.A.shape)).copy()
