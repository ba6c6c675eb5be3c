"""What the two cone-program allocators share: one `solve` around each one's own solver.

`socp.SocpAllocator` (the exact cone, Clarabel) and `pyramid.PyramidAllocator` (the cone
linearised, a QP through qpsolvers) solve the same `AllocationProblem`. Both check the problem,
time the build and the solve [s], refuse a status they do not accept and non-finite forces
with an `AllocationError` that carries the problem and names the solver's status and the
problem (`AllocationProblem.describe`: the caps one per contact or one for all), and return an
`AllocationSolution`. A subclass gives `_solve(problem) -> Solved` and `program` (its name in
messages).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .allocation import AllocationError, AllocationProblem, AllocationSolution
from .exact_ops import all_finite


@dataclass(frozen=True)
class Solved:
    """One solver run: stacked local forces x (3m,) [N] (None: none), the solver's status,
    whether it is accepted, its iterations (-1: not reported), `detail` for a refusal's
    message, and t_built / t_solved, `time.perf_counter()` [s] when the data was built and
    when the solver returned."""

    x: np.ndarray | None
    status: str
    accepted: bool
    iterations: int
    detail: str
    t_built: float
    t_solved: float


class ConeProgramAllocator:
    """Base of the cone-program allocators (module doc)."""

    program = "cone program"
    """The program's name in error messages."""

    def _solve(self, problem: AllocationProblem) -> Solved:
        raise NotImplementedError

    def solve(self, problem: AllocationProblem) -> AllocationSolution:
        """Optimal targets for `problem`; AllocationError if not solved or not finite."""
        if not isinstance(problem, AllocationProblem):
            raise TypeError(f"expected an AllocationProblem, got {type(problem).__name__}")
        m = problem.n_contacts
        t0 = time.perf_counter()
        run = self._solve(problem)
        if not run.accepted or run.x is None:
            raise AllocationError(
                f"{self.program} not solved: {run.detail} ({problem.describe()})",
                problem,
                run.status,
            )
        x = np.asarray(run.x, dtype=float)
        if x.shape != (3 * m,) or not all_finite(x):
            raise AllocationError(
                f"{self.program} returned non-finite forces", problem, "non-finite output"
            )
        return AllocationSolution.from_forces(
            problem, x.reshape(m, 3), run.status, run.iterations, run.t_built - t0,
            run.t_solved - run.t_built,
        )
