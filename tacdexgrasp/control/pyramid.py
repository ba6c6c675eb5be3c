"""Pyramid (linearised-cone) force allocation: the QP ablation of the exact SOCP.

Same objective as `socp.SocpAllocator`; the friction cone ||(f_d, f_c)|| <= mu~ f_n is
replaced by an inscribed k-sided pyramid, whose k facets are

    cos(a_j) f_d + sin(a_j) f_c <= mu~ cos(pi / k) f_n,   a_j = (2 j + 1) pi / k + phase,

(vertices on the cone at angles 2 pi j / k + phase), so every pyramid force lies inside the
true cone: the QP is conservative. For k = 4, phase = 0 this is |f_d| + |f_c| <= mu~ f_n.
The normal bounds are folded into G x <= h (qpsolvers' lb/ub path is slow) and the QP is
solved through qpsolvers.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np
import qpsolvers
import scipy.sparse as sp

from .allocation import AllocationError, AllocationProblem
from .cone_program import ConeProgramAllocator, Solved


class PyramidAllocator(ConeProgramAllocator):
    """Solves `AllocationProblem`s with the cone linearised as an inscribed k-sided pyramid
    (`solve`: `cone_program`).

    k: number of facets (>= 3; 4 by default).
    phase: [rad] rotation of the pyramid about the normal, measured from the d axis.
    solver: a qpsolvers backend name (must be in `qpsolvers.available_solvers`).
    solver_options: keyword options forwarded to the backend.

    `solve` raises `AllocationError` (carrying the problem) when the backend finds no
    solution or returns non-finite forces. Iterations are reported as -1 (qpsolvers does not
    pass them on).
    """

    program = "pyramid QP"

    def __init__(
        self,
        k: int = 4,
        phase: float = 0.0,
        solver: str = "clarabel",
        solver_options: Mapping[str, Any] | None = None,
    ) -> None:
        if int(k) != k or k < 3:
            raise ValueError(f"pyramid needs an integer k >= 3 facets, got {k!r}")
        if solver not in qpsolvers.available_solvers:
            raise ValueError(
                f"qpsolvers backend {solver!r} is not installed; "
                f"available: {', '.join(qpsolvers.available_solvers) or 'none'}"
            )
        self.k = int(k)
        self.phase = float(phase)
        self.solver = solver
        self.solver_options = {"verbose": False, **dict(solver_options or {})}
        angles = (2 * np.arange(self.k) + 1) * math.pi / self.k + self.phase
        self.facet_directions = np.column_stack((np.cos(angles), np.sin(angles)))
        """(k, 2) unit facet normals in the (d, c) tangent plane."""
        self.cone_scale = math.cos(math.pi / self.k)
        """Inscribed facet distance per unit mu f_n."""
        self._patterns: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = {}

    def _pattern(self, m: int):
        """CSC (row indices, indptr, template data, mu positions) of G for m contacts."""
        if m not in self._patterns:
            k, rows_per = self.k, self.k + 2
            indices, data, counts, mu_pos = [], [], [], []
            for i in range(m):
                r0 = rows_per * i
                # column f_n: facet rows (-mu cos(pi/k)), lower row (-1), upper row (+1)
                mu_pos += list(range(len(data), len(data) + k))
                indices += list(range(r0, r0 + k)) + [r0 + k, r0 + k + 1]
                data += [0.0] * k + [-1.0, 1.0]
                counts.append(k + 2)
                for col in range(2):  # columns f_d, f_c: facet direction components
                    indices += list(range(r0, r0 + k))
                    data += self.facet_directions[:, col].tolist()
                    counts.append(k)
            self._patterns[m] = (
                np.array(indices, dtype=np.int64),
                np.concatenate(([0], np.cumsum(counts))).astype(np.int64),
                np.array(data),
                np.array(mu_pos, dtype=np.int64),
            )
        return self._patterns[m]

    def inequalities(self, problem: AllocationProblem) -> tuple[sp.csc_matrix, np.ndarray]:
        """(G, h) with G f <= h encoding the pyramids and normal bounds, f stacked (3m,)."""
        m = problem.n_contacts
        indices, indptr, template, mu_pos = self._pattern(m)
        data = template.copy()
        data[mu_pos] = -problem.mu * self.cone_scale
        rows = (self.k + 2) * m
        G = sp.csc_matrix((data, indices, indptr), shape=(rows, 3 * m))
        h = np.zeros(rows)
        h[self.k :: self.k + 2] = -problem.gamma_low
        h[self.k + 1 :: self.k + 2] = problem.gamma_up
        return G, h

    def _solve(self, problem: AllocationProblem) -> Solved:
        H, g, _ = problem.quadratic()
        G, h = self.inequalities(problem)
        qp = qpsolvers.Problem(sp.csc_matrix(H), g, G, h)
        t1 = time.perf_counter()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                result = qpsolvers.solve_problem(qp, solver=self.solver, **self.solver_options)
        except Exception as exc:
            raise AllocationError(
                f"{self.solver} failed: {exc!r}", problem, "solver failure"
            ) from exc
        t2 = time.perf_counter()
        status = str(result.extras.get("status", "Solved" if result.found else "NotSolved"))
        found = bool(result.found) and result.x is not None
        detail = f"{self.solver} status {status}"
        return Solved(result.x, status, found, -1, detail, t1, t2)
