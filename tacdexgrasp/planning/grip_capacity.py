"""Grip capacity: the heaviest object a set of contacts can hold within the hand's force limits.

For contacts at points p_i [m] with inward unit normals n_i, a Coulomb cone of coefficient mu
and a normal-force cap c_i [N] per contact (what its finger pushes at the servos' torque limit,
`control.force_caps.normal_force_caps`), one second-order cone program (Clarabel) finds the
largest weight W [N] for which contact forces f_i exist with

- sum f_i = W u, u the direction of the load the contacts must carry (default e_z, world z
  up: the weight; a push d on the object adds its reaction, u along e_z - d);
- optionally sum (p_i - c) x f_i = 0 (the weight acts at the centre of mass c, so the contact
  forces have no moment about it);
- ||f_t,i|| <= mu f_n,i and 0 <= f_n,i <= c_i.

No controller can lift an object heavier than W with these contacts; one that plans for a
margin (the improved method supports 1.2 G~ inside 0.9 of its mu~) needs W above the weight
by that much. Forces [N], lengths [m].
"""

from __future__ import annotations

import clarabel
import numpy as np
import scipy.sparse as sp

from tacdexgrasp.planning.force_score import contact_bases

_REGULARISATION = 1e-6
"""Weight of sum |f|^2 [1/N] next to -W: picks one force distribution among the optimal ones."""


class CapacityError(ValueError):
    """The inputs do not describe contacts (wrong shapes, non-finite values, mu or caps < 0)."""


def grip_capacity(
    points: np.ndarray,
    normals: np.ndarray,
    caps: np.ndarray,
    mu: float,
    com: np.ndarray | None = None,
    direction: np.ndarray = (0.0, 0.0, 1.0),
) -> float:
    """Largest load [N] the contacts carry along `direction` (3,) (module doc; normalised;
    default up: the weight); `com` (3,) [m]: balance the moment about it too (None: the
    force alone, as the controllers' allocation does). 0 when none can be carried."""
    points = np.asarray(points, float)
    normals = np.asarray(normals, float)
    caps = np.asarray(caps, float)
    m = len(points)
    if points.shape != (m, 3) or normals.shape != (m, 3) or caps.shape != (m,) or m == 0:
        raise CapacityError(
            f"need m >= 1 points (m, 3), normals (m, 3) and caps (m,); got {points.shape}, "
            f"{normals.shape}, {caps.shape}"
        )
    finite = np.isfinite(points).all() and np.isfinite(normals).all() and np.isfinite(caps).all()
    if not finite or not np.isfinite(mu) or mu < 0 or (caps < 0).any():
        raise CapacityError("points, normals and caps must be finite, mu and caps >= 0")
    u = np.asarray(direction, float)
    if u.shape != (3,) or not np.isfinite(u).all() or np.linalg.norm(u) < 1e-9:
        raise CapacityError(f"direction must be a non-zero 3-vector, got {direction!r}")
    u = u / np.linalg.norm(u)
    bases = contact_bases(normals)  # (m, 3, 3) world-from-local [n d c]
    n = 3 * m + 1
    grasp = np.hstack(list(bases))  # (3, 3m): world force of the local forces
    eq = [np.hstack([grasp, -u[:, None]])]
    if com is not None:
        arms = points - np.asarray(com, float)
        moment = np.hstack([_skew(r) @ bases[i] for i, r in enumerate(arms)])
        eq.append(np.hstack([moment, np.zeros((3, 1))]))
    A_eq = np.vstack(eq)
    normal_cols = 3 * np.arange(m)
    A_lin = np.zeros((2 * m + 1, n))
    A_lin[np.arange(m), normal_cols] = -1.0  # f_n >= 0
    A_lin[m + np.arange(m), normal_cols] = 1.0  # f_n <= cap
    A_lin[2 * m, n - 1] = -1.0  # W >= 0
    b_lin = np.concatenate([np.zeros(m), caps, [0.0]])
    A_soc = np.zeros((3 * m, n))
    A_soc[:, : 3 * m] = -np.eye(3 * m)
    A_soc[normal_cols, normal_cols] = -mu
    A = sp.csc_matrix(np.vstack([A_eq, A_lin, A_soc]))
    b = np.concatenate([np.zeros(len(A_eq)), b_lin, np.zeros(3 * m)])
    P = sp.diags(np.r_[np.full(3 * m, 2 * _REGULARISATION), 0.0], format="csc")
    q = np.zeros(n)
    q[-1] = -1.0
    cones = [
        clarabel.ZeroConeT(len(A_eq)),
        clarabel.NonnegativeConeT(2 * m + 1),
        *[clarabel.SecondOrderConeT(3)] * m,
    ]
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    solution = clarabel.DefaultSolver(P, q, A, b, cones, settings).solve()
    if str(solution.status) not in ("Solved", "AlmostSolved"):
        return 0.0
    return max(float(solution.x[-1]), 0.0)


def planned_caps(plan, kin, torque: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(points (m, 3) [m], inward normals (m, 3), normal-force caps (m,) [N]) of a GraspPlan's
    planned contacts, each cap what its finger pushes along the normal at the grasp posture
    with `torque` [N*m] at its joints (`control.force_caps`); `kin` is updated in place."""
    from tacdexgrasp.control.force_caps import normal_force_caps

    kin.update(plan.q_grasp)
    R, t = plan.wrist.rotation, plan.wrist.position
    points = np.array([c.point for c in plan.contacts], float)
    normals = np.array([c.normal for c in plan.contacts], float)
    fingers = [c.finger for c in plan.contacts]
    jac = np.array(
        [R @ kin.point_jacobian(f, R.T @ (p - t)) for f, p in zip(fingers, points, strict=True)]
    )
    return points, normals, normal_force_caps(jac, normals, fingers, torque, np.inf)


def plan_capacity(plan, kin, torque: float, mu: float, weight: float, com=None) -> float:
    """A plan's grip capacity over `weight` [N] (the contacts' `grip_capacity` with their
    caps at `torque` [N*m] and friction mu; the moment about `com` (3,) [m] too if given)."""
    points, normals, caps = planned_caps(plan, kin, torque)
    return grip_capacity(points, normals, caps, mu, com) / weight


def _skew(v: np.ndarray) -> np.ndarray:
    """(3, 3) cross-product matrix: _skew(v) @ w = v x w."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
