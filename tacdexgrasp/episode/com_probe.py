"""Centre-of-mass probe: where along its long axis an object's mass lies, from the first
millimetres of the lift (the improved method's stage between grasp and lift).

What a real rig has, and nothing else: the measured contacts (centres of pressure and forces,
world, from the pads and the hand's kinematics), the wrist pose, and the cloud's estimate of the
object (its long axis s, and the ends it rests on). Three readings per tick:

- `contact_tilt`: how the object turns about the pinch axis, seen in the contacts' motion in the
  hand frame (the slope of their vertical displacement along s since the probe began) [rad];
- `grip_lever`: the measured moment of the contact forces about their centroid over their
  vertical force, lambda = -(M . u) / F_z [m] with u = z x s (for an object the grip holds
  clear of the table, lambda is the centre of mass's offset from the grip along s);
- the vertical force F_z [N].

When the grip is off the centre of mass, the pads cannot hold the moment: the object pivots
about them and its heavy end stays on the table at s_T, the end's lowest point. Moments about
that point give one equation per probe in the weight W and the centre of mass s_c (all along
s, object coordinates [m]): W (s_c - s_T) = F_z (Lambda - s_T), Lambda = grip + lambda. A
probe that lifts the object clear gives W = F_z and s_c = Lambda. `solve_com` takes the least
squares of every probe's equations; with only pivots on one end the weight is not observable
(any grip position gives the same equation), and a prior (`weight_prior`) closes it with
the last of them, the one nearest the mass, where an error in the weight moves the estimate
least.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

Z = np.array([0.0, 0.0, 1.0])

TOP_PERCENTILE = 99.0
"""The cloud's top height is this percentile of its points' heights (the camera's noise puts
a few points above it)."""


@dataclass(frozen=True)
class ComProbeParams:
    """Thresholds of the probe (lengths [m], angles [rad], forces [N], times [s]).

    tilt: contact tilt beyond which the object pivots, when the grip's lever also points at
    least `tilt_lever` towards the end that went down (a pivot leaves its heavy end on the
    table, so the pads hold a moment towards it; a tilt without that moment is the object
    turning in the pads after a change of squeeze, and its mass may well be centred);
    lever: |lambda| beyond which it pivots (the pads' slip lets the fingers stay level while
    the object turns, but the moment they still hold shows); either fires the regrasp once
    the wrist has risen `min_rise` and the vertical grip force has stopped rising (within
    `plateau` of its mean over the last `plateau_time` [s]: the load the table leaves to the
    grip); min_force: least vertical grip force for a reading; min_length: least long
    extent / narrow extent for the probe to run (round and square objects are not probed);
    max_regrasps: most regrasps per episode (two: a second one moves the grasp onto the
    second probe's estimate, nearer the mass; both fit in `time_budget`, docs/com_probe.md);
    time_budget [s]: the most the probe and its regrasps may add to an episode (the issue's
    5 s; `ComStage.time_added`): a regrasp is begun only when the rig time since the first
    probed lift began plus the regrasp's longest expected duration (descent, OPEN_TIME, the
    planned move, the closing's whole step budget) stays within it; alpha: the first guess's
    share of the way from the grip's lever to the resting end (`weight_prior`); end_tolerance:
    how far below the top's highest point the top of an end may be and still rest on the
    table; deadband: a regrasp shift smaller than this is not made.
    """

    tilt: float = float(np.radians(0.5))
    tilt_lever: float = 0.004
    """[m] above the lever's error on objects lifted clear (at most 3.5 mm against the true
    centre of mass over 25 probed lifts of six objects, 5 seeds)."""
    lever: float = 0.01
    min_rise: float = 0.002
    plateau: float = 0.08
    plateau_time: float = 0.3
    min_force: float = 0.2
    min_length: float = 2.0
    max_regrasps: int = 2
    time_budget: float = 5.0
    alpha: float = 0.4
    end_tolerance: float = 0.0015
    deadband: float = 0.006

    def __post_init__(self) -> None:
        for name in ("tilt", "tilt_lever", "lever", "min_rise", "min_force", "min_length",
                     "end_tolerance", "plateau", "plateau_time", "time_budget"):
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ValueError(f"ComProbeParams.{name} must be > 0, got {getattr(self, name)}")
        if not 0 < self.alpha < 1:
            raise ValueError(f"ComProbeParams.alpha must be in (0, 1), got {self.alpha}")
        if self.max_regrasps < 0:
            raise ValueError(f"ComProbeParams.max_regrasps must be >= 0, got {self.max_regrasps}")


def pinch_axis(s_axis: np.ndarray) -> np.ndarray:
    """u = z x s, the horizontal axis across the long axis s (3,) (world, unit)."""
    s = np.asarray(s_axis, float)
    u = np.cross(Z, s)
    n = float(np.linalg.norm(u))
    if not n > 1e-9:
        raise ValueError(f"the long axis must not be vertical, got {s.tolist()}")
    return u / n


def grip_lever(points: np.ndarray, forces: np.ndarray, s_axis: np.ndarray) -> tuple[float, float]:
    """(lambda [m], F_z [N]) of the contacts: points (m, 3) [m] and forces (m, 3) [N] that
    the fingers apply to the object (world). lambda = -(M . u) / F_z, M the forces' moment
    about the points' centroid, u = z x s; NaN when F_z <= 0."""
    p = np.asarray(points, float).reshape(-1, 3)
    f = np.asarray(forces, float).reshape(-1, 3)
    if len(p) == 0 or len(p) != len(f):
        raise ValueError(
            f"grip_lever needs as many points as forces (>= 1), got {len(p)}, {len(f)}"
        )
    fz = float(f[:, 2].sum())
    if not fz > 0:
        return float("nan"), fz
    m = np.cross(p - p.mean(axis=0), f).sum(axis=0)
    return float(-(m @ pinch_axis(s_axis)) / fz), fz


def contact_tilt(ref: np.ndarray, now: np.ndarray, s_hand: np.ndarray, z_hand: np.ndarray) -> float:
    """The object's turn about the pinch axis [rad], + when its +s end rises: the slope of
    the contacts' displacement along z_hand against their position along s_hand. ref, now:
    (m, 3) the same contacts' points in the hand frame [m] at the probe's start and now;
    s_hand, z_hand: the long axis and world up in the hand frame. NaN when the contacts do
    not spread 1 cm along s."""
    ref, now = np.asarray(ref, float).reshape(-1, 3), np.asarray(now, float).reshape(-1, 3)
    s = ref @ s_hand
    dz = (now - ref) @ z_hand
    spread = s - s.mean()
    if len(s) < 2 or float(np.ptp(s)) < 0.01:
        return float("nan")
    slope = float(spread @ (dz - dz.mean()) / (spread @ spread))
    return float(np.arcsin(np.clip(slope, -1.0, 1.0)))  # a turn by t moves z by s sin t


def resting_ends(local: np.ndarray, tolerance: float = 0.0015) -> tuple[float, float]:
    """(s_lo, s_hi) [m]: where along s the object's two ends touch the table when it tips
    onto them, from the cloud in object coordinates (k, 3) (`ObjectEstimate.to_local`; the
    bottom mirrors the top). Each end is taken as round, of the radius r that fits both how
    far the top stays within `tolerance` of its height (the TOP_PERCENTILE of the cloud's
    heights, not its noisiest point) (s_flat) and how far the cloud
    reaches (s_max): r - sqrt(2 r tolerance) = s_max - s_flat; the end rests below the
    rounding's centre, s_max - r (a flat end: r = 2 tolerance, about at its edge; a lying
    capsule's: its sphere's centre)."""
    local = np.asarray(local, float).reshape(-1, 3)
    if len(local) < 3:
        raise ValueError(f"resting_ends needs a cloud of >= 3 points, got {len(local)}")
    s, z = local[:, 0], local[:, 2]
    top = s[z >= np.percentile(z, TOP_PERCENTILE) - tolerance]
    root = np.sqrt(2.0 * tolerance)

    def end(reach: float, flat: float) -> float:
        gap = max(reach - flat, 0.0)
        radius = ((root + np.sqrt(root**2 + 4.0 * gap)) / 2.0) ** 2
        return reach - radius

    hi = end(float(s.max()), float(top.max()))
    lo = -end(-float(s.min()), -float(top.min()))
    return float(lo), float(hi)


@dataclass(frozen=True)
class ProbeReading:
    """One probe's outcome: grip [m] (the contacts' centroid along s, object coordinates),
    lever (lambda) [m], force F_z [N], tilt [rad] (+: the +s end rose), pivot: the object
    turned (its end at s_table [m] stayed on the table; NaN when it was lifted clear)."""

    grip: float
    lever: float
    force: float
    tilt: float
    pivot: bool
    s_table: float = float("nan")


def weight_prior(readings: list[ProbeReading], alpha: float) -> float:
    """[N] the weight taken when the probes cannot tell it: the first probe's grip force
    over (1 - alpha), which puts the centre of mass `alpha` of the way from that grip's lever
    to the resting end (measured with the true weights: 0.24-0.56 of the way on the shampoo,
    the offset bar and the long handle), and never less than any grip force seen."""
    return float(max(readings[0].force / (1.0 - alpha), max(r.force for r in readings)))


def solve_com(readings: list[ProbeReading], alpha: float = 0.4) -> tuple[float, float, bool]:
    """(s_c [m], W [N], observed) from the probes' equations (module doc) by least squares;
    observed is False when the weight came from `weight_prior`. The last probe that lifted
    the object clear, where there is one, is taken alone: it measures what the pivots
    infer through the lever rule."""
    if not readings:
        raise ValueError("solve_com needs at least one probe reading")
    clear = [r for r in readings if not r.pivot]
    readings = clear[-1:] if clear else list(readings)
    rows, rhs = [], []
    for r in readings:
        lam = r.grip + r.lever
        if r.pivot:  # W s_c - W s_T = F (Lambda - s_T): unknowns (P = W s_c, W)
            rows.append([1.0, -r.s_table])
            rhs.append(r.force * (lam - r.s_table))
        else:
            rows += [[0.0, 1.0], [1.0, 0.0]]
            rhs += [r.force, r.force * lam]
    A, b = np.array(rows), np.array(rhs)
    observed = np.linalg.matrix_rank(A, tol=1e-6) >= 2
    if not observed:  # pivots on one end: the last one (nearest the mass) and the prior
        A = np.array([A[-1], [0.0, 1.0]])
        b = np.array([b[-1], weight_prior(readings, alpha)])
    (p, w), *_ = np.linalg.lstsq(A, b, rcond=None)
    if not w > 0:
        raise ValueError(f"the probes give no positive weight ({w:.3f} N)")
    return float(p / w), float(w), bool(observed)
