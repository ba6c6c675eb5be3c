"""Grasp inverse kinematics: wrist pose and finger joints that put each used pad on the
object's side curve, then the pregrasp that backs the pads off.

The grasp solve (scipy least_squares, analytic Jacobians from HandKinematics) moves the
wrist position [m], its yaw and a small tilt [rad] (a rotation vector on top of the
layout's palm orientation R0) and the used fingers' joints [rad], so that each pad centre
lies on the side curve of its section, at its contact height, with its sensor z along the
inward normal. A contact below the widest section has its normal tilted up from the
horizontal (`IKProblem.tilts`). The pregrasp solve keeps the wrist fixed and moves only the
joints (damped Gauss-Newton, each finger on its own), so that each pad sits at its
backed-off target.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.optimize import least_squares

from tacdexgrasp.hand.kinematics import HandKinematics
from tacdexgrasp.hand.leap_hand import FINGER_JOINTS, N_JOINTS
from tacdexgrasp.planning.object_estimate import ObjectEstimate
from tacdexgrasp.planning.side_profile import SideCurve

NOMINAL_FINGER = np.array([0.0, 0.9, 0.5, 0.3])
"""Start posture of a grasping finger (abd, flex, pip, dip) [rad]."""

NOMINAL_THUMB = np.array([1.4, 0.3, 0.2, 0.2])
"""Start posture of the thumb (base, mcp, pip, dip) [rad]."""

GRASP_EVALUATIONS = 80
"""Most residual evaluations of the grasp solve."""

PREGRASP_EVALUATIONS = 12
"""Most residual evaluations of each finger's pregrasp solve (mm accuracy is enough: the
pregrasp only has to clear the object)."""

PREGRASP_REGULARISATION = 0.002
"""Weight of the pregrasp joints' distance from the grasp's [m/rad]."""


def _skew(v: np.ndarray) -> np.ndarray:
    """(3, 3) cross-product matrix of v: _skew(v) @ w = v x w."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


class PadKinematics:
    """Pad origins, z axes and their joint Jacobians (palm frame) at a configuration."""

    def __init__(self, kin: HandKinematics, pads: tuple[str, ...]):
        self.kin, self.pads = kin, pads
        self._q: np.ndarray | None = None
        self._out: dict[str, tuple[np.ndarray, ...]] = {}

    def at(self, q: np.ndarray) -> dict[str, tuple[np.ndarray, ...]]:
        """{pad: (origin p (3,) [m], z (3,), dp/dq (3, 16) [m/rad], dz/dq (3, 16) [1/rad])}
        at q [rad]; the last configuration's values are reused when q is unchanged."""
        if self._q is None or not np.array_equal(q, self._q):
            self.kin.update(q)
            self._out = {}
            for f in self.pads:
                pose = self.kin.pad_pose(f)
                p, z = pose.position, pose.rotation[:, 2]
                Jp = self.kin.point_jacobian(f, p)
                Jz = self.kin.point_jacobian(f, p + z) - Jp
                self._out[f] = (p, z, Jp, Jz)
            self._q = q.copy()
        return self._out


@dataclass(frozen=True)
class IKProblem:
    """One grasp IK problem.

    curves: each pad's side curve; height: contact height in the world [m]; pads: used pads,
    thumb first; side: +1 (fingers) or -1 (thumb), the side of the object along e_u each pad
    touches; s_target: each pad's long-axis coordinate [m]; R0: palm rotation before the
    solved yaw and tilt; q_base: (16,) joints [rad] of the unused fingers; joints: indices
    of the solved joints; w_*: weights of the long-axis, normal, posture and tilt rows;
    heights: per-pad contact heights in the world [m] (None: `height` for all); tilts:
    per-pad angle of the inward normal above the horizontal [rad] (None: 0).
    """

    estimate: ObjectEstimate
    curves: dict[str, SideCurve]
    height: float
    pads: tuple[str, ...]
    side: dict[str, float]
    s_target: dict[str, float]
    R0: np.ndarray
    q_base: np.ndarray
    joints: np.ndarray
    w_s: float = 1.0
    w_n: float = 0.025
    w_q: float = 0.002
    w_tilt: float = 0.01
    heights: dict[str, float] | None = None
    tilts: dict[str, float] | None = None

    def pad_height(self, finger: str) -> float:
        """Contact height of `finger` in the world [m]."""
        return self.height if self.heights is None else self.heights[finger]

    def pad_tilt(self, finger: str) -> float:
        """Angle of `finger`'s inward normal above the horizontal [rad]."""
        return 0.0 if self.tilts is None else self.tilts[finger]


def surface_point(problem: IKProblem, finger: str, s: float) -> tuple[np.ndarray, np.ndarray]:
    """(point (3,) [m], inward normal (3,)), world, on `finger`'s side curve at s [m]."""
    est = problem.estimate
    sigma = problem.side[finger]
    hw, slope, _ = problem.curves[finger](s)
    point = est.to_world(np.array([s, sigma * hw, problem.pad_height(finger)]))
    e_s, e_u, e_z = est.axes.T
    tilt = problem.pad_tilt(finger)
    n = np.cos(tilt) * (slope * e_s - sigma * e_u) / np.hypot(1.0, slope) + np.sin(tilt) * e_z
    return point, n


def _grasp_residual(x: np.ndarray, problem: IKProblem, pk: PadKinematics, want_jac: bool):
    """Residual rows of the grasp solve at x = (t [m], rotation vector [rad], joints [rad]),
    or their Jacobian when `want_jac`."""
    est = problem.estimate
    t, w = x[:3], x[3:6]
    q = problem.q_base.copy()
    q[problem.joints] = x[6:]
    R = problem.R0 @ pin.exp3(w)
    Jr = pin.Jexp3(w)
    e_s, e_u, e_z = est.axes.T
    nj = len(problem.joints)
    rows, jac = [], []
    for f, (p, z, Jp, Jz) in pk.at(q).items():
        pw, zw = t + R @ p, R @ z
        s, u, zz = est.to_local(pw)
        sigma = problem.side[f]
        hw, slope, curvature = problem.curves[f](s)
        norm = np.hypot(1.0, slope)
        cos_t, sin_t = np.cos(problem.pad_tilt(f)), np.sin(problem.pad_tilt(f))
        n_h = (slope * e_s - sigma * e_u) / norm
        n = cos_t * n_h + sin_t * e_z
        z_f, s_f = problem.pad_height(f), problem.s_target[f]
        rows += [sigma * u - hw, zz - z_f, problem.w_s * (s - s_f)]
        rows += list(problem.w_n * (zw - n))
        if want_jac:
            dp = np.zeros((3, 6 + nj))
            dp[:, :3] = np.eye(3)
            dp[:, 3:6] = -R @ _skew(p) @ Jr
            dp[:, 6:] = R @ Jp[:, problem.joints]
            dz = np.zeros((3, 6 + nj))
            dz[:, 3:6] = -R @ _skew(z) @ Jr
            dz[:, 6:] = R @ Jz[:, problem.joints]
            dn_ds = cos_t * (e_s / norm - n_h * slope / norm**2) * curvature
            jac += [(sigma * e_u - slope * e_s) @ dp, e_z @ dp, problem.w_s * e_s @ dp]
            jac += list(problem.w_n * (dz - np.outer(dn_ds, e_s @ dp)))
    q_nom = nominal_posture(problem.pads)[problem.joints]
    rows += list(problem.w_q * (x[6:] - q_nom)) + list(problem.w_tilt * w)
    if not want_jac:
        return np.array(rows)
    reg = np.zeros((nj + 3, 6 + nj))
    reg[:nj, 6:] = problem.w_q * np.eye(nj)
    reg[nj:, 3:6] = problem.w_tilt * np.eye(3)
    return np.vstack([np.array(jac), reg])


def nominal_posture(pads: tuple[str, ...]) -> np.ndarray:
    """(16,) start joints [rad]: the nominal posture for `pads`, zero elsewhere."""
    q = np.zeros(N_JOINTS)
    for f in pads:
        q[list(FINGER_JOINTS[f])] = NOMINAL_THUMB if f == "thumb" else NOMINAL_FINGER
    return q


@dataclass(frozen=True)
class GraspSolution:
    """The grasp solve's result: palm position t (3,) [m] and rotation R (3, 3) in the world,
    joints q (16,) [rad], and the final least-squares cost."""

    t: np.ndarray
    R: np.ndarray
    q: np.ndarray
    cost: float


ABDUCTION_SEEDS = np.linspace(-0.6, 0.6, 9)
"""Abduction angles [rad] tried for each finger's start posture."""


def _seed_abduction(problem: IKProblem, kin: HandKinematics, q0, t0, targets) -> np.ndarray:
    """q0 with each non-thumb pad's abduction set to the seed that brings it nearest its
    target (3,) [m] with the palm at t0 [m], R0 (a finger's abduction moves only its pad)."""
    fingers = [f for f in problem.pads if f != "thumb"]
    best = {f: (np.inf, q0[FINGER_JOINTS[f][0]]) for f in fingers}
    for abd in ABDUCTION_SEEDS:
        q = q0.copy()
        for f in fingers:
            q[FINGER_JOINTS[f][0]] = abd
        kin.update(q)
        for f in fingers:
            p = kin.pad_pose(f).position
            d = float(np.linalg.norm(t0 + problem.R0 @ p - targets[f]))
            if d < best[f][0]:
                best[f] = (d, abd)
    out = q0.copy()
    for f, (_d, abd) in best.items():
        out[FINGER_JOINTS[f][0]] = abd
    return out


def solve_grasp(
    problem: IKProblem, kin: HandKinematics, tilt: float, margin: float
) -> GraspSolution:
    """Least-squares grasp IK from the nominal posture, the palm's roll and pitch within
    `tilt` [rad] and the joints `margin` [rad] inside their limits."""
    pk = PadKinematics(kin, problem.pads)
    q0 = problem.q_base.copy()
    q0[problem.joints] = nominal_posture(problem.pads)[problem.joints]
    targets = []
    pads_palm = []
    for f, (p, _z, _Jp, _Jz) in pk.at(q0).items():
        targets.append(surface_point(problem, f, problem.s_target[f])[0])
        pads_palm.append(problem.R0 @ p)
    t0 = np.mean(targets, axis=0) - np.mean(pads_palm, axis=0)
    q0 = _seed_abduction(problem, kin, q0, t0, dict(zip(problem.pads, targets, strict=True)))
    x0 = np.concatenate([t0, np.zeros(3), q0[problem.joints]])
    lo_q = kin.lower[problem.joints] + margin
    hi_q = kin.upper[problem.joints] - margin
    lower = np.concatenate([np.full(3, -np.inf), [-tilt, -tilt, -0.7], lo_q])
    upper = np.concatenate([np.full(3, np.inf), [tilt, tilt, 0.7], hi_q])
    x0 = np.clip(x0, lower + 1e-9, upper - 1e-9)
    result = least_squares(
        lambda x: _grasp_residual(x, problem, pk, False),
        x0,
        jac=lambda x: _grasp_residual(x, problem, pk, True),
        bounds=(lower, upper),
        method="trf",
        xtol=1e-8,
        ftol=1e-8,
        gtol=1e-8,
        max_nfev=GRASP_EVALUATIONS,
    )
    x = result.x
    q = problem.q_base.copy()
    q[problem.joints] = x[6:]
    return GraspSolution(x[:3], problem.R0 @ pin.exp3(x[3:6]), q, float(result.cost))


def solve_pregrasp(
    problem: IKProblem,
    kin: HandKinematics,
    grasp: GraspSolution,
    targets: dict[str, np.ndarray],
    normals: dict[str, np.ndarray],
    margin: float,
) -> np.ndarray:
    """Joints (16,) [rad], the wrist fixed at the grasp's, that put each pad at its target
    (3,) [m] with its z along the normal (3,), world; the joints `margin` [rad] inside
    their limits. One bounded least-squares solve per finger from the grasp (a finger's
    joints move only its pad)."""
    w_n, t, R = problem.w_n, grasp.t, grasp.R
    q = grasp.q.copy()
    solved = set(problem.joints.tolist())
    for f in problem.pads:
        joints = np.array([j for j in FINGER_JOINTS[f] if j in solved])
        pk = PadKinematics(kin, (f,))

        def fun(xq, want_jac, f=f, joints=joints, pk=pk):
            qq = q.copy()
            qq[joints] = xq
            p, z, Jp, Jz = pk.at(qq)[f]
            if want_jac:
                reg = PREGRASP_REGULARISATION * np.eye(len(joints))
                return np.vstack([R @ Jp[:, joints], w_n * R @ Jz[:, joints], reg])
            rows = [t + R @ p - targets[f], w_n * (R @ z - normals[f])]
            rows.append(PREGRASP_REGULARISATION * (xq - grasp.q[joints]))
            return np.concatenate(rows)

        lo, hi = kin.lower[joints] + margin, kin.upper[joints] - margin
        result = least_squares(
            lambda x, fun=fun: fun(x, False),
            np.clip(grasp.q[joints], lo + 1e-9, hi - 1e-9),
            jac=lambda x, fun=fun: fun(x, True),
            bounds=(lo, hi),
            method="trf",
            xtol=1e-6,
            ftol=1e-6,
            gtol=1e-6,
            max_nfev=PREGRASP_EVALUATIONS,
        )
        q[joints] = result.x
    return q
