"""The k-order motion optimisation (KOMO) problem (thesis 3.1).

Decision variable: ``x`` of shape ``(T, n)`` (flattened row-major to ``T*n`` for the
stacked Jacobians). A fixed prefix ``x_{-k:-1}`` of shape ``(k, n)`` closes the windows of
the first ``k`` steps. Every term at time ``t`` depends only on ``x_{t-k:t}``, so each
stacked Jacobian has non-zeros only in the columns of ``k+1`` consecutive steps: it is
banded, and the Gauss-Newton Hessian ``2 J^T J`` has block half-bandwidth ``k``
(``(k+1) n - 1`` scalar off-diagonals).

    problem = KOMOProblem(T, prefix, [cost(...), inequality(...), equality(...)])
    ev = problem.evaluate(x)        # residuals, g, h and their sparse Jacobians
    bev = problem.evaluate_banded(x)  # the same with dense blocks, banded products
"""

from __future__ import annotations

import numbers
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from acmpc_lib.errors import ProblemDefinitionError
from acmpc_lib.komo.terms import Term, TermKind

_KINDS = tuple(TermKind)


@dataclass(frozen=True)
class RowBlock:
    """Where one term at one time step sits in a stacked vector (``g``, ``h`` or ``r``)."""

    term: str
    t: int
    start: int
    stop: int


@dataclass
class Evaluation:
    """Everything the solvers need at one trajectory ``x``.

    Attributes
    ----------
    x: ``(T, n)`` trajectory.
    r, Jr: cost residuals ``(m_r,)`` (cost = ``r @ r``) and their Jacobian ``(m_r, T n)``.
    g, Jg: inequalities ``(m_g,)`` (``<= 0``) and Jacobian ``(m_g, T n)``.
    h, Jh: equalities ``(m_h,)`` and Jacobian ``(m_h, T n)``.
    """

    x: np.ndarray
    r: np.ndarray
    Jr: sp.csr_matrix
    g: np.ndarray
    Jg: sp.csr_matrix
    h: np.ndarray
    Jh: sp.csr_matrix

    @property
    def cost(self) -> float:
        """The objective ``sum of squares = r @ r``."""
        return float(self.r @ self.r)

    @property
    def cost_gradient(self) -> np.ndarray:
        """``2 Jr^T r``, shape ``(T n,)``."""
        return 2.0 * (self.Jr.T @ self.r)

    def gauss_newton_hessian(self) -> sp.csr_matrix:
        """``2 Jr^T Jr``, shape ``(T n, T n)``, banded."""
        return (2.0 * (self.Jr.T @ self.Jr)).tocsr()


@dataclass
class BandedEvaluation:
    """Values and dense per-term Jacobian blocks at one trajectory (no scipy.sparse).

    The solvers' inner loops use this instead of :class:`Evaluation`: every product they
    need (``J^T v``, ``J^T W J`` and the curvature, in upper banded storage
    ``ab (u+1, T n)`` with ``u = (k+1) n - 1``) is accumulated from the blocks of each term
    by one ``np.bincount`` over indices fixed by the problem's structure.

    Attributes
    ----------
    x: ``(T, n)`` trajectory.
    r, g, h: stacked cost residuals, inequalities, equalities (as in :class:`Evaluation`).
    blocks: ``{kind: [J (m_term, d, (kt+1) n) per term]}`` or ``None`` (values only).
    """

    x: np.ndarray
    r: np.ndarray
    g: np.ndarray
    h: np.ndarray
    blocks: dict[TermKind, list[np.ndarray]] | None
    X: np.ndarray
    _problem: KOMOProblem

    @property
    def cost(self) -> float:
        """The objective ``r @ r``."""
        return float(self.r @ self.r)

    def jt(self, vectors: dict[TermKind, np.ndarray], *, absolute: bool = False) -> np.ndarray:
        """``sum_kind J_kind^T v_kind``, shape ``(T n,)``; ``absolute`` uses ``|J|``."""
        return self.jt_parts(list(vectors.values()), list(vectors), absolute=absolute).sum(0)

    def jt_parts(self, vectors: list[np.ndarray], kinds: list[TermKind], *,
                 absolute: bool = False) -> np.ndarray:
        """``J_kind^T v`` for each ``(v, kind)`` pair, stacked ``(len(vectors), T n)``."""
        p = self._problem
        N = p.num_vars
        parts, idx = [], []
        for i, (v, kind) in enumerate(zip(vectors, kinds, strict=True)):
            if v is None or not len(v):
                continue
            for lay, J in zip(p._layouts[kind], self.blocks[kind], strict=True):
                vi = v[lay.row0:lay.row0 + lay.rows].reshape(J.shape[0], 1, J.shape[1])
                Jv = np.matmul(vi, np.abs(J) if absolute else J)
                parts.append(Jv.ravel()[lay.grad_sel])
                idx.append(lay.grad_idx + i * N if i else lay.grad_idx)
        if not parts:
            return np.zeros((len(vectors), N))
        return np.bincount(np.concatenate(idx), np.concatenate(parts),
                           minlength=len(vectors) * N).reshape(len(vectors), N)

    def band(self, gram: dict[TermKind, np.ndarray],
             curvature: dict[TermKind, np.ndarray] | None = None) -> np.ndarray:
        """Upper banded ``sum_kind J^T diag(w) J + sum_kind sum_i c_i nabla^2 phi_i``.

        ``gram``: per-row weights ``w`` of each kind; ``curvature``: per-row weights ``c``
        of each kind (affine terms are skipped). Returns ``ab (u+1, T n)``.
        """
        p = self._problem
        N, u = p.num_vars, p.bandwidth
        parts, idx = [], []
        for kind, w in gram.items():
            if w is None or not len(w):
                continue
            for lay, J in zip(p._layouts[kind], self.blocks[kind], strict=True):
                wi = w[lay.row0:lay.row0 + lay.rows].reshape(J.shape[0], J.shape[1])
                if not np.any(wi):
                    continue
                w0 = wi.flat[0]
                if J is lay.const_jac and np.all(wi == w0):
                    # affine term with one weight: w0 times its (cached) unit Gram
                    if lay.unit_gram is None:
                        lay.unit_gram = np.matmul(J.transpose(0, 2, 1), J).ravel()[
                            lay.band_sel]
                    parts.append(w0 * lay.unit_gram)
                else:
                    B = np.matmul(J.transpose(0, 2, 1), J * wi[:, :, None])
                    parts.append(B.ravel()[lay.band_sel])
                idx.append(lay.band_idx)
        for lay, B in self._curvature_blocks(curvature or {}):
            parts.append(np.asarray(B).ravel()[lay.band_sel])
            idx.append(lay.band_idx)
        if not parts:
            return np.zeros((u + 1, N))
        flat = np.bincount(np.concatenate(idx), np.concatenate(parts), minlength=(u + 1) * N)
        return flat.reshape(u + 1, N)

    def stage_curvature(self, curvature: dict[TermKind, np.ndarray]) -> np.ndarray:
        """Per-stage curvature blocks ``C_t``, ``(T, (k+1)n, (k+1)n)`` on the windows ``x_{t-k:t}``.

        ``C_t = sum_i c_i nabla^2 phi_i`` over the rows of all terms at ``t`` (weights ``c``
        per kind, as in :meth:`band`); a term of order ``kt < k`` fills the lower-right block.
        """
        p = self._problem
        W = (p.k + 1) * p.n
        C = np.zeros((p.T, W, W))
        for lay, B in self._curvature_blocks(curvature):
            C[lay.times, lay.stage_off:, lay.stage_off:] += B
        return C

    def _curvature_blocks(self, curvature: dict[TermKind, np.ndarray]):
        """``(layout, sum_i c_i nabla^2 phi_i)`` per non-affine term with a nonzero weight
        ``c`` (per-row weights of each kind); the blocks are ``(times, (kt+1)n, (kt+1)n)``."""
        for kind, c in curvature.items():
            if c is None or not len(c):
                continue
            for lay in self._problem._layouts[kind]:
                f = lay.term.feature
                if f.linear:
                    continue
                ci = lay.scale * c[lay.row0:lay.row0 + lay.rows].reshape(-1, f.dim)
                if np.any(ci):
                    yield lay, f.hessian(self.X[lay.ext_index], ci)

    def stage_band(self, blocks: np.ndarray) -> np.ndarray:
        """Upper banded ``sum_t`` of per-stage blocks ``(T, (k+1)n, (k+1)n)`` (prefix dropped)."""
        p = self._problem
        N, u = p.num_vars, p.bandwidth
        flat = np.bincount(p._stage_band_idx, blocks.ravel()[p._stage_band_sel],
                           minlength=(u + 1) * N)
        return flat.reshape(u + 1, N)

    def dense_jacobian(self, kind: TermKind) -> np.ndarray:
        """The stacked Jacobian of one kind as a dense ``(m_kind, T n)`` array (few rows)."""
        p = self._problem
        out = np.zeros((p.sizes[kind], p.num_vars))
        for lay, J in zip(p._layouts[kind], self.blocks[kind], strict=True):
            out[lay.jac_rows, lay.jac_cols] = J.ravel()[lay.mask]
        return out

    def jacobian(self, kind: TermKind) -> sp.csr_matrix:
        """The stacked sparse Jacobian of one kind (for callers that need a matrix)."""
        p = self._problem
        data = [J.ravel()[lay.mask] for lay, J in zip(p._layouts[kind], self.blocks[kind],
                                                      strict=True)]
        order, indices, indptr = p._csr[kind]
        flat = np.concatenate(data) if data else np.zeros(0)
        return sp.csr_matrix((flat[order], indices, indptr), shape=(p.sizes[kind], p.num_vars))


@dataclass
class StageEvaluation:
    """All terms active at one time step ``t``, on the window ``x_{t-k:t}`` (thesis 4.2).

    Derivatives are with respect to the whole window ``(k+1) n`` (terms of lower order get
    zero columns for the steps they do not see), so the cost-to-go can stack them directly.
    ``*_rows`` name the term of each row block.
    """

    t: int
    window: np.ndarray  # (k+1, n)
    r: np.ndarray
    Jr: np.ndarray  # (m_r, (k+1)n)
    g: np.ndarray
    Jg: np.ndarray
    h: np.ndarray
    Jh: np.ndarray
    r_rows: list[tuple[str, int, int]]
    g_rows: list[tuple[str, int, int]]
    h_rows: list[tuple[str, int, int]]
    _problem: KOMOProblem

    def curvature(self, lam: np.ndarray, kappa: np.ndarray, *,
                  cost_second_order: bool = False) -> np.ndarray:
        """``sum lam_i nabla^2 g_i + sum kappa_i nabla^2 h_i`` on the window.

        With ``cost_second_order`` also ``2 sum r_i nabla^2 r_i`` (the part Gauss-Newton
        drops). Shape ``((k+1)n, (k+1)n)``.
        """
        return self._problem._stage_curvature(self, lam, kappa, cost_second_order)


class _TermLayout:
    """Precomputed row/column indices of one term in the stacked Jacobian."""

    def __init__(self, term: Term, problem: KOMOProblem, row0: int) -> None:
        f = term.feature
        k, n = problem.k, problem.n
        kt, d = f.order, f.dim
        self.term, self.row0 = term, row0
        self.times = np.asarray(term.times, dtype=int)
        m = len(self.times)
        self.rows = m * d
        # window row j of time t sits at extended index t + (k - kt) + j
        self.ext_index = self.times[:, None] + (k - kt) + np.arange(kt + 1)[None, :]
        step = self.ext_index - k  # variable step index, negative for the prefix
        col = step[:, :, None] * n + np.arange(n)[None, None, :]  # (m, kt+1, n)
        col = np.broadcast_to(col.reshape(m, 1, (kt + 1) * n), (m, d, (kt + 1) * n))
        row = row0 + (np.arange(m)[:, None] * d + np.arange(d)[None, :])
        row = np.broadcast_to(row[:, :, None], (m, d, (kt + 1) * n))
        self.mask = (col >= 0).ravel()
        self.jac_rows = row.ravel()[self.mask]
        self.jac_cols = col.ravel()[self.mask]
        self.targets = term.targets()
        self.scale = np.sqrt(term.weight) if term.kind is TermKind.COST else term.weight
        self.blocks = [RowBlock(term.name, int(t), row0 + i * d, row0 + (i + 1) * d)
                       for i, t in enumerate(self.times)]
        # banded structure (upper storage ab[u + i - j, j] of a (T n, T n) symmetric matrix):
        # window column a of time t sits at variable column wcol[t, a] (< 0: prefix). Window
        # columns increase with a, so the upper triangle a <= b of a window block lands in
        # the upper band; its half-bandwidth is at most (kt+1) n - 1 <= (k+1) n - 1.
        N, u, W = problem.num_vars, (k + 1) * n - 1, (kt + 1) * n
        wcol = col[:, 0, :]  # (m, W)
        gsel = (wcol >= 0).ravel()
        self.grad_sel, self.grad_idx = np.nonzero(gsel)[0], wcol.ravel()[gsel]
        a, b = np.triu_indices(W)
        ca, cb = wcol[:, a], wcol[:, b]  # (m, p)
        ok = (ca >= 0) & (cb >= 0)
        flat = (np.arange(m)[:, None] * (W * W) + a * W + b)[ok]
        self.band_sel = flat
        self.const_jac: np.ndarray | None = None  # filled on first use for affine features
        self.unit_gram: np.ndarray | None = None  # J^T J of an affine term, band entries
        self.stage_off = (k - kt) * n  # where this term's window sits in the stage window
        self.band_idx = ((u + ca - cb) * N + cb)[ok]


class KOMOProblem:
    """A k-order motion optimisation problem (thesis 3.1, (4.2)).

    Parameters
    ----------
    T:
        Number of time steps (decision variables ``x_0 .. x_{T-1}``).
    prefix:
        ``(k, n)`` fixed configurations ``x_{-k} .. x_{-1}``; its number of rows *is* the
        order ``k`` of the problem.
    terms:
        Cost, inequality and equality terms (see :mod:`acmpc_lib.komo.terms`).
    name:
        A label for messages and plots.
    """

    def __init__(self, T: int, prefix: np.ndarray, terms: Sequence[Term], *,
                 name: str = "komo") -> None:
        prefix = np.asarray(prefix, dtype=float)
        if prefix.ndim == 1:
            prefix = prefix[:, None]
        if prefix.ndim != 2 or prefix.shape[0] < 1:
            raise ProblemDefinitionError(
                f"the prefix must have shape (k, n) with k >= 1, got {prefix.shape}.",
                term="prefix", hint="e.g. np.zeros((2, n)) for an acceleration (k=2) problem.")
        if not np.all(np.isfinite(prefix)):
            raise ProblemDefinitionError("the prefix contains NaN or inf.", term="prefix")
        if not isinstance(T, numbers.Integral) or isinstance(T, bool) or T < 1:
            raise ProblemDefinitionError(
                f"T must be a positive integer (number of time steps), got {T!r}.",
                term="T", hint="e.g. T=50; a float such as 1.7 is not rounded for you.")
        self.T = int(T)
        self.prefix = prefix
        self.k, self.n = prefix.shape
        self.name = name
        self.terms: list[Term] = []
        for term in terms:
            self._check_term(term)
            self.terms.append(term)
        self._setup()

    # ------------------------------------------------------------------ set-up
    def _check_term(self, term: Term) -> None:
        if not isinstance(term, Term):
            raise ProblemDefinitionError(
                f"expected a Term, got {type(term).__name__}.",
                hint="build terms with acmpc_lib.komo.cost / inequality / equality.")
        if any(t.name == term.name for t in self.terms):
            raise ProblemDefinitionError("two terms share this name.", term=term.name,
                                         hint="give every term a unique name.")
        term.validate(self.T, self.n, self.k)

    def _setup(self) -> None:
        self._layouts: dict[TermKind, list[_TermLayout]] = {k: [] for k in TermKind}
        sizes = dict.fromkeys(TermKind, 0)
        for term in self.terms:
            lay = _TermLayout(term, self, sizes[term.kind])
            self._layouts[term.kind].append(lay)
            sizes[term.kind] += lay.rows
        self.sizes = sizes
        # CSR structure of each stacked Jacobian, fixed by the problem's structure: an
        # evaluation only fills the data array (no COO -> CSR conversion per call).
        self._csr: dict[TermKind, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        for kind, lays in self._layouts.items():
            rows = np.concatenate([lay.jac_rows for lay in lays] or [np.zeros(0, int)])
            cols = np.concatenate([lay.jac_cols for lay in lays] or [np.zeros(0, int)])
            order = np.lexsort((cols, rows))
            indptr = np.zeros(sizes[kind] + 1, dtype=np.int64)
            np.add.at(indptr, rows + 1, 1)
            self._csr[kind] = (order, cols[order].astype(np.int64), np.cumsum(indptr))
        # stage windows x_{t-k:t} of every t, for per-stage (k+1)n blocks in band storage
        W, N, u = (self.k + 1) * self.n, self.num_vars, self.bandwidth
        steps = np.arange(self.T)[:, None] + np.arange(-self.k, 1)[None, :]
        wcol = (steps[:, :, None] * self.n + np.arange(self.n)).reshape(self.T, W)
        a, b = np.triu_indices(W)
        ok = (wcol[:, a] >= 0) & (wcol[:, b] >= 0)
        self._stage_band_sel = (np.arange(self.T)[:, None] * (W * W) + a * W + b)[ok]
        self._stage_band_idx = ((u + wcol[:, a] - wcol[:, b]) * N + wcol[:, b])[ok]
        self._terms_at: list[list[Term]] = [[] for _ in range(self.T)]
        for term in self.terms:
            for t in term.times:
                self._terms_at[int(t)].append(term)

    def with_terms(self, terms: Sequence[Term], *, prefix: np.ndarray | None = None,
                   T: int | None = None) -> KOMOProblem:
        """A copy with other terms (and optionally another prefix or T)."""
        return KOMOProblem(self.T if T is None else T,
                           self.prefix if prefix is None else prefix, terms, name=self.name)

    def add(self, term: Term) -> KOMOProblem:
        """A copy with one more term."""
        return self.with_terms([*self.terms, term])

    def term(self, name: str) -> Term:
        """The term called ``name``."""
        for t in self.terms:
            if t.name == name:
                return t
        raise ProblemDefinitionError(f"no term called '{name}'; terms are "
                                     f"{[t.name for t in self.terms]}.")

    # ------------------------------------------------------------------ sizes
    @property
    def num_vars(self) -> int:
        """``T * n``."""
        return self.T * self.n

    @property
    def bandwidth(self) -> int:
        """Scalar half-bandwidth ``(k+1) n - 1`` of every Hessian of the problem."""
        return (self.k + 1) * self.n - 1

    @property
    def num_ineq(self) -> int:
        return self.sizes[TermKind.INEQ]

    @property
    def num_eq(self) -> int:
        return self.sizes[TermKind.EQ]

    @property
    def num_residuals(self) -> int:
        return self.sizes[TermKind.COST]

    def row_blocks(self, kind: TermKind | str) -> list[RowBlock]:
        """Row blocks (term, t, start, stop) of the stacked ``r``, ``g`` or ``h``."""
        kind = TermKind(kind)
        return [b for lay in self._layouts[kind] for b in lay.blocks]

    def split(self, vector: np.ndarray, kind: TermKind | str) -> dict[str, np.ndarray]:
        """Split a stacked vector (e.g. the multipliers of ``g``) per term.

        Returns ``{term name: array (len(times), d)}``.
        """
        kind = TermKind(kind)
        vector = np.asarray(vector)
        out = {}
        for lay in self._layouts[kind]:
            out[lay.term.name] = vector[lay.row0:lay.row0 + lay.rows].reshape(
                len(lay.times), lay.term.feature.dim)
        return out

    def terms_at(self, t: int) -> list[Term]:
        """Terms active at time step ``t``."""
        return list(self._terms_at[t])

    # ------------------------------------------------------------------ evaluation
    def check_trajectory(self, x: np.ndarray) -> np.ndarray:
        """Return ``x`` as a float ``(T, n)`` array or raise a clear error."""
        x = np.asarray(x, dtype=float)
        if x.shape == (self.num_vars,):
            x = x.reshape(self.T, self.n)
        if x.shape != (self.T, self.n):
            raise ProblemDefinitionError(
                f"trajectory has shape {x.shape}, expected (T, n) = ({self.T}, {self.n}).",
                hint="pass one row per time step 0..T-1 (the prefix is separate).")
        bad = np.nonzero(~np.isfinite(x).all(axis=1))[0]
        if bad.size:
            raise ProblemDefinitionError("trajectory contains NaN or inf.", term="x",
                                         time_step=int(bad[0]))
        return x

    def extended(self, x: np.ndarray) -> np.ndarray:
        """``[prefix; x]``, shape ``(k + T, n)``; row ``k + t`` is ``x_t``."""
        return np.vstack([self.prefix, self.check_trajectory(x)])

    def window(self, x: np.ndarray, t: int) -> np.ndarray:
        """``x_{t-k:t}`` (prefix included for ``t < k``), shape ``(k+1, n)``."""
        return self.extended(x)[t:t + self.k + 1]

    def _evaluate_kind(self, X: np.ndarray, kind: TermKind, jac: bool):
        m = self.sizes[kind]
        vals = np.empty(m)
        data = []
        for lay in self._layouts[kind]:
            xs = X[lay.ext_index]
            f = lay.term.feature
            val = lay.scale * (f.value(xs) - lay.targets)
            vals[lay.row0:lay.row0 + lay.rows] = val.ravel()
            if jac:
                J = lay.scale * f.jacobian(xs)
                data.append(J.ravel()[lay.mask])
        if not jac:
            return vals, None
        order, indices, indptr = self._csr[kind]
        flat = np.concatenate(data) if data else np.zeros(0)
        J = sp.csr_matrix((flat[order], indices, indptr), shape=(m, self.num_vars))
        return vals, J

    def evaluate(self, x: np.ndarray, *, jacobians: bool = True) -> Evaluation:
        """Residuals, constraints and (sparse, banded) Jacobians at ``x (T, n)``."""
        X = self.extended(x)
        r, Jr = self._evaluate_kind(X, TermKind.COST, jacobians)
        g, Jg = self._evaluate_kind(X, TermKind.INEQ, jacobians)
        h, Jh = self._evaluate_kind(X, TermKind.EQ, jacobians)
        return Evaluation(X[self.k:], r, Jr, g, Jg, h, Jh)

    def evaluate_banded(self, x: np.ndarray, *, jacobians: bool = True,
                        check: bool = True) -> BandedEvaluation:
        """Values (and dense Jacobian blocks) at ``x (T, n)``; see :class:`BandedEvaluation`.

        ``check=False`` skips the shape/finiteness check of ``x`` (for solver iterates that
        are finite by construction).
        """
        x = self.check_trajectory(x) if check else x
        X = np.concatenate([self.prefix, x])
        vals: dict[TermKind, np.ndarray] = {}
        blocks: dict[TermKind, list[np.ndarray]] | None = {} if jacobians else None
        for kind in _KINDS:
            v = np.empty(self.sizes[kind])
            Js = []
            for lay in self._layouts[kind]:
                xs = X[lay.ext_index]
                f = lay.term.feature
                v[lay.row0:lay.row0 + lay.rows] = (lay.scale * (f.value(xs) - lay.targets)).ravel()
                if jacobians:
                    if f.linear:  # affine: the Jacobian is a constant of the problem
                        if lay.const_jac is None:
                            lay.const_jac = lay.scale * f.jacobian(xs)
                        Js.append(lay.const_jac)
                    else:
                        Js.append(lay.scale * f.jacobian(xs))
            vals[kind] = v
            if jacobians:
                blocks[kind] = Js
        return BandedEvaluation(X[self.k:], vals[TermKind.COST], vals[TermKind.INEQ],
                                vals[TermKind.EQ], blocks, X, self)

    def cost(self, x: np.ndarray) -> float:
        """The objective ``sum_t f_t(x_{t-k:t})`` at ``x``."""
        r, _ = self._evaluate_kind(self.extended(x), TermKind.COST, False)
        return float(r @ r)

    def constraint_violation(self, x: np.ndarray) -> float:
        """``max(max(g, 0), |h|)``, 0 when feasible."""
        X = self.extended(x)
        g, _ = self._evaluate_kind(X, TermKind.INEQ, False)
        h, _ = self._evaluate_kind(X, TermKind.EQ, False)
        return float(max(np.max(g, initial=0.0), np.max(np.abs(h), initial=0.0)))

    def curvature(self, x: np.ndarray, lam: np.ndarray, kappa: np.ndarray, *,
                  cost_second_order: bool = False) -> sp.csr_matrix:
        """``sum lam_i nabla^2 g_i + sum kappa_i nabla^2 h_i`` (sparse, ``(T n, T n)``).

        With ``cost_second_order`` also ``2 sum r_i nabla^2 r_i`` so that
        ``2 Jr^T Jr + curvature`` is the exact Hessian of the Lagrangian.
        """
        X = self.extended(x)
        weights = {TermKind.INEQ: np.asarray(lam, float), TermKind.EQ: np.asarray(kappa, float)}
        if cost_second_order:
            r, _ = self._evaluate_kind(X, TermKind.COST, False)
            weights[TermKind.COST] = 2.0 * r
        data, rows, cols = [], [], []
        nv = self.num_vars
        for kind, w in weights.items():
            for lay in self._layouts[kind]:
                f = lay.term.feature
                if f.linear:
                    continue
                wi = lay.scale * w[lay.row0:lay.row0 + lay.rows].reshape(-1, f.dim)
                if not np.any(wi):
                    continue
                H = f.hessian(X[lay.ext_index], wi)  # (m, (kt+1)n, (kt+1)n)
                step = lay.ext_index - self.k
                col = (step[:, :, None] * self.n + np.arange(self.n)).reshape(len(lay.times), -1)
                ii = np.broadcast_to(col[:, :, None], H.shape)
                jj = np.broadcast_to(col[:, None, :], H.shape)
                mask = (ii >= 0) & (jj >= 0)
                data.append(H[mask])
                rows.append(ii[mask])
                cols.append(jj[mask])
        if not data:
            return sp.csr_matrix((nv, nv))
        return sp.csr_matrix((np.concatenate(data), (np.concatenate(rows),
                              np.concatenate(cols))), shape=(nv, nv))

    # ------------------------------------------------------------------ one stage
    def stage(self, t: int, window: np.ndarray) -> StageEvaluation:
        """Evaluate all terms active at ``t`` on a window ``x_{t-k:t}`` of shape ``(k+1, n)``.

        Derivatives are w.r.t. the whole window (prefix entries included), as the
        cost-to-go recursion needs them.
        """
        if not 0 <= t < self.T:
            raise ProblemDefinitionError(f"time step outside [0, {self.T - 1}].", time_step=t)
        window = np.asarray(window, dtype=float)
        if window.shape != (self.k + 1, self.n):
            raise ProblemDefinitionError(
                f"window has shape {window.shape}, expected (k+1, n) = "
                f"({self.k + 1}, {self.n}).", time_step=t)
        out = {}
        for kind in TermKind:
            vals, jacs, names = [], [], []
            row = 0
            for lay in self._layouts[kind]:
                hit = np.nonzero(lay.times == t)[0]
                if hit.size == 0:
                    continue
                i = int(hit[0])
                f = lay.term.feature
                xs = window[self.k - f.order:][None]
                vals.append(lay.scale * (f.value(xs)[0] - lay.targets[i]))
                J = np.zeros((f.dim, (self.k + 1) * self.n))
                J[:, (self.k - f.order) * self.n:] = lay.scale * f.jacobian(xs)[0]
                jacs.append(J)
                names.append((lay.term.name, row, row + f.dim))
                row += f.dim
            width = (self.k + 1) * self.n
            out[kind] = (np.concatenate(vals) if vals else np.zeros(0),
                         np.vstack(jacs) if jacs else np.zeros((0, width)), names)
        return StageEvaluation(
            t, window, out[TermKind.COST][0], out[TermKind.COST][1], out[TermKind.INEQ][0],
            out[TermKind.INEQ][1], out[TermKind.EQ][0], out[TermKind.EQ][1],
            out[TermKind.COST][2], out[TermKind.INEQ][2], out[TermKind.EQ][2], self)

    def _stage_curvature(self, st: StageEvaluation, lam, kappa, cost_second_order):
        width = (self.k + 1) * self.n
        H = np.zeros((width, width))
        parts = [(st.g_rows, np.asarray(lam, float)), (st.h_rows, np.asarray(kappa, float))]
        if cost_second_order:
            parts.append((st.r_rows, 2.0 * st.r))
        for rows, w in parts:
            for name, a, b in rows:
                term = self.term(name)
                f = term.feature
                if f.linear or not np.any(w[a:b]):
                    continue
                scale = np.sqrt(term.weight) if term.kind is TermKind.COST else term.weight
                xs = st.window[self.k - f.order:][None]
                off = (self.k - f.order) * self.n
                H[off:, off:] += f.hessian(xs, (scale * w[a:b])[None])[0]
        return H
