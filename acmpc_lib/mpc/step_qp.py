"""The QP of one ACMPC step: its structure (built once per controller) and its numbers.

At step ``t`` the decision variables are ``x_{t:t+L-1}`` (``L = min(H, T - t)`` slots).
The *extended* trajectory of the step has ``k + L`` rows: row ``j`` is ``x_{t-k+j}``; rows
``0..k-1`` are the measured prefix (data), rows ``k..k+L-1`` the variables.

Everything in the step is a list of :class:`BlockLayout` s, groups of linear(ized) rows

    r_i = J_i vec(ext[ext_rows_i]) + c_i          (i = 0..m-1, r_i in R^d)

of kind ``"cost"`` (adds ``||r||^2``), ``"ineq"`` (``r <= s``, ``s >= 0``) or ``"eq"``
(``r = p - m``, ``p, m >= 0``). All slacks are penalised by ``w_1 sum(slack) +
w_2 ||slack||^2``: an exact (L1) penalty, so while the linearized constraints can be met
(and ``w_1`` exceeds their multipliers) the slacks are zero and the answer is that of the
hard-constrained QP; when they cannot (a prefix already inside the table, final equalities
out of reach of a short remaining horizon) the QP still has an answer. Stage terms,
the factored cost-to-go ``||L z + l||^2``, the tube term and the exact-mode separator
constraint ``A z = b`` are all blocks. Columns of ``J`` that belong to prefix rows are
folded into ``c`` at each step (the prefix is data), so the matrices only see variables.

:class:`StepStructure` holds what does not change from step to step (which rows exist, the
sparsity patterns); a controller builds one per distinct key at ``setup()`` and owns it
(immutable after construction; the solver state lives in the controller's per-step
workspaces, :mod:`acmpc_lib.mpc.backends`). :class:`StepQP` is one step's QP in the standard form

    min_y  1/2 y^T P y + q^T y + constant   s.t.  G y <= h,  A y = b,

``y = [vec(x_{t:t+L-1}) (L n); s (m_g); p (m_h); m (m_h)]``, that both solver back-ends
are built from or checked against.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

KINDS = ("cost", "ineq", "eq")


class SparsePattern:
    """A fixed CSC sparsity pattern filled from a list of (row, col, value) entries.

    Duplicated ``(row, col)`` pairs are summed. The pattern keeps explicit zeros so that a
    solver that updates matrix data in place (Clarabel) always sees the same structure.
    """

    def __init__(self, rows: np.ndarray, cols: np.ndarray, shape: tuple[int, int]) -> None:
        rows = np.asarray(rows, dtype=np.int64)
        cols = np.asarray(cols, dtype=np.int64)
        self.shape = shape
        key = cols * max(shape[0], 1) + rows
        uniq, inverse = np.unique(key, return_inverse=True)
        self.inverse = inverse.ravel()
        self.indices = (uniq % max(shape[0], 1)).astype(np.int32)
        ucols = uniq // max(shape[0], 1)
        self.indptr = np.searchsorted(ucols, np.arange(shape[1] + 1)).astype(np.int32)
        self.nnz = len(uniq)
        self.flat = (self.indices.astype(np.int64) * shape[1] + ucols)

    def data(self, values: np.ndarray) -> np.ndarray:
        """CSC data vector (length ``nnz``) for entry values ``(len(rows),)``."""
        return np.bincount(self.inverse, weights=values, minlength=self.nnz)

    def matrix(self, values: np.ndarray) -> sp.csc_matrix:
        """The sparse matrix for entry values."""
        return sp.csc_matrix((self.data(values), self.indices, self.indptr), shape=self.shape)

    def dense(self, values: np.ndarray) -> np.ndarray:
        """The same matrix as a dense array."""
        out = np.zeros(self.shape)
        out.flat[self.flat] = self.data(values)
        return out


@dataclass(frozen=True)
class BlockLayout:
    """Where one group of linear(ized) rows sits (see the module docstring).

    Attributes
    ----------
    name: term name (or ``"cost_to_go"``, ``"tube"``, ``"separator"``).
    kind: ``"cost"``, ``"ineq"`` or ``"eq"``.
    ext_rows: ``(m, nw)`` extended-trajectory rows of each row group's window.
    d: rows per group.
    const_jac: ``(d, nw n)`` when ``J`` is the same for every group and every step (a linear
        feature): the cvxpy back-end then embeds it as a constant; else ``None``.
    times: ``(m,)`` time step of each group (for messages), ``-1`` for the terminal blocks.
    """

    name: str
    kind: str
    ext_rows: np.ndarray
    d: int
    const_jac: np.ndarray | None
    times: np.ndarray

    @property
    def m(self) -> int:
        return self.ext_rows.shape[0]

    @property
    def rows(self) -> int:
        """Number of scalar rows ``m d``."""
        return self.m * self.d


@dataclass
class BlockValues:
    """Numbers of one block at one step: ``J (m, d, nw n)`` and ``c (m, d)``.

    ``J`` columns of prefix rows are irrelevant (already folded into ``c``).
    """

    J: np.ndarray
    c: np.ndarray


@dataclass
class StepQP:
    """One step's QP ``min 1/2 y^T P y + q^T y + constant, G y <= h, A y = b``.

    ``y = [vec(x_{t:t+L-1}) (L n,); slack (n_slack,)]``, the slacks ordered ``s`` of the
    inequalities, then ``p`` and ``m`` of the equalities. ``P`` is the full symmetric
    matrix (sparse CSC, banded in the ``x`` block); ``constant`` makes ``objective(y)`` the
    step's model objective (stage cost model + cost-to-go + tube + slack penalty).
    """

    P: sp.csc_matrix
    q: np.ndarray
    G: sp.csc_matrix
    h: np.ndarray
    A: sp.csc_matrix
    b: np.ndarray
    constant: float
    L: int
    n: int
    n_slack: int

    @property
    def n_x(self) -> int:
        return self.L * self.n

    def objective(self, y: np.ndarray) -> float:
        """``1/2 y^T P y + q^T y + constant``."""
        y = np.asarray(y, dtype=float)
        return float(0.5 * y @ (self.P @ y) + self.q @ y + self.constant)

    def trajectory(self, y: np.ndarray) -> np.ndarray:
        """The ``(L, n)`` predicted trajectory inside ``y``."""
        return np.asarray(y[:self.n_x]).reshape(self.L, self.n)

    def slack(self, y: np.ndarray) -> np.ndarray:
        return np.asarray(y[self.n_x:])

    def kkt_residual(self, y: np.ndarray, z: np.ndarray, w: np.ndarray) -> float:
        """Infinity norm of the stationarity residual ``P y + q + G^T z + A^T w``."""
        r = self.P @ y + self.q + self.G.T @ z + self.A.T @ w
        return float(np.max(np.abs(r), initial=0.0))


class StepStructure:
    """Everything about a step QP that does not depend on the numbers.

    Built once per structure key (horizon length ``L``, which term is active in which slot,
    whether the terminal cost-to-go/tube are present) by the controller that uses it; not
    modified afterwards (solver objects live in the controller's workspaces).
    """

    def __init__(self, key: tuple, blocks: list[BlockLayout], *, k: int, n: int, L: int,
                 terminal_rows: np.ndarray | None) -> None:
        self.key, self.blocks, self.k, self.n, self.L = key, blocks, k, n, L
        self.terminal_rows = terminal_rows  # ext rows of z = x_{t+L-k:t+L-1}, or None
        self.n_x = L * n
        sizes = dict.fromkeys(KINDS, 0)
        self.offsets: list[int] = []
        for blk in blocks:
            self.offsets.append(sizes[blk.kind])
            sizes[blk.kind] += blk.rows
        self.m = sizes
        self.n_slack = sizes["ineq"] + 2 * sizes["eq"]
        self.n_y = self.n_x + self.n_slack
        #: per block, the row groups whose window reaches into the prefix (folded per step)
        self.prefix_groups = [np.nonzero(blk.ext_rows.min(axis=1) < k)[0] for blk in blocks]
        self._build_entries()
        self._build_patterns()

    # -------------------------------------------------------------- entry bookkeeping
    def _build_entries(self) -> None:
        k, n = self.k, self.n
        per_kind = {kind: ([], [], [], []) for kind in KINDS}  # masks, rows, cols, pair info
        self.masks: list[np.ndarray] = []
        cost_entry_count = 0
        pa, pb = [], []
        for blk, off in zip(self.blocks, self.offsets, strict=True):
            m, d, nw = blk.m, blk.d, blk.ext_rows.shape[1]
            ext = np.repeat(blk.ext_rows, n, axis=1)  # (m, nw n)
            comp = np.tile(np.arange(n), nw)
            col = (ext - k) * n + comp[None, :]  # (m, w)
            col = np.broadcast_to(col[:, None, :], (m, d, nw * n))
            row = off + np.arange(m)[:, None] * d + np.arange(d)[None, :]
            row = np.broadcast_to(row[:, :, None], (m, d, nw * n))
            mask = (col >= 0).ravel()
            self.masks.append(mask)
            masks, rows, cols, _ = per_kind[blk.kind]
            rows.append(row.ravel()[mask])
            cols.append(col.ravel()[mask])
            if blk.kind == "cost":
                idx = np.full(m * d * nw * n, -1, dtype=np.int64)
                idx[mask] = cost_entry_count + np.arange(int(mask.sum()))
                cost_entry_count += int(mask.sum())
                idx = idx.reshape(m * d, nw * n)
                a = np.broadcast_to(idx[:, :, None], (m * d, nw * n, nw * n)).ravel()
                b = np.broadcast_to(idx[:, None, :], (m * d, nw * n, nw * n)).ravel()
                keep = (a >= 0) & (b >= 0)
                pa.append(a[keep])
                pb.append(b[keep])

        def cat(parts: list[np.ndarray]) -> np.ndarray:
            return np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)

        self.kind_blocks = {kind: [i for i, b in enumerate(self.blocks) if b.kind == kind]
                            for kind in KINDS}
        self.kind_mask = {kind: np.concatenate([self.masks[i] for i in self.kind_blocks[kind]])
                          if self.kind_blocks[kind] else np.zeros(0, dtype=bool)
                          for kind in KINDS}
        self.entry_rows = {kind: cat(per_kind[kind][1]) for kind in KINDS}
        self.entry_cols = {kind: cat(per_kind[kind][2]) for kind in KINDS}
        self.pair_a, self.pair_b = cat(pa), cat(pb)

    def _build_patterns(self) -> None:
        nx, ns, ny = self.n_x, self.n_slack, self.n_y
        cols = self.entry_cols["cost"]
        sl = nx + np.arange(ns)
        prow = np.concatenate([cols[self.pair_a], sl])
        pcol = np.concatenate([cols[self.pair_b], sl])
        self.P_full = SparsePattern(prow, pcol, (ny, ny))
        upper = prow <= pcol
        self._P_upper = upper
        self.P_triu = SparsePattern(prow[upper], pcol[upper], (ny, ny))
        mg, mh = self.m["ineq"], self.m["eq"]
        # G = [[G_x, -I_s, 0, 0], [0, -I (all slacks)]], h = [-c_g, 0]
        g_rows = np.concatenate([self.entry_rows["ineq"], np.arange(mg), mg + np.arange(ns)])
        g_cols = np.concatenate([self.entry_cols["ineq"], sl[:mg], sl])
        self.G = SparsePattern(g_rows, g_cols, (mg + ns, ny))
        # A = [A_x, 0, -I_p, I_m], b = -c_h
        a_rows = np.concatenate([self.entry_rows["eq"], np.arange(mh), np.arange(mh)])
        a_cols = np.concatenate([self.entry_cols["eq"], sl[mg:mg + mh], sl[mg + mh:]])
        self.A = SparsePattern(a_rows, a_cols, (mh, ny))
        # Clarabel: one stacked matrix [A; G] with cones Zero(mh), Nonnegative(mg + ns)
        self.K = SparsePattern(np.concatenate([a_rows, mh + g_rows]),
                               np.concatenate([a_cols, g_cols]), (mh + mg + ns, ny))
        self._slack_g_values = -np.ones(mg + ns)
        self._slack_a_values = np.concatenate([-np.ones(mh), np.ones(mh)])

    # -------------------------------------------------------------- numbers
    def entry_values(self, values: list[BlockValues], kind: str) -> tuple[np.ndarray,
                                                                          np.ndarray]:
        """Concatenated nonzero entries and offsets ``c`` of all blocks of one kind."""
        idx = self.kind_blocks[kind]
        if not idx:
            return np.zeros(0), np.zeros(0)
        J = np.concatenate([values[i].J.ravel() for i in idx])
        return J[self.kind_mask[kind]], self._offsets(values, kind)

    def assemble(self, values: list[BlockValues], q_lin: np.ndarray, constant: float,
                 slack_weight: float, slack_quadratic: float) -> dict[str, np.ndarray]:
        """Entry values and vectors of the step QP (used by :meth:`step_qp` and back-ends).

        ``q_lin`` is the linear objective on ``x`` (``(L n,)``, e.g. ``2 w`` of the
        cost-to-go); ``constant`` the part of the objective the blocks do not carry.
        Returns ``P_entries`` (values for :attr:`P_full`), ``q``, ``G_entries``, ``h``,
        ``A_entries``, ``b`` and ``constant``.
        """
        rv, rc = self.entry_values(values, "cost")
        gv, gc = self.entry_values(values, "ineq")
        av, ac = self.entry_values(values, "eq")
        q, h, b = self._vectors(rv, rc, gc, ac, q_lin, slack_weight)
        p_entries = np.concatenate([2.0 * rv[self.pair_a] * rv[self.pair_b],
                                    np.full(self.n_slack, 2.0 * slack_quadratic)])
        return {"P_entries": p_entries, "q": q,
                "G_entries": np.concatenate([gv, self._slack_g_values]), "h": h,
                "A_entries": np.concatenate([av, self._slack_a_values]), "b": b,
                "constant": float(rc @ rc) + float(constant)}

    def vectors(self, values: list[BlockValues], q_lin: np.ndarray, slack_weight: float
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(q, h, b, rc)`` of :meth:`assemble` (``rc``: the cost residual offsets) without
        the matrix entries: the same numbers, for the back-ends' ``vector``, which a
        controller evaluates ``k n + 1`` times per step at set-up (its prefix map)."""
        rv, rc = self.entry_values(values, "cost")
        q, h, b = self._vectors(rv, rc, self._offsets(values, "ineq"),
                                self._offsets(values, "eq"), q_lin, slack_weight)
        return q, h, b, rc

    def _vectors(self, rv: np.ndarray, rc: np.ndarray, gc: np.ndarray, ac: np.ndarray,
                 q_lin: np.ndarray, slack_weight: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``q`` ``(n_y,)`` (``2 J^T c + q_lin`` on ``x``, the slack weight on the slacks),
        ``h = [-c_g; 0]`` and ``b = -c_h`` from the entries and offsets of the blocks."""
        nx, rows = self.n_x, self.entry_rows["cost"]
        q = np.empty(self.n_y)
        q[:nx] = 2.0 * np.bincount(self.entry_cols["cost"], weights=rv * rc[rows],
                                   minlength=nx) + q_lin
        q[nx:] = slack_weight
        return q, np.concatenate([-gc, np.zeros(self.n_slack)]), -ac

    def _offsets(self, values: list[BlockValues], kind: str) -> np.ndarray:
        """The concatenated offsets ``c`` of all blocks of one kind (:meth:`entry_values`'
        second part)."""
        idx = self.kind_blocks[kind]
        if not idx:
            return np.zeros(0)
        return np.concatenate([values[i].c.ravel() for i in idx])

    def step_qp(self, parts: dict[str, np.ndarray]) -> StepQP:
        """The :class:`StepQP` from :meth:`assemble`'s output."""
        return StepQP(P=self.P_full.matrix(parts["P_entries"]), q=parts["q"],
                      G=self.G.matrix(parts["G_entries"]), h=parts["h"],
                      A=self.A.matrix(parts["A_entries"]), b=parts["b"],
                      constant=parts["constant"], L=self.L, n=self.n, n_slack=self.n_slack)
