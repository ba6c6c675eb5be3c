"""Side profile of the estimated object: the grasp heights to try and, at one height, the
half width of the section along the long axis and a smooth side curve around each pad.

At the grasp height (the middle of the widest horizontal section) the surface is vertical,
so the contact normals are horizontal. Object coordinates (s, u, z) are those of
`ObjectEstimate.to_local`: s along the long axis, u across it, z up from the table [m].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tacdexgrasp.hand.leap_hand import PAD_SIZE
from tacdexgrasp.planning.options import GraspPlanningError, PlannerOptions

CURVE_WINDOW = 0.016
"""Half length of the stretch of side profile fitted around each pad's target [m]."""

HEIGHT_STEP = 0.015
"""Step between the grasp heights tried on a tall object [m]."""


@dataclass(frozen=True)
class SideProfile:
    """Half width [m] of the section at height h, from the centre plane, per 4 mm bin along
    the long axis: `hw` on the bin centres `s` (gaps interpolated), and the raw bin maxima
    (`s_points`, `hw_points`)."""

    s: np.ndarray
    hw: np.ndarray
    s_points: np.ndarray
    hw_points: np.ndarray


@dataclass(frozen=True)
class SideCurve:
    """Smooth side curve near the pads: hw(s)^2 = a + b s + c s^2 (exact for flat sides,
    circles and ellipses), fitted to the profile's bin maxima."""

    coef: np.ndarray

    @staticmethod
    def circle(radius: float) -> SideCurve:
        """The side of a round section of `radius` [m] centred at s = 0."""
        return SideCurve(np.array([radius**2, 0.0, -1.0]))

    def scaled(self, k: float) -> SideCurve:
        """The same curve with every half width times k (a lower section of a round
        profile)."""
        return SideCurve(self.coef * k**2)

    @staticmethod
    def fit(profile: SideProfile, lo: float, hi: float) -> SideCurve:
        """Fit the upper envelope of the bin maxima in [lo, hi] [m] (a bin whose edge was not
        seen holds only inner points): a straight side unless a bulge fits clearly better."""
        sel = (profile.s_points >= lo) & (profile.s_points <= hi)
        s, hw = profile.s_points[sel], profile.hw_points[sel]
        if s.size == 0:
            return SideCurve(np.array([float(profile.hw.max()) ** 2, 0.0, 0.0]))
        flat = np.array([np.percentile(hw, 90) ** 2, 0.0, 0.0])
        if s.size < 5 or np.ptp(s) < 0.012:
            return SideCurve(flat)
        rms_flat = np.sqrt(np.mean((hw - np.sqrt(flat[0])) ** 2))
        keep = np.ones(s.size, dtype=bool)
        for _ in range(3):
            A = np.column_stack([np.ones_like(s), s, s * s])
            coef = np.linalg.lstsq(A[keep], hw[keep] ** 2, rcond=None)[0]
            fitted = np.sqrt(np.clip(A @ coef, 0.0, None))
            keep = hw >= fitted - 0.0015
            if keep.sum() < 5:
                return SideCurve(flat)
        if not -1.5 <= coef[2] < 0:  # a waist, or bent more sharply than a circle
            return SideCurve(flat)
        ends = np.array([lo - 0.02, hi + 0.02])
        if np.any(coef[0] + coef[1] * ends + coef[2] * ends**2 < (0.5 * hw.max()) ** 2):
            return SideCurve(flat)  # falls off within reach of the pad
        rms = np.sqrt(np.mean((hw[keep] - fitted[keep]) ** 2))
        if rms_flat > 8e-4 and rms < 0.5 * rms_flat and keep.mean() > 0.7:
            return SideCurve(coef)
        return SideCurve(flat)

    def __call__(self, s: float) -> tuple[float, float, float]:
        """(hw [m], dhw/ds, d2hw/ds2 [1/m]) at long-axis coordinate s [m]."""
        a, b, c = self.coef
        g = max(a + b * s + c * s * s, 1e-6)
        hw = np.sqrt(g)
        d1 = (b + 2 * c * s) / (2 * hw)
        d2 = (c - d1 * d1) / hw
        return float(hw), float(d1), float(d2)


def _slice_half_width(local: np.ndarray, z: float, band: float) -> np.ndarray:
    """|u| [m] of the points within `band` of height z (object coordinates) [m]."""
    sel = np.abs(local[:, 2] - z) <= band
    return np.abs(local[sel, 1])


def grasp_heights(local: np.ndarray, top: float, options: PlannerOptions) -> list[float]:
    """Pad-centre heights to try for a pinch [m]: the middle of the widest part of the height
    profile, then higher ones on that part (a tall object may need the palm higher), at most
    `options.pinch_heights`. An object too low for `min_pad_clearance` and `top_margin` is
    pinched as low as `flat_pad_clearance` allows, then halfway to `flat_top_margin` below
    its top."""
    lo = options.min_pad_clearance + PAD_SIZE / 2
    hi = top - options.top_margin
    if hi < lo:
        flat_lo = options.flat_pad_clearance + PAD_SIZE / 2
        flat_hi = top - options.flat_top_margin
        if flat_hi < flat_lo:
            raise GraspPlanningError(
                "too_small",
                f"the object top is {top * 1000:.0f} mm above the table; a pad centre must sit "
                f"at least {flat_lo * 1000:.0f} mm up and {options.flat_top_margin * 1000:.0f} "
                f"mm below the top, so the top must be at least "
                f"{(flat_lo + options.flat_top_margin) * 1000:.0f} mm up",
                {"height": top},
            )
        # As low as it goes (near the top edge the pads ride over it), then the middle.
        middle = 0.5 * (flat_lo + flat_hi)
        return [float(flat_lo)] + ([float(middle)] if middle > flat_lo + 0.001 else [])
    zs = np.arange(lo, hi + 1e-9, 0.002)
    widths = np.array([np.max(_slice_half_width(local, z, 0.004), initial=0.0) for z in zs])
    # Slices the camera did not see take the width of the nearest seen slice above (the
    # object is taken to stand straight under what is seen).
    for i in range(len(zs) - 2, -1, -1):
        if widths[i] <= 0:
            widths[i] = widths[i + 1]
    if widths[-1] <= 0:
        good = zs
    else:
        good = zs[widths >= widths.max() - 0.002]
    middle = 0.5 * (good.min() + good.max())
    higher = np.arange(good.max(), middle + 0.5 * HEIGHT_STEP, -HEIGHT_STEP)
    heights = [float(middle)] + [float(z) for z in higher]
    return heights[: max(1, options.pinch_heights)]


def side_profile(local: np.ndarray, h: float, extent_s: float) -> SideProfile:
    """The side profile at height h [m] over the long extent `extent_s` [m] (object
    coordinates, points above h - band; the band widens until two bins hold points)."""
    step = 0.004
    half = 0.5 * extent_s
    centres = np.arange(-half, half + 1e-9, step)
    for band in (0.005, 0.008, 0.012):
        # Everything above the section: the camera may see a straight side only from above.
        sel = local[:, 2] >= h - band
        s, u = local[sel, 0], np.abs(local[sel, 1])
        hw = np.full(centres.shape, np.nan)
        s_max = np.full(centres.shape, np.nan)
        idx = np.clip(np.round((s + half) / step).astype(int), 0, len(centres) - 1)
        for i in np.unique(idx):
            j = np.flatnonzero(idx == i)
            k = j[np.argmax(u[j])]
            hw[i], s_max[i] = u[k], s[k]
        ok = np.isfinite(hw)
        if ok.sum() >= 2:
            return SideProfile(centres, np.interp(centres, centres[ok], hw[ok]), s_max[ok], hw[ok])
    raise GraspPlanningError(
        "empty_cloud", f"no points of the cloud near the grasp height {h * 1000:.0f} mm"
    )
