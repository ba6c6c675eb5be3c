"""Allocation latency benchmark: reused vs fresh Clarabel SOCP solver, and the pyramid QP.

`run_socp_bench` times `solve(problem)` end to end (build or data update, solve, solution
object) on a stream of realistic grasp problems: a thumb opposing up to four fingers around
a small object, whose normals, load, friction estimate, lower bounds and previous targets drift
slightly from tick to tick, with f_prev the previous solution, as the controller sees them.
Only allocation is timed here; the full controller tick benchmark lives elsewhere.
"""

from __future__ import annotations

import time

import numpy as np

from ..control.allocation import AllocationProblem, tighten_lower_bounds
from ..control.contact import tangent_basis
from ..control.pyramid import PyramidAllocator
from ..control.socp import SocpAllocator
from ..core.types import GRAVITY

_NOMINAL_NORMALS = np.array(
    [
        [1.0, 0.0, 0.15],  # thumb pushes +x
        [-1.0, 0.35, 0.1],  # index
        [-1.0, 0.0, 0.1],  # middle
        [-1.0, -0.35, 0.1],  # ring
        [0.0, -1.0, 0.0],  # a fifth (palm-side) contact for m = 5
    ]
)


def _basis(normal: np.ndarray) -> np.ndarray:
    n = normal / np.linalg.norm(normal)
    d, c = tangent_basis(n)
    return np.column_stack((n, d, c))


def grasp_problem_stream(n: int, n_contacts: int = 4, seed: int = 0):
    """Yield `n` slowly varying grasp problems (f_prev set to zeros; see `run_socp_bench`)."""
    if not 1 <= n_contacts <= len(_NOMINAL_NORMALS):
        raise ValueError(f"n_contacts must be in 1..{len(_NOMINAL_NORMALS)}, got {n_contacts}")
    rng = np.random.default_rng(seed)
    normals = _NOMINAL_NORMALS[:n_contacts].copy()
    mass, mu = 0.1, 0.6
    for _ in range(n):
        normals += rng.normal(0.0, 0.01, normals.shape)  # pads roll a little
        normals = 0.98 * normals + 0.02 * _NOMINAL_NORMALS[:n_contacts]
        mass = float(np.clip(mass + rng.normal(0.0, 0.001), 0.05, 0.2))
        mu = float(np.clip(mu + rng.normal(0.0, 0.005), 0.4, 1.0))
        support = mass * GRAVITY * np.array([0.0, 0.0, 1.0]) + rng.normal(0.0, 0.01, 3)
        tangential = np.abs(rng.normal(0.15, 0.05, n_contacts))
        gamma_low = tighten_lower_bounds(tangential, mu, 2.5)
        bases = np.array([_basis(v) for v in normals])
        yield AllocationProblem(bases, mu, support, np.zeros((n_contacts, 3)), gamma_low, 2.5)


def _with_prev(problem: AllocationProblem, f_prev: np.ndarray) -> AllocationProblem:
    return AllocationProblem(
        problem.bases,
        problem.mu,
        problem.gravity_support,
        f_prev,
        problem.gamma_low,
        problem.gamma_up,
        problem.beta1,
        problem.beta2,
    )


def _percentiles_ms(samples: list[float]) -> tuple[float, float]:
    arr = np.asarray(samples) * 1e3
    return float(np.percentile(arr, 50)), float(np.percentile(arr, 99))


def run_socp_bench(n_solves: int = 10000, n_contacts: int = 4, seed: int = 0) -> dict:
    """Latency [ms] of allocation on `n_solves` ticks of a simulated grasp.

    Returns a dict with p50/p99 [ms] for the reused SOCP solver (`socp_reused_*`), a fresh
    Clarabel solver per solve (`socp_fresh_*`) and the 4-sided pyramid QP through qpsolvers
    (`pyramid_*`), all on the same problems in one run, plus mean iterations, the largest
    difference between reused and fresh solutions [N] (`reuse_max_abs_diff_n`) and the
    solver rebuilds the reused allocator needed (expected 0). Prints nothing.
    """
    if n_solves < 1:
        raise ValueError(f"n_solves must be >= 1, got {n_solves}")
    reused, fresh, pyramid = SocpAllocator(), SocpAllocator(reuse=False), PyramidAllocator()
    t_reused, t_fresh, t_pyr, iters = [], [], [], []
    max_diff = 0.0
    f_prev = np.zeros((n_contacts, 3))
    for base in grasp_problem_stream(n_solves, n_contacts, seed):
        problem = _with_prev(base, f_prev)
        t0 = time.perf_counter()
        sol = reused.solve(problem)
        t1 = time.perf_counter()
        sol_fresh = fresh.solve(problem)
        t2 = time.perf_counter()
        pyramid.solve(problem)
        t3 = time.perf_counter()
        t_reused.append(t1 - t0)
        t_fresh.append(t2 - t1)
        t_pyr.append(t3 - t2)
        iters.append(sol.iterations)
        max_diff = max(max_diff, float(np.abs(sol.forces_local - sol_fresh.forces_local).max()))
        f_prev = sol.forces_local
    out = {"n_solves": n_solves, "n_contacts": n_contacts, "seed": seed}
    for name, samples in (("socp_reused", t_reused), ("socp_fresh", t_fresh), ("pyramid", t_pyr)):
        out[f"{name}_p50_ms"], out[f"{name}_p99_ms"] = _percentiles_ms(samples)
    out["socp_mean_iterations"] = float(np.mean(iters))
    out["reuse_max_abs_diff_n"] = max_diff
    out["reused_rebuilds"] = reused.rebuilds
    return out
