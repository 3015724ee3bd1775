"""Banded symmetric linear algebra for KOMO Hessians (thesis 3.1).

Every Hessian of a k-order problem couples only configurations at most ``k`` steps apart,
so with ``n``-dimensional configurations its scalar half-bandwidth is ``(k+1) n - 1``. A
banded Cholesky factorisation (:func:`scipy.linalg.cholesky_banded`) then costs
``O(T n (k+1)^2 n^2)`` instead of ``O((T n)^3)``.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp


def bandwidth(H: sp.spmatrix) -> int:
    """The largest ``|i - j|`` over the stored non-zeros of ``H`` (0 for diagonal/empty)."""
    coo = sp.coo_matrix(H)
    if coo.nnz == 0:
        return 0
    return int(np.max(np.abs(coo.row - coo.col)))


def to_upper_banded(H: sp.spmatrix, u: int) -> np.ndarray:
    """Upper banded storage ``ab (u+1, N)`` of symmetric ``H``: ``ab[u + i - j, j] = H[i, j]``.

    Only the upper triangle ``i <= j`` of ``H`` is read; entries with ``j - i > u`` must be zero.
    """
    coo = sp.coo_matrix(H)
    N = H.shape[0]
    keep = coo.row <= coo.col
    i, j, v = coo.row[keep], coo.col[keep], coo.data[keep]
    if np.any(j - i > u):
        raise ValueError(f"matrix has entries outside the half-bandwidth {u}.")
    ab = np.zeros((u + 1, N))
    np.add.at(ab, (u + i - j, j), v)
    return ab


def banded_cholesky(H: sp.spmatrix, shift: float = 0.0) -> tuple[np.ndarray, int] | None:
    """Banded Cholesky factor of ``H + shift I`` or ``None`` if it is not positive definite.

    Returns ``(cb, u)`` for :func:`banded_solve`.
    """
    u = bandwidth(H)
    ab = to_upper_banded(H, u)
    ab[u] += shift
    try:
        cb = la.cholesky_banded(ab, lower=False, check_finite=False)
    except la.LinAlgError:
        return None
    return cb, u


def banded_solve(factor: tuple[np.ndarray, int], b: np.ndarray) -> np.ndarray:
    """Solve ``H x = b`` with a factor from :func:`banded_cholesky`."""
    cb, _ = factor
    return la.cho_solve_banded((cb, False), b, check_finite=False)


def factor_matrix(factor: tuple[np.ndarray, int]) -> sp.csr_matrix:
    """The upper-triangular banded ``U`` (sparse) of a factor with ``H = U^T U``."""
    cb, u = factor
    N = cb.shape[1]
    rows, cols, vals = [], [], []
    for off in range(u + 1):  # row u - off of cb holds the off-th superdiagonal
        j = np.arange(off, N)
        rows.append(j - off)
        cols.append(j)
        vals.append(cb[u - off, off:])
    return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=(N, N))
