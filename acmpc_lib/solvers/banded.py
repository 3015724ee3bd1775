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


def bandwidth(H: sp.spmatrix | np.ndarray) -> int:
    """The largest ``|i - j|`` over the (stored) non-zeros of ``H`` (0 for diagonal/empty)."""
    if isinstance(H, np.ndarray):
        i, j = np.nonzero(H)
        return int(np.max(np.abs(i - j), initial=0))
    coo = sp.coo_matrix(H)
    if coo.nnz == 0:
        return 0
    return int(np.max(np.abs(coo.row - coo.col)))


def to_upper_banded(H: sp.spmatrix | np.ndarray, u: int) -> np.ndarray:
    """Upper banded storage ``ab (u+1, N)`` of symmetric ``H``: ``ab[u + i - j, j] = H[i, j]``.

    Only the upper triangle ``i <= j`` of ``H`` is read; entries with ``j - i > u`` must be
    zero (checked for sparse input; a dense ``H`` is trusted to be banded).
    """
    N = H.shape[0]
    if isinstance(H, np.ndarray):
        ab = np.zeros((u + 1, N))
        for off in range(u + 1):
            ab[u - off, off:] = np.diagonal(H, off)
        return ab
    coo = sp.coo_matrix(H)
    keep = coo.row <= coo.col
    i, j, v = coo.row[keep], coo.col[keep], coo.data[keep]
    if np.any(j - i > u):
        raise ValueError(f"matrix has entries outside the half-bandwidth {u}.")
    ab = np.zeros((u + 1, N))
    np.add.at(ab, (u + i - j, j), v)
    return ab


def gram_upper_banded(J: sp.csr_matrix, w: np.ndarray, u: int) -> np.ndarray:
    """Upper banded storage of ``J^T diag(w) J`` for a banded ``J (m, N)``, shape ``(u+1, N)``.

    Computed diagonal by diagonal with elementwise products (no BLAS threads, which are slow
    to wake up for such small products) from a dense copy of ``J``; ``u`` is the half-bandwidth
    of the product (``(k+1) n - 1`` for a KOMO Jacobian).
    """
    Jd = J.toarray()
    N = Jd.shape[1]
    WJ = np.asarray(w, dtype=float)[:, None] * Jd
    ab = np.zeros((u + 1, N))
    ab[u] = np.einsum("ij,ij->j", WJ, Jd)
    for off in range(1, min(u, N - 1) + 1):
        ab[u - off, off:] = np.einsum("ij,ij->j", WJ[:, :-off], Jd[:, off:])
    return ab


def cholesky_upper_banded(ab: np.ndarray, shift: float = 0.0) -> tuple[np.ndarray, int] | None:
    """Banded Cholesky of upper banded storage ``ab`` plus ``shift I``; ``None`` if not PD."""
    u = ab.shape[0] - 1
    ab = ab.copy()
    ab[u] += shift
    try:
        cb = la.cholesky_banded(ab, lower=False, check_finite=False)
    except la.LinAlgError:
        return None
    return cb, u


def banded_cholesky(H: sp.spmatrix | np.ndarray, shift: float = 0.0,
                    u: int | None = None) -> tuple[np.ndarray, int] | None:
    """Banded Cholesky factor of ``H + shift I`` or ``None`` if it is not positive definite.

    ``u`` is the half-bandwidth (computed from ``H`` when omitted). Returns ``(cb, u)`` for
    :func:`banded_solve`.
    """
    u = bandwidth(H) if u is None else u
    return cholesky_upper_banded(to_upper_banded(H, u), shift)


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
