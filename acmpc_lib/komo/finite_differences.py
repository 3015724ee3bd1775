"""Numerical-differentiation twins of every analytic derivative (central differences).

Used by the tests to check analytic Jacobians and Hessians, and as the documented fallback
for a nonlinear feature that provides no analytic Hessian.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def numerical_jacobian(feature, xs: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """Central-difference Jacobian of ``feature.value``; shape ``(m, d, (k+1)n)``."""
    m, kk, n = xs.shape
    flat = xs.reshape(m, kk * n)
    out = np.empty((m, feature.dim, kk * n))
    for c in range(kk * n):
        step = np.zeros(kk * n)
        step[c] = eps
        fp = feature.value((flat + step).reshape(m, kk, n))
        fm = feature.value((flat - step).reshape(m, kk, n))
        out[:, :, c] = (fp - fm) / (2 * eps)
    return out


def numerical_hessian(feature, xs: np.ndarray, w: np.ndarray, eps: float = 1e-5) -> np.ndarray:
    """Central differences of the analytic Jacobian: ``sum_i w_i nabla^2 phi_i``.

    Shape ``(m, (k+1)n, (k+1)n)``, symmetrised.
    """
    m, kk, n = xs.shape
    flat = xs.reshape(m, kk * n)
    out = np.empty((m, kk * n, kk * n))
    for c in range(kk * n):
        step = np.zeros(kk * n)
        step[c] = eps
        jp = feature.jacobian((flat + step).reshape(m, kk, n))
        jm = feature.jacobian((flat - step).reshape(m, kk, n))
        out[:, :, c] = np.einsum("md,mdj->mj", w, (jp - jm) / (2 * eps))
    return 0.5 * (out + out.transpose(0, 2, 1))


def numerical_derivative(fun: Callable[[np.ndarray], np.ndarray], x: np.ndarray,
                         eps: float = 1e-6) -> np.ndarray:
    """Central-difference derivative of any ``fun: R^p -> R^q`` at ``x``; shape ``(q, p)``."""
    x = np.asarray(x, dtype=float)
    f0 = np.atleast_1d(fun(x))
    out = np.empty((f0.size, x.size))
    for c in range(x.size):
        step = np.zeros_like(x)
        step.flat[c] = eps
        out[:, c] = (np.atleast_1d(fun(x + step)) - np.atleast_1d(fun(x - step))).ravel() / (
            2 * eps
        )
    return out
