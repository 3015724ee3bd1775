"""A positive semidefinite factor of the second-order part of the Lagrangian Hessian.

The exact Hessian of ``L = r^T r + lambda^T g + kappa^T h`` is
``2 Jr^T Jr + C`` with the multiplier-weighted curvature
``C = sum_t C_t``, ``C_t = 2 sum r_i nabla^2 r_i + sum lambda_i nabla^2 g_i +
sum kappa_i nabla^2 h_i`` over the terms of stage ``t`` (a ``(k+1)n`` window block). ``C`` may
be indefinite, which a convex QP cannot take. We clip every stage block to its positive part,
``C_t^+ = V max(E, 0) V^T``, and return the stacked factor ``F`` with ``F^T F = sum_t C_t^+``
(PSD by construction, still banded). Affine terms have no curvature and cost nothing here.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from acmpc_lib.komo import KOMOProblem, TermKind


class StageCurvature:
    """Precomputed per-stage multiplier indices of one problem; call it for the factor.

    Parameters
    ----------
    problem: the KOMO problem.
    cost_second_order: include ``2 sum r_i nabla^2 r_i`` (the part Gauss-Newton drops).
    """

    def __init__(self, problem: KOMOProblem, *, cost_second_order: bool = True) -> None:
        self.problem = problem
        self.cost_second_order = cost_second_order
        kinds = [TermKind.INEQ, TermKind.EQ] + ([TermKind.COST] if cost_second_order else [])
        times: set[int] = set()
        for term in problem.terms:
            if term.kind in kinds and not term.feature.linear:
                times.update(int(t) for t in term.times)
        self.times = sorted(times)
        self._rows = {kind: self._rows_by_time(kind) for kind in (TermKind.INEQ, TermKind.EQ)}

    def _rows_by_time(self, kind: TermKind) -> dict[int, np.ndarray]:
        out: dict[int, list[np.ndarray]] = {t: [] for t in self.times}
        for block in self.problem.row_blocks(kind):
            if block.t in out:
                out[block.t].append(np.arange(block.start, block.stop))
        return {t: (np.concatenate(v) if v else np.zeros(0, dtype=int)) for t, v in out.items()}

    @property
    def empty(self) -> bool:
        """``True`` when no term has curvature (the problem is affine + sum-of-squares affine)."""
        return not self.times

    def blocks(self, x: np.ndarray, lam: np.ndarray, kappa: np.ndarray) -> np.ndarray:
        """Unclipped stage blocks ``C_t``, shape ``(len(times), (k+1)n, (k+1)n)``."""
        p = self.problem
        X = p.extended(x)
        w = (p.k + 1) * p.n
        out = np.zeros((len(self.times), w, w))
        for i, t in enumerate(self.times):
            st = p.stage(t, X[t:t + p.k + 1])
            out[i] = st.curvature(lam[self._rows[TermKind.INEQ][t]],
                                  kappa[self._rows[TermKind.EQ][t]],
                                  cost_second_order=self.cost_second_order)
        return out

    def factor(self, x: np.ndarray, lam: np.ndarray, kappa: np.ndarray,
               *, rel_tol: float = 1e-12) -> sp.csr_matrix:
        """``F (m, T n)`` with ``F^T F = sum_t C_t^+``.

        Eigenvalues below ``rel_tol`` times the largest magnitude are dropped.
        """
        p = self.problem
        N = p.num_vars
        if self.empty:
            return sp.csr_matrix((0, N))
        C = self.blocks(x, np.asarray(lam, float), np.asarray(kappa, float))
        C = 0.5 * (C + C.transpose(0, 2, 1))
        evals, evecs = np.linalg.eigh(C)  # (m, w), (m, w, w)
        top = max(float(np.max(np.abs(evals), initial=0.0)), 1e-300)
        keep = evals > rel_tol * top
        times = np.asarray(self.times)
        steps = times[:, None] + np.arange(-p.k, 1)[None, :]  # (m, k+1)
        cols = (steps[:, :, None] * p.n + np.arange(p.n)).reshape(len(times), -1)  # (m, w)
        data, rows, cc = [], [], []
        row = 0
        for i in range(len(times)):
            idx = np.nonzero(keep[i])[0]
            if idx.size == 0:
                continue
            Fi = np.sqrt(evals[i, idx])[:, None] * evecs[i][:, idx].T  # (q, w)
            ok = cols[i] >= 0
            q = idx.size
            data.append(Fi[:, ok].ravel())
            rows.append(np.repeat(np.arange(row, row + q), int(ok.sum())))
            cc.append(np.tile(cols[i][ok], q))
            row += q
        if not data:
            return sp.csr_matrix((0, N))
        return sp.csr_matrix((np.concatenate(data), (np.concatenate(rows), np.concatenate(cc))),
                             shape=(row, N))
