"""The force floor: the least summed contact force with which a set of contacts holds a weight.

For contacts at points p_i [m] with inward unit normals n_i and a Coulomb cone of coefficient
mu, one second-order cone program (Clarabel) finds

    min sum_i ||f_i||   s.t.  sum f_i = W e_z,  [sum (p_i - c) x f_i = 0],
                              ||f_t,i|| <= mu f_n,i,  [f_n,i <= cap_i]

(the moment about the centre of mass c and the normal-force caps only when given). Divided by
W it is the floor of F_max/G, the summed reading, for those contacts: no controller holds the
object with less (a horizontal pinch: sqrt(1 + 1/mu^2)). It reads the simulation's truth
(mu, c): an analysis figure for the metrics, never a controller input. Forces [N].
"""

from __future__ import annotations

import clarabel
import numpy as np
import scipy.sparse as sp

from tacdexgrasp.planning.force_score import contact_bases
from tacdexgrasp.planning.grip_capacity import CapacityError, _skew


def force_floor(
    points: np.ndarray,
    normals: np.ndarray,
    mu: float,
    weight: float,
    com: np.ndarray | None = None,
    caps: np.ndarray | None = None,
) -> float:
    """The least sum_i |f_i| [N] that holds `weight` [N] (module doc); NaN when the contacts
    cannot hold it at all (within `caps` [N], if given). CapacityError for inputs that do not
    describe contacts."""
    points = np.asarray(points, float)
    normals = np.asarray(normals, float)
    m = len(points)
    if points.shape != (m, 3) or normals.shape != (m, 3) or m == 0:
        raise CapacityError(
            f"need m >= 1 points (m, 3) and normals (m, 3); got {points.shape}, {normals.shape}"
        )
    if not (np.isfinite(points).all() and np.isfinite(normals).all()):
        raise CapacityError("points and normals must be finite")
    if not (np.isfinite(mu) and mu >= 0 and np.isfinite(weight) and weight > 0):
        raise CapacityError(f"need mu >= 0 and weight > 0 [N], got mu {mu!r}, weight {weight!r}")
    bases = contact_bases(normals)  # (m, 3, 3) world-from-local [n d c]
    n = 4 * m  # local forces (3m), then one norm bound t_i per contact
    eq = [np.hstack([np.hstack(list(bases)), np.zeros((3, m))])]
    b_eq = [np.array([0.0, 0.0, weight])]
    if com is not None:
        arms = points - np.asarray(com, float)
        moment = np.hstack([_skew(r) @ bases[i] for i, r in enumerate(arms)])
        eq.append(np.hstack([moment, np.zeros((3, m))]))
        b_eq.append(np.zeros(3))
    normal_cols = 3 * np.arange(m)
    rows, b_rows, cones = list(eq), list(b_eq), [clarabel.ZeroConeT(3 * len(eq))]
    if caps is not None:
        caps = np.asarray(caps, float)
        if caps.shape != (m,) or not np.isfinite(caps).all() or (caps < 0).any():
            raise CapacityError(f"caps must be (m,) finite and >= 0, got {caps!r}")
        A_cap = np.zeros((m, n))
        A_cap[np.arange(m), normal_cols] = 1.0  # f_n <= cap
        rows.append(A_cap)
        b_rows.append(caps)
        cones.append(clarabel.NonnegativeConeT(m))
    for i in range(m):
        friction = np.zeros((3, n))  # (mu f_n, f_d, f_c) in the cone
        friction[:, 3 * i : 3 * i + 3] = -np.diag([mu, 1.0, 1.0])
        norm = np.zeros((4, n))  # (t_i, f_i) in the cone: t_i >= |f_i|
        norm[0, 3 * m + i] = -1.0
        norm[1:, 3 * i : 3 * i + 3] = -np.eye(3)
        rows += [friction, norm]
        b_rows += [np.zeros(3), np.zeros(4)]
        cones += [clarabel.SecondOrderConeT(3), clarabel.SecondOrderConeT(4)]
    A = sp.csc_matrix(np.vstack(rows))
    b = np.concatenate(b_rows)
    P = sp.csc_matrix((n, n))
    q = np.r_[np.zeros(3 * m), np.ones(m)]
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    solution = clarabel.DefaultSolver(P, q, A, b, cones, settings).solve()
    if str(solution.status) not in ("Solved", "AlmostSolved"):
        return float("nan")
    return float(solution.obj_val)


def plan_force_floor(plan, kin, torque: float, mu: float, weight: float, com=None) -> float:
    """A plan's force floor over `weight` [N]: its planned contacts (`grip_capacity.planned_caps`,
    caps at `torque` [N*m]) at friction mu, the moment about `com` (3,) [m] too if given; NaN
    when they cannot hold the weight within their caps."""
    from tacdexgrasp.planning.grip_capacity import planned_caps

    points, normals, caps = planned_caps(plan, kin, torque)
    return force_floor(points, normals, mu, weight, com, caps) / weight
