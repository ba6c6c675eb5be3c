"""Exact SOCP force allocation with Clarabel (true second-order friction cones).

Variables: stacked local forces x = (f_1, ..., f_m), f_i = (f_n, f_d, f_c) [N].
Clarabel form: minimise 0.5 x^T P x + q^T x subject to A x + s = b, s in K, with
K = R_+^{2m} x SOC(3)^m:

- rows 2i, 2i+1 (nonnegative): s = f_n - gamma_low_i and s = gamma_up - f_n;
- rows 2m + 3i .. 2m + 3i + 2 (SecondOrderConeT(3)): s = (mu~ f_n, f_d, f_c), i.e.
  ||(f_d, f_c)|| <= mu~ f_n.

P is the dense upper triangle of 2 (B^T B + (beta1 + beta2) I) (B with the torque rows
below it when the problem has a moment balance, `AllocationProblem.balance_rows`) with a
fixed CSC pattern (explicit zeros kept), so one solver per contact count is reused through
`DefaultSolver.update(P=, q=, A=, b=)` with value arrays only. Clarabel forbids updates when
the presolver has removed rows (it does so for infinite bounds), so presolve is off and every
bound is finite. Only `mu~` changes inside A.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import clarabel
import numpy as np
import scipy.sparse as sp

from .allocation import MAX_CONTACTS, AllocationError, AllocationProblem
from .cone_program import ConeProgramAllocator, Solved

DEFAULT_SETTINGS: dict[str, Any] = {
    "verbose": False,
    "presolve_enable": False,  # data updates are refused once the presolver reduced the problem
    "input_sparse_dropzeros": False,  # keep the explicit zeros of the fixed P pattern
    "max_iter": 100,
}
"""Clarabel settings the allocator starts from; `SocpAllocator(settings=...)` overrides them."""


@dataclass(frozen=True, eq=False)
class ConicProgram:
    """The Clarabel data of one problem, for inspection (not used in the hot path).

    P: (3m, 3m) CSC upper triangle; q: (3m,); A: (5m, 3m) CSC; b: (5m,);
    cone_dims: (("nonneg", 2m), ("soc", 3), ...) in row order; constant: objective offset
    [N^2] so that objective = 0.5 x^T P x + q^T x + constant.
    """

    P: sp.csc_matrix
    q: np.ndarray
    A: sp.csc_matrix
    b: np.ndarray
    cone_dims: tuple[tuple[str, int], ...]
    constant: float


class _Structure:
    """Fixed CSC patterns and value templates for one contact count m."""

    def __init__(self, m: int) -> None:
        n = 3 * m
        self.m, self.n = m, n
        # P: full upper triangle, column-major (column j holds rows 0..j).
        cols, rows = np.tril_indices(n)
        self.p_take = rows * n + cols  # flat index into the dense (n, n) Hessian
        self.p_indices = rows.astype(np.int64)
        self.p_indptr = np.concatenate(([0], np.cumsum(np.arange(1, n + 1)))).astype(np.int64)
        self.p_diag = self.p_indptr[1:] - 1  # the diagonal closes each column
        # A: per contact, column f_n holds rows (2i lower, 2i+1 upper, 2m+3i cone),
        # columns f_d, f_c one cone row each. Values: -1, +1, -mu, -1, -1.
        a_indices, a_data, a_counts = [], [], []
        for i in range(m):
            soc = 2 * m + 3 * i
            a_indices += [2 * i, 2 * i + 1, soc, soc + 1, soc + 2]
            a_data += [-1.0, 1.0, -1.0, -1.0, -1.0]
            a_counts += [3, 1, 1]
        self.a_indices = np.array(a_indices, dtype=np.int64)
        self.a_indptr = np.concatenate(([0], np.cumsum(a_counts))).astype(np.int64)
        self.a_template = np.array(a_data)
        self.a_mu_pos = 5 * np.arange(m) + 2
        self.n_rows = 5 * m
        self.cones = [clarabel.NonnegativeConeT(2 * m)] + [
            clarabel.SecondOrderConeT(3) for _ in range(m)
        ]
        self.cone_dims = (("nonneg", 2 * m),) + (("soc", 3),) * m

    def values(self, problem: AllocationProblem):
        """(P data, q, A data, b) for `problem` (hot path; equals `problem.quadratic()`)."""
        if problem.torque_weight > 0.0:
            B, y = problem.balance_rows()
        else:
            B, y = problem.bases.transpose(1, 0, 2).reshape(3, self.n), problem.gravity_support
        p_data = (B.T @ B).ravel()[self.p_take]
        p_data[self.p_diag] += problem.beta1 + problem.beta2
        p_data *= 2.0
        q = y @ B
        q += problem.beta1 * problem.f_prev.ravel()
        q *= -2.0
        a_data = self.a_template.copy()
        a_data[self.a_mu_pos] = -problem.mu
        b = np.zeros(self.n_rows)
        b[0 : 2 * self.m : 2] = -problem.gamma_low
        b[1 : 2 * self.m : 2] = problem.gamma_up
        return p_data, q, a_data, b

    def matrices(self, p_data: np.ndarray, a_data: np.ndarray):
        """CSC P and A with the fixed patterns (explicit zeros kept)."""
        P = sp.csc_matrix((p_data, self.p_indices, self.p_indptr), shape=(self.n, self.n))
        A = sp.csc_matrix((a_data, self.a_indices, self.a_indptr), shape=(self.n_rows, self.n))
        return P, A


_STRUCTURES: dict[int, _Structure] = {}


def _structure(m: int) -> _Structure:
    if m not in _STRUCTURES:
        _STRUCTURES[m] = _Structure(m)
    return _STRUCTURES[m]


def conic_program(problem: AllocationProblem) -> ConicProgram:
    """The Clarabel data (P, q, A, b, cones) the SOCP allocator would solve for `problem`."""
    st = _structure(problem.n_contacts)
    p_data, q, a_data, b = st.values(problem)
    P, A = st.matrices(p_data, a_data)
    constant = problem.quadratic()[2]
    return ConicProgram(P=P, q=q, A=A, b=b, cone_dims=st.cone_dims, constant=constant)


def _is_fatal(exc: BaseException) -> bool:
    return isinstance(exc, (KeyboardInterrupt, SystemExit, GeneratorExit))


class SocpAllocator(ConeProgramAllocator):
    """Solves `AllocationProblem`s as exact SOCPs with Clarabel (`solve`: `cone_program`).

    reuse: keep one Clarabel solver per contact count and update its data each solve (fast);
        False builds a fresh solver every time (for comparison).
    settings: Clarabel settings overriding `DEFAULT_SETTINGS` (e.g. {"max_iter": 30}).
        presolve_enable=True is refused with reuse, since Clarabel then rejects updates.
    accept_almost_solved: also accept Clarabel's "AlmostSolved" (reduced tolerances, about
        5e-5) instead of raising. Off by default: only "Solved" is returned.

    `solve` raises `AllocationError` (carrying the problem) on any other status, on a
    solver failure, or on non-finite output. `rebuilds` counts solvers built after a refused
    data update (expected 0).
    """

    program = "SOCP"

    def __init__(
        self,
        reuse: bool = True,
        settings: Mapping[str, Any] | None = None,
        accept_almost_solved: bool = False,
    ) -> None:
        self.reuse = bool(reuse)
        self.settings_dict = {**DEFAULT_SETTINGS, **dict(settings or {})}
        if self.reuse and self.settings_dict.get("presolve_enable", False):
            raise ValueError("presolve_enable=True forbids Clarabel data updates; use reuse=False")
        self._settings = clarabel.DefaultSettings()
        for key, value in self.settings_dict.items():
            if not hasattr(self._settings, key):
                valid = ", ".join(k for k in dir(self._settings) if not k.startswith("_"))
                raise ValueError(f"unknown Clarabel setting {key!r}; valid settings: {valid}")
            setattr(self._settings, key, value)
        self._accepted = {"Solved", "AlmostSolved"} if accept_almost_solved else {"Solved"}
        self._solvers: dict[int, Any] = {}
        self.rebuilds = 0

    def reset(self) -> None:
        """Drop the cached solvers (the next solve builds fresh ones)."""
        self._solvers.clear()

    def _new_solver(self, st: _Structure, p_data, q, a_data, b):
        P, A = st.matrices(p_data, a_data)
        return clarabel.DefaultSolver(P, q, A, b, st.cones, self._settings)

    def _solve(self, problem: AllocationProblem) -> Solved:
        m = problem.n_contacts
        if not 1 <= m <= MAX_CONTACTS:  # guarded by AllocationProblem too
            raise AllocationError(f"unsupported contact count {m}", problem, "bad problem")
        st = _structure(m)
        p_data, q, a_data, b = st.values(problem)
        try:
            solver = self._solvers.get(m) if self.reuse else None
            if solver is None:
                solver = self._new_solver(st, p_data, q, a_data, b)
                if self.reuse:
                    self._solvers[m] = solver
            else:
                try:
                    solver.update(P=p_data, q=q, A=a_data, b=b)
                except Exception:
                    solver = self._new_solver(st, p_data, q, a_data, b)
                    self._solvers[m] = solver
                    self.rebuilds += 1
            t1 = time.perf_counter()
            result = solver.solve()
            t2 = time.perf_counter()
        except BaseException as exc:  # pyo3 panics derive from BaseException
            if _is_fatal(exc):
                raise
            self._solvers.pop(m, None)
            raise AllocationError(f"Clarabel failed: {exc!r}", problem, "solver failure") from exc
        status = str(result.status)
        detail = f"Clarabel status {status} after {result.iterations} iterations"
        return Solved(result.x, status, status in self._accepted, result.iterations, detail,
                      t1, t2)
