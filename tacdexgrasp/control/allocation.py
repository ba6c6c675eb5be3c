"""Force-allocation problem and solution values, shared by the SOCP and pyramid allocators.

The problem (paper, Sec. "Second-Order Cone Programming with Tactile Feedback"): find local
contact forces f_i = (f_n, f_d, f_c) [N] minimising

    ||sum_i B_i f_i - G~||^2 + beta1 ||f - f_prev||^2 + beta2 ||f||^2

subject to ||(f_d, f_c)|| <= mu~ f_n and gamma_low_i <= f_n <= gamma_up, where B_i = [n d c]
is the world-from-local basis of contact i and G~ [N] the support the grasp must supply
(pointing up). Building a problem is separate from solving it: an `AllocationProblem` can be
inspected, saved and replayed without a solver.

Moment balance (an addition of the improved method; off by default, the paper's problem):
with `torque_weight` w > 0 [1/m^2] the objective also has w ||sum_i r_i x B_i f_i - T~||^2,
r_i [m] contact i's position relative to a reference point and T~ [N*m] the torque about it
the grasp must supply (an object held off its centre of mass).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tacdexgrasp.control.exact_ops import clip
from tacdexgrasp.control.once import once
from tacdexgrasp.control.params import AllocatorParams

MAX_CONTACTS = 5
"""Most contacts an allocation problem may have (four fingers plus a spare)."""

ORTHONORMAL_TOL = 1e-6
"""Tolerance on |B^T B - I| and det(B) - 1 when checking a contact basis."""

DEFAULT_GAMMA_UP = AllocatorParams.gamma_up
"""Paper's upper bound on the normal force [N] (LEAP hand limit; `AllocatorParams`' default)."""

DEFAULT_BETA1 = AllocatorParams.beta1
"""Default smoothness weight beta1 (dimensionless; both terms are in N^2; `AllocatorParams`')."""

DEFAULT_BETA2 = AllocatorParams.beta2
"""Default force-penalty weight beta2 (dimensionless; `AllocatorParams`')."""


def _frozen_array(value, name: str, shape: tuple[int, ...], check: bool = True) -> np.ndarray:
    """Float copy of `value` with `shape`, read-only; ValueError naming `name` otherwise.
    check=False leaves the finiteness check to the caller (`_check_finite`: one pass over a
    problem's arrays)."""
    if type(value) is np.ndarray and value.dtype == np.float64:
        arr = value.copy()  # the common case, without np.array's conversion
    else:
        try:
            arr = np.array(value, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{name} must be numeric, got {value!r}") from exc
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    if check and not _all_finite(arr):
        raise ValueError(f"{name} must be finite (no NaN/inf), got {arr.tolist()}")
    arr.flags.writeable = False
    return arr


def _check_finite(named: dict[str, np.ndarray]) -> None:
    """ValueError naming the first of `named`'s float arrays with a NaN or inf value, the
    message `_frozen_array` gives; one finiteness pass over all of them when none has."""
    if _all_finite(_CONCAT([a.reshape(-1) for a in named.values()])):
        return
    for name, arr in named.items():
        if not _all_finite(arr):
            raise ValueError(f"{name} must be finite (no NaN/inf), got {arr.tolist()}")


_CONCAT = np.concatenate


def _all_finite(arr: np.ndarray) -> bool:
    """Whether every value of a float array is finite (the ufuncs called directly: cheaper
    than np.isfinite(arr).all() for the few values of a problem)."""
    return bool(_AND(_ISFINITE(arr), axis=None))


_ISFINITE, _AND = np.isfinite, np.logical_and.reduce


def _finite_scalar(value, name: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a real number, got {value!r}") from exc
    if not math.isfinite(x):
        raise ValueError(f"{name} must be finite, got {x}")
    return x


def _basis_errors(bases: np.ndarray) -> tuple[list[float], list[float]]:
    """([m] max |B^T B - I|, [m] det B) of (m, 3, 3) bases [n d c], in Python floats
    (cheaper than numpy for a few 3 x 3 matrices; det as n . (d x c))."""
    errors, dets = [], []
    for (n0, d0, c0), (n1, d1, c1), (n2, d2, c2) in bases.tolist():
        errors.append(max(
            abs(n0 * n0 + n1 * n1 + n2 * n2 - 1.0),
            abs(d0 * d0 + d1 * d1 + d2 * d2 - 1.0),
            abs(c0 * c0 + c1 * c1 + c2 * c2 - 1.0),
            abs(n0 * d0 + n1 * d1 + n2 * d2),
            abs(n0 * c0 + n1 * c1 + n2 * c2),
            abs(d0 * c0 + d1 * c1 + d2 * c2),
        ))
        dets.append(
            n0 * (d1 * c2 - d2 * c1) + n1 * (d2 * c0 - d0 * c2) + n2 * (d0 * c1 - d1 * c0)
        )
    return errors, dets


def _zeros(shape: tuple[int, ...]) -> np.ndarray:
    """A shared read-only array of zeros (the default moment-balance data)."""
    if shape not in _ZEROS:
        _ZEROS[shape] = np.zeros(shape)
        _ZEROS[shape].flags.writeable = False
    return _ZEROS[shape]


_ZEROS: dict[tuple[int, ...], np.ndarray] = {}


@dataclass(frozen=True, eq=False)
class AllocationProblem:
    """One force-allocation problem (the SOCP of the paper, before any solver sees it).

    bases: (m, 3, 3) world-from-local matrices [n d c] per contact (orthonormal, n = d x c).
    mu: estimated friction coefficient mu~ (> 0).
    gravity_support: (3,) [N] G~, the world force the grasp must supply (pointing up).
    f_prev: (m, 3) [N] previous local targets (f_n, f_d, f_c), for the smoothness term.
    gamma_low: (m,) [N] per-contact lower bounds on f_n (>= 0; a scalar is broadcast).
        gamma_low_i > gamma_up is representable but infeasible: the solvers report it.
    gamma_up: [N] upper bound on every f_n (> 0): a number, or (m,) one per contact (the
        improved method's per-finger force caps).
    beta1, beta2: weights (>= 0) of the smoothness and force-penalty terms.
    torque_arms: (m, 3) [m] contact positions relative to the torque's reference point
        (None = zeros); torque_support: (3,) [N*m] T~ (None = zeros); torque_weight:
        [1/m^2] w >= 0 of the moment-balance term (0 = the paper's problem; module doc).

    Arrays are copied and made read-only. Equality compares values exactly.
    """

    bases: np.ndarray
    mu: float
    gravity_support: np.ndarray
    f_prev: np.ndarray
    gamma_low: np.ndarray
    gamma_up: float = DEFAULT_GAMMA_UP
    beta1: float = DEFAULT_BETA1
    beta2: float = DEFAULT_BETA2
    torque_arms: np.ndarray | None = None
    torque_support: np.ndarray | None = None
    torque_weight: float = 0.0

    def __post_init__(self) -> None:
        # shapes first, then one finiteness pass over every array (`_check_finite`, which
        # names the first non-finite one), then the values' own conditions
        try:
            bases = np.array(self.bases, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"bases must be numeric (m, 3, 3), got {self.bases!r}") from exc
        if bases.ndim != 3 or bases.shape[1:] != (3, 3):
            raise ValueError(f"bases must have shape (m, 3, 3), got {bases.shape}")
        m = bases.shape[0]
        if not 1 <= m <= MAX_CONTACTS:
            raise ValueError(f"number of contacts must be in 1..{MAX_CONTACTS}, got {m}")
        bases.flags.writeable = False
        named = {"bases": bases}
        up = self.gamma_up
        up_ndim = up.ndim if type(up) is np.ndarray else np.ndim(up)
        if isinstance(up, (int, float)) or up_ndim == 0:
            gamma_up = _finite_scalar(self.gamma_up, "gamma_up")
        else:
            gamma_up = named["gamma_up"] = _frozen_array(up, "gamma_up", (m,), check=False)
        if isinstance(self.gamma_low, (int, float)):
            gamma_low = np.full(m, float(self.gamma_low))
        elif type(self.gamma_low) is np.ndarray and self.gamma_low.ndim == 1:
            gamma_low = self.gamma_low  # one copy, inside _frozen_array
        else:
            gl = np.array(self.gamma_low, dtype=float)
            gamma_low = np.full(m, float(gl)) if gl.ndim == 0 else gl
        gamma_low = named["gamma_low"] = _frozen_array(gamma_low, "gamma_low", (m,), check=False)
        if self.torque_arms is None:
            arms = _zeros((m, 3))
        else:
            arms = named["torque_arms"] = _frozen_array(self.torque_arms, "torque_arms", (m, 3),
                                                        check=False)
        if self.torque_support is None:
            torque = _zeros((3,))
        else:
            torque = named["torque_support"] = _frozen_array(
                self.torque_support, "torque_support", (3,), check=False)
        support = named["gravity_support"] = _frozen_array(
            self.gravity_support, "gravity_support", (3,), check=False)
        f_prev = named["f_prev"] = _frozen_array(self.f_prev, "f_prev", (m, 3), check=False)
        _check_finite(named)
        gram_err, dets = _basis_errors(bases)
        bad = [
            i for i, (e, d) in enumerate(zip(gram_err, dets, strict=True))
            if not (e <= ORTHONORMAL_TOL and abs(d - 1.0) <= ORTHONORMAL_TOL)
        ]
        if bad:
            raise ValueError(
                f"bases of contacts {bad} are not right-handed orthonormal [n d c] "
                f"(|B^T B - I| = {[gram_err[i] for i in bad]}, det = {[dets[i] for i in bad]})"
            )
        mu = _finite_scalar(self.mu, "mu")
        if mu <= 0.0:
            raise ValueError(f"mu must be > 0, got {mu}")
        if type(gamma_up) is float:
            if gamma_up <= 0.0:
                raise ValueError(f"gamma_up must be > 0 [N], got {gamma_up}")
        elif min(gamma_up.tolist()) <= 0.0:
            raise ValueError(f"gamma_up must be > 0 [N], got {gamma_up.tolist()}")
        if min(gamma_low.tolist()) < 0.0:
            raise ValueError(f"gamma_low must be >= 0 [N], got {gamma_low.tolist()}")
        beta1 = _finite_scalar(self.beta1, "beta1")
        beta2 = _finite_scalar(self.beta2, "beta2")
        if beta1 < 0.0 or beta2 < 0.0:
            raise ValueError(f"beta1 and beta2 must be >= 0, got {beta1}, {beta2}")
        torque_weight = _finite_scalar(self.torque_weight, "torque_weight")
        if torque_weight < 0.0:
            raise ValueError(f"torque_weight must be >= 0 [1/m^2], got {torque_weight}")
        setattr_ = object.__setattr__
        setattr_(self, "bases", bases)
        setattr_(self, "mu", mu)
        setattr_(self, "gravity_support", support)
        setattr_(self, "f_prev", f_prev)
        setattr_(self, "gamma_low", gamma_low)
        setattr_(self, "gamma_up", gamma_up)
        setattr_(self, "beta1", beta1)
        setattr_(self, "beta2", beta2)
        setattr_(self, "torque_arms", arms)
        setattr_(self, "torque_support", torque)
        setattr_(self, "torque_weight", torque_weight)

    # ---- construction helpers -------------------------------------------------------------

    @classmethod
    def from_contacts(
        cls,
        contacts,
        mu: float,
        gravity_support,
        f_prev=None,
        gamma_low=0.0,
        gamma_up: float = DEFAULT_GAMMA_UP,
        beta1: float = DEFAULT_BETA1,
        beta2: float = DEFAULT_BETA2,
        torque_arms=None,
        torque_support=None,
        torque_weight: float = 0.0,
    ) -> AllocationProblem:
        """Problem from a sequence of `contact.Contact` (their `basis`) or a `ContactSet`;
        f_prev None = zeros."""
        if hasattr(contacts, "bases"):  # a ContactSet: its bases, computed once per tick
            bases = contacts.bases
        else:
            bases = np.array([c.basis for c in contacts], dtype=float).reshape(-1, 3, 3)
        if f_prev is None:
            f_prev = np.zeros((bases.shape[0], 3))
        return cls(
            bases, mu, gravity_support, f_prev, gamma_low, gamma_up, beta1, beta2,
            torque_arms, torque_support, torque_weight,
        )

    # ---- views of the problem -------------------------------------------------------------

    @property
    def n_contacts(self) -> int:
        """Number of contacts m."""
        return int(self.bases.shape[0])

    def describe(self) -> str:
        """One line for error messages: m, mu~ and the normal-force cap (its largest value
        when there is one per contact) [N]."""
        caps = np.asarray(self.gamma_up, float)
        cap = f"{float(caps):.3g}" if caps.ndim == 0 else f"{caps.max():.3g} (max of {caps.size})"
        return f"m={self.n_contacts}, mu={self.mu:.3g}, gamma_up={cap} N"

    def grasp_matrix(self) -> np.ndarray:
        """(3, 3m) map from stacked local forces to the net world force [B_1 ... B_m]."""
        return self.bases.transpose(1, 0, 2).reshape(3, 3 * self.n_contacts)

    def torque_matrix(self) -> np.ndarray:
        """(3, 3m) map from stacked local forces to the net torque [m] [r_i]x B_i."""
        r = self.torque_arms
        skew = np.zeros((self.n_contacts, 3, 3))
        skew[:, 0, 1], skew[:, 0, 2], skew[:, 1, 2] = -r[:, 2], r[:, 1], -r[:, 0]
        skew -= skew.transpose(0, 2, 1)
        return (skew @ self.bases).transpose(1, 0, 2).reshape(3, 3 * self.n_contacts)

    def balance_rows(self) -> tuple[np.ndarray, np.ndarray]:
        """(A, y): the balance terms as ||A f - y||^2; the grasp matrix and G~, with
        sqrt(w) times the torque rows and T~ below them when torque_weight w > 0."""
        B = self.grasp_matrix()
        if self.torque_weight == 0.0:
            return B, self.gravity_support
        root = math.sqrt(self.torque_weight)
        A = np.vstack([B, root * self.torque_matrix()])
        return A, np.concatenate([self.gravity_support, root * self.torque_support])

    def quadratic(self) -> tuple[np.ndarray, np.ndarray, float]:
        """(H, g, c) with objective(f) = 0.5 f^T H f + g^T f + c, f stacked (3m,) [N].

        H = 2 (A^T A + (beta1 + beta2) I), g = -2 (A^T y + beta1 f_prev),
        c = |y|^2 + beta1 |f_prev|^2, with (A, y) = `balance_rows()` (B and G~ without the
        moment balance).
        """
        A, y = self.balance_rows()
        fp = self.f_prev.reshape(-1)
        H = 2.0 * (A.T @ A)
        H[np.diag_indices_from(H)] += 2.0 * (self.beta1 + self.beta2)
        g = -2.0 * (A.T @ y + self.beta1 * fp)
        c = float(y @ y + self.beta1 * (fp @ fp))
        return H, g, c

    def world_forces(self, forces_local) -> np.ndarray:
        """(m, 3) world forces [N] from (m, 3) local forces (f_n, f_d, f_c)."""
        return np.einsum("kij,kj->ki", self.bases, np.asarray(forces_local, float))

    def balance_residual(self, forces_local) -> np.ndarray:
        """(3,) [N] sum_i B_i f_i - G~."""
        return self.world_forces(forces_local).sum(axis=0) - self.gravity_support

    def torque_residual(self, forces_local) -> np.ndarray:
        """(3,) [N*m] sum_i r_i x B_i f_i - T~."""
        world = self.world_forces(forces_local)
        return np.cross(self.torque_arms, world).sum(axis=0) - self.torque_support

    def objective(self, forces_local) -> float:
        """The objective E_eq + beta1 E_smt + beta2 E_pen [N^2] at `forces_local` (plus the
        weighted moment balance when torque_weight > 0)."""
        f = np.asarray(forces_local, float)
        r = self.balance_residual(f)
        value = r @ r + self.beta1 * np.sum((f - self.f_prev) ** 2) + self.beta2 * np.sum(f**2)
        if self.torque_weight > 0.0:
            t = self.torque_residual(f)
            value += self.torque_weight * (t @ t)
        return float(value)

    def cone_violation(self, forces_local) -> np.ndarray:
        """(m,) [N] ||(f_d, f_c)|| - mu f_n per contact (<= 0 inside the cone)."""
        f = np.asarray(forces_local, float)
        return np.hypot(f[:, 1], f[:, 2]) - self.mu * f[:, 0]

    def bound_violation(self, forces_local) -> np.ndarray:
        """(m,) [N] how far each f_n lies outside [gamma_low_i, gamma_up_i] (0 inside)."""
        fn = np.asarray(forces_local, float)[:, 0]
        return np.maximum.reduce([self.gamma_low - fn, fn - self.gamma_up, np.zeros_like(fn)])

    # ---- equality and persistence ---------------------------------------------------------

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, AllocationProblem):
            return NotImplemented
        return all(np.array_equal(getattr(self, k), getattr(other, k)) for k in _FIELDS)

    __hash__ = None  # mutable-looking array fields: values are compared, not hashed

    def to_dict(self) -> dict:
        """Plain-Python form (lists and floats), suitable for JSON."""
        return {k: np.asarray(getattr(self, k)).tolist() for k in _FIELDS}

    @classmethod
    def from_dict(cls, data: dict) -> AllocationProblem:
        """Inverse of `to_dict`; raises ValueError naming missing keys (the moment-balance
        keys may be missing: files written before them hold the paper's problem)."""
        missing = [k for k in _FIELDS if k not in data and k not in _OPTIONAL_FIELDS]
        if missing:
            raise ValueError(f"allocation problem data lacks {missing}; expected keys {_FIELDS}")
        return cls(**{k: data[k] for k in _FIELDS if k in data})

    def save(self, path) -> Path:
        """Write to `path`: ``.json`` as text, anything else as ``.npz`` (exact floats)."""
        path = Path(path)
        if path.suffix.lower() == ".json":
            path.write_text(json.dumps(self.to_dict(), indent=1))
        else:
            if path.suffix.lower() != ".npz":
                path = path.with_name(path.name + ".npz")
            np.savez(path, **{k: np.asarray(getattr(self, k)) for k in _FIELDS})
        return path

    @classmethod
    def load(cls, path) -> AllocationProblem:
        """Read a problem written by `save` (``.json`` or ``.npz``)."""
        path = Path(path)
        if path.suffix.lower() == ".json":
            return cls.from_dict(json.loads(path.read_text()))
        with np.load(path) as data:
            return cls.from_dict({k: data[k] for k in data.files})


_OPTIONAL_FIELDS = ("torque_arms", "torque_support", "torque_weight")
_FIELDS = (
    "bases", "mu", "gravity_support", "f_prev", "gamma_low", "gamma_up", "beta1", "beta2",
    *_OPTIONAL_FIELDS,
)


@dataclass(frozen=True, eq=False)
class AllocationSolution:
    """Target contact forces from an allocator.

    forces_local: (m, 3) [N] (f_n, f_d, f_c) per contact.
    forces_world: (m, 3) [N] the same forces in the world frame.
    status: solver status name ("Solved", ...).
    iterations: solver iterations (-1 where the backend does not report them).
    build_time_s: [s] assembling/updating the solver data; solve_time_s: [s] the solve.
    problem: the `AllocationProblem` solved (the derived values below are computed from it
        at their first read: the controller's tick reads only the forces).

    Derived, computed once when read: balance_residual (3,) [N] sum_i B_i f_i - G~,
    balance_residual_norm its norm [N], objective the problem's objective at the solution
    [N^2].
    """

    forces_local: np.ndarray
    forces_world: np.ndarray
    status: str
    iterations: int
    build_time_s: float
    solve_time_s: float
    problem: AllocationProblem = field(repr=False)

    @property
    def normal_forces(self) -> np.ndarray:
        """(m,) [N] target normal forces f_n."""
        return self.forces_local[:, 0]

    @property
    def total_time_s(self) -> float:
        """[s] build plus solve."""
        return self.build_time_s + self.solve_time_s

    @once
    def balance_residual(self) -> np.ndarray:
        """(3,) [N] sum_i B_i f_i - G~ (`AllocationProblem.balance_residual`'s reduction)."""
        return np.add.reduce(self.forces_world, axis=0) - self.problem.gravity_support

    @once
    def balance_residual_norm(self) -> float:
        """[N] |balance_residual| (np.linalg.norm's sqrt(r . r))."""
        r = self.balance_residual
        return math.sqrt(r @ r)

    @once
    def objective(self) -> float:
        """[N^2] the problem's objective at the solution (`AllocationProblem.objective`)."""
        problem, r = self.problem, self.balance_residual
        flat = self.forces_local.ravel()
        diff = flat - problem.f_prev.ravel()
        objective = r @ r + problem.beta1 * (diff @ diff)
        objective += problem.beta2 * (flat @ flat)
        if problem.torque_weight > 0.0:
            t = problem.torque_residual(self.forces_local)
            objective += problem.torque_weight * (t @ t)
        return float(objective)

    @classmethod
    def from_forces(
        cls,
        problem: AllocationProblem,
        forces_local: np.ndarray,
        status: str,
        iterations: int,
        build_time_s: float,
        solve_time_s: float,
    ) -> AllocationSolution:
        """The solution with local forces `forces_local` (copied) and their world forces."""
        f = np.array(forces_local, dtype=float).reshape(problem.n_contacts, 3)
        world = np.einsum("kij,kj->ki", problem.bases, f)  # problem.world_forces(f)
        return cls(f, world, status, int(iterations), float(build_time_s),
                   float(solve_time_s), problem)


class AllocationError(RuntimeError):
    """An allocator could not produce finite, solved targets; carries the problem.

    problem: the `AllocationProblem` that failed (replay it with `AllocationProblem.load`).
    status: solver status name, or a short reason ("non-finite output", "build failed").
    """

    def __init__(self, message: str, problem: AllocationProblem, status: str = "") -> None:
        super().__init__(message)
        self.problem = problem
        self.status = status

    def save(self, path) -> Path:
        """Write the failing problem to `path` (``.json`` or ``.npz``); returns the path."""
        return self.problem.save(path)


def tighten_lower_bounds(
    measured_tangential,
    mu: float,
    gamma_up: float,
    gamma_low_base=0.0,
    margin: float = 0.01,
) -> np.ndarray:
    """Paper's adaptive lower bound gamma_low_i = |f_t,i measured| / mu~ [N], kept feasible.

    measured_tangential: (m,) [N] measured tangential magnitudes |(f_d, f_c)| (sign ignored).
    mu: estimated friction coefficient mu~ (> 0).
    gamma_up: [N] upper normal bound; the result is clipped to gamma_up - margin so that the
        interval [gamma_low, gamma_up] stays non-empty.
    gamma_low_base: [N] scalar or (m,) floor (the paper's static gamma_low, 0 N).
    margin: [N] gap kept below gamma_up (> 0, < gamma_up).

    A non-finite measurement gives the base value for that contact (no tightening), so the
    result is always finite and in [0, gamma_up - margin].
    """
    mu = _finite_scalar(mu, "mu")
    if mu <= 0.0:
        raise ValueError(f"mu must be > 0, got {mu}")
    gamma_up = _finite_scalar(gamma_up, "gamma_up")
    margin = _finite_scalar(margin, "margin")
    if not 0.0 < margin < gamma_up:
        raise ValueError(f"need 0 < margin < gamma_up, got margin={margin}, gamma_up={gamma_up}")
    ft = np.abs(np.atleast_1d(np.asarray(measured_tangential, dtype=float)))
    base = np.asarray(gamma_low_base, dtype=float)
    if base.shape != ft.shape:
        base = np.broadcast_to(base, ft.shape)
    if not _all_finite(base):
        raise ValueError(f"gamma_low_base must be finite, got {gamma_low_base!r}")
    tight = np.where(np.isfinite(ft), ft / mu, 0.0)
    return clip(np.maximum(tight, base), 0.0, gamma_up - margin)  # np.clip, exactly
