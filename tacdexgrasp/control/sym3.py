"""Pseudo-inverse of a symmetric positive semi-definite 3 x 3 matrix in closed form, in
Python floats (the force PID's sum of the contacts' projections, once per tick).

`pinv_psd3(a, rcond)` gives np.linalg.pinv(a, rcond=rcond) of such a matrix to within
1e-13 / lambda_1 per entry (measured over 5000 random contact sets: 7e-14; not bit for bit,
other operations in another order), in about a third of the SVD's time. Its eigenvalues,
which are its singular values, come from the trigonometric form of the characteristic
cubic. The two cases the PID meets are done in closed form:

- every eigenvalue above rcond * the largest: the inverse, adjugate / determinant;
- only the largest above it: v v^T / lambda_1, v its unit eigenvector (a cross product of
  two rows of a - lambda_1 I; lambda_1 is then at least 10x the others for rcond = 0.1, so
  v is well conditioned).

Anything else (two eigenvalues kept, or a ratio within `MARGIN` of rcond, where rounding
could decide otherwise than the SVD would) returns None: the caller takes the SVD
(`exact_ops.pinv`).
"""

from __future__ import annotations

import math

import numpy as np

MARGIN = 1e-6
"""Relative distance of an eigenvalue from the cutoff below which the decision is left to
the SVD. The closed form's eigenvalues are good to about 1e-15 of the largest, except near
a double eigenvalue, where the arccosine's slope takes the error to about 1e-8 of it (the
smaller pair of a pinch's projections, both near 0) and the largest stays good."""


def eigenvalues_psd3(a: list[list[float]]) -> tuple[float, float, float]:
    """(l1 >= l2 >= l3) the eigenvalues of a symmetric 3 x 3 matrix (rows as lists), from
    the trigonometric solution of its characteristic cubic (accuracy: `MARGIN`)."""
    (a00, a01, a02), (_, a11, a12), (_, _, a22) = a
    off = a01 * a01 + a02 * a02 + a12 * a12
    q = (a00 + a11 + a22) / 3.0
    b00, b11, b22 = a00 - q, a11 - q, a22 - q
    p = math.sqrt((b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * off) / 6.0)
    if p == 0.0:
        return q, q, q  # a multiple of the identity
    det = (b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02)
           + a02 * (a01 * a12 - b11 * a02))
    r = min(max(det / (2.0 * p * p * p), -1.0), 1.0)
    phi = math.acos(r) / 3.0
    l1 = q + 2.0 * p * math.cos(phi)
    l3 = q + 2.0 * p * math.cos(phi + 2.0 * math.pi / 3.0)
    return l1, 3.0 * q - l1 - l3, l3


def pinv_psd3(a: np.ndarray, rcond: float) -> np.ndarray | None:
    """(3, 3) np.linalg.pinv(a, rcond=rcond) of a symmetric PSD (3, 3) float array, within
    1e-13 / lambda_1 per entry; None where the SVD should decide (module doc)."""
    rows = a.tolist()
    l1, l2, l3 = eigenvalues_psd3(rows)
    if not l1 > 0.0:
        return None
    cutoff = rcond * l1
    near = MARGIN * cutoff
    if abs(l2 - cutoff) <= near or abs(l3 - cutoff) <= near:
        return None  # too close to call in these roundings
    (a00, a01, a02), (_, a11, a12), (_, _, a22) = rows
    if l3 > cutoff:  # full rank: adjugate / determinant
        c00, c01, c02 = a11 * a22 - a12 * a12, a02 * a12 - a01 * a22, a01 * a12 - a02 * a11
        c11, c12, c22 = a00 * a22 - a02 * a02, a01 * a02 - a00 * a12, a00 * a11 - a01 * a01
        det = a00 * c00 + a01 * c01 + a02 * c02
        return np.array([[c00, c01, c02], [c01, c11, c12], [c02, c12, c22]]) / det
    if l2 > cutoff:
        return None  # two kept: left to the SVD
    # one kept: v v^T / l1, v spanning the null space of a - l1 I (its largest row cross)
    r0, r1, r2 = (a00 - l1, a01, a02), (a01, a11 - l1, a12), (a02, a12, a22 - l1)
    best, size = None, 0.0
    for (x0, x1, x2), (y0, y1, y2) in ((r0, r1), (r0, r2), (r1, r2)):
        c = (x1 * y2 - x2 * y1, x2 * y0 - x0 * y2, x0 * y1 - x1 * y0)
        s = c[0] * c[0] + c[1] * c[1] + c[2] * c[2]
        if s > size:
            best, size = c, s
    if best is None:
        return None
    v = np.array(best) / math.sqrt(size)
    return np.multiply.outer(v, v) / l1
