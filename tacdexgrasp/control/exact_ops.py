"""Cheap forms of a few numpy calls for the controller tick's small arrays, each giving the
very same bits as the call it replaces (the same operations, without its Python overhead).

- `norm(v)`: np.linalg.norm of a real 1-D vector (it computes sqrt(v . v)).
- `row_norms(x)`: np.linalg.norm(x, axis=1, keepdims=True) of a real 2-D array (it computes
  sqrt(add.reduce(x * x, axis=1))).
- `clip(x, lo, hi)`: np.clip (its definition, min(max(x, lo), hi), NaN kept; checked over
  signed zeros, infinities and NaN in tests/test_exact_ops.py).
- `all_finite(a)`: np.isfinite(a).all().
- `pinv(a, rcond)`: np.linalg.pinv(a, rcond=rcond) of a real 2-D array (its SVD, cutoff
  and products, without its argument handling).
"""

from __future__ import annotations

import math

import numpy as np

_ISFINITE, _AND = np.isfinite, np.logical_and.reduce
_MAX, _MIN, _SQRT, _ADD = np.maximum, np.minimum, np.sqrt, np.add.reduce


def norm(v: np.ndarray) -> float:
    """np.linalg.norm of a real 1-D float array, as a float."""
    return math.sqrt(v.dot(v))


def row_norms(x: np.ndarray) -> np.ndarray:
    """(m, 1) np.linalg.norm(x, axis=1, keepdims=True) of a real (m, k) float array."""
    return _SQRT(_ADD(x * x, axis=1, keepdims=True))


def clip(x, lo, hi) -> np.ndarray:
    """np.clip(x, lo, hi) for float arrays or scalars (broadcast as np.clip does)."""
    return _MIN(_MAX(x, lo), hi)


def pinv(a: np.ndarray, rcond: float) -> np.ndarray:
    """np.linalg.pinv(a, rcond=rcond) of a real, non-empty 2-D float array: its SVD, then
    1 / s_k for the singular values above rcond * max(s) (0 for the others; the few values
    in Python floats, the same IEEE divisions), then V diag(1/s) U^T as pinv computes it."""
    u, s, vt = np.linalg.svd(a, full_matrices=False)  # pinv's own steps (a real: a.conj() = a)
    values = s.tolist()
    cutoff = rcond * max(values)
    inverse = np.array([1.0 / v if v > cutoff else 0.0 for v in values])
    return np.matmul(vt.T, np.multiply(inverse[:, None], u.T))


def all_finite(a: np.ndarray) -> bool:
    """np.isfinite(a).all() of a float array."""
    return bool(_AND(_ISFINITE(a), axis=None))
