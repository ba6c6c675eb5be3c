"""The contact model with the shared physics settings is honest about friction.

Two opposing box pads (20 x 20 x 5 mm, hand friction and condim from `physics`) on slide
joints, pushed by force actuators and held vertically by their joints, squeeze an object; the
table is then removed. Coulomb friction must decide: too little squeeze slips, enough holds
without creeping.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from pinch_scene import PAD_HALF, table_scene

from tacdexgrasp.objects import BUILTIN_OBJECTS, ObjectSpec
from tacdexgrasp.sim import physics

G = 9.81
T_LIFT = 0.4
"""Time [s] at which the table is removed (the squeeze ramps up over the first 0.2 s)."""
T_END = 1.4


def _squeeze_scene(obj: ObjectSpec, pad_x: float = 0.0, noslip_iterations: int | None = None):
    return table_scene(obj, pads=True, pad_x=pad_x, noslip_iterations=noslip_iterations)


def _squeeze(
    obj: ObjectSpec, force: float, pad_x: float = 0.0, noslip_iterations: int | None = None
) -> np.ndarray:
    """Rows (t [s], object z [m], tilt of the object x axis [deg]) while squeezing at
    `force` [N] per pad; the table vanishes at T_LIFT."""
    model, data, handle = _squeeze_scene(obj, pad_x, noslip_iterations)
    table = model.geom("table").id
    rows = []
    while data.time < T_END:
        data.ctrl[:] = force * min(1.0, data.time / 0.2)
        if data.time >= T_LIFT:
            model.geom_contype[table] = model.geom_conaffinity[table] = 0
        mujoco.mj_step(model, data)
        pos, rot = handle.pose(data)
        tilt = np.degrees(np.arccos(np.clip(rot[0, 0], -1.0, 1.0)))
        rows.append((data.time, pos[2], tilt))
    return np.array(rows)


def _at(rows: np.ndarray, t: float) -> np.ndarray:
    return rows[np.searchsorted(rows[:, 0], t)]


BOX = ObjectSpec("test_box", "rigid", "box", (0.05, 0.05, 0.05), 0.100, 0.8)
SLIP_FORCE = BOX.mass * G / (2 * BOX.friction)
"""Per-pad squeeze [N] at which two pads just carry the box: 2 mu F = m g."""


def test_too_little_squeeze_slips():
    rows = _squeeze(BOX, 0.8 * SLIP_FORCE)
    drop = _at(rows, T_LIFT)[1] - _at(rows, T_LIFT + 1.0 - 1e-3)[1]
    assert drop > 0.01, f"box dropped only {drop * 1e3:.2f} mm in 1 s at 80% of mg/(2 mu)"


def test_enough_squeeze_holds_without_creep():
    rows = _squeeze(BOX, 1.2 * SLIP_FORCE)
    z0 = _at(rows, T_LIFT)[1]
    assert z0 - rows[-1, 1] < 1e-3, "box fell at 120% of mg/(2 mu)"
    # Creep once settled (0.2 s after the table went): less than 1 mm/s.
    t1 = T_LIFT + 0.2
    rate = (_at(rows, t1)[1] - rows[-1, 1]) / (rows[-1, 0] - t1)
    assert rate < 1e-3, f"held box creeps {rate * 1e3:.3f} mm/s"


BAR = ObjectSpec("test_bar", "elongated", "box", (0.2, 0.03, 0.03), 0.150, 0.8)
BAR_OFFSET = 0.06
"""Pinch point distance from the bar's centre of mass [m]."""
BAR_TORQUE = BAR.mass * G * BAR_OFFSET
"""Gravitational torque about the pinch axis [N m] (0.088)."""
PAD_CORNER_RADIUS = np.hypot(PAD_HALF[0], PAD_HALF[2])
TORQUE_BOUND = BAR_TORQUE / (2 * BAR.friction * PAD_CORNER_RADIUS)
"""Per-pad squeeze [N] below which no friction distribution on two pads can balance the
torque, even with every contact at the pad's outermost point (the corner) and all friction
used against rotation: 2 mu F r_max < m g d. About 3.9 N; the vertical load raises the real
threshold further. (Box-box contacts sit at the pad corners, so MuJoCo holds from about 4.5 N;
a uniformly pressed real pad has a mean radius of 0.77 a, which would need about 1.8x more.)"""


@pytest.mark.parametrize("force", [2.5, 0.9 * TORQUE_BOUND])
def test_off_centre_pinch_rotates_with_too_little_squeeze(force):
    # 2.5 N is 2.7x the squeeze that would carry the bar's weight alone (0.92 N).
    assert force > BAR.mass * G / (2 * BAR.friction)
    rows = _squeeze(BAR, force, pad_x=-BAR_OFFSET)
    tilt = _at(rows, T_LIFT + 1.0 - 1e-3)[2]
    assert tilt > 10.0, f"bar tilted only {tilt:.1f} deg at {force:.2f} N per pad"


def _assert_bar_held(rows: np.ndarray, label: str) -> None:
    settled = _at(rows, T_LIFT + 0.3)
    assert rows[-1, 2] < 5.0, f"bar tilted {rows[-1, 2]:.1f} deg ({label})"
    rate_deg = (rows[-1, 2] - settled[2]) / (rows[-1, 0] - settled[0])
    rate_z = (settled[1] - rows[-1, 1]) / (rows[-1, 0] - settled[0])
    assert abs(rate_deg) < 0.5, f"held bar keeps turning at {rate_deg:.2f} deg/s ({label})"
    assert rate_z < 1e-3, f"held bar centre creeps down {rate_z * 1e3:.2f} mm/s ({label})"


@pytest.mark.xfail(
    physics.NOSLIP_ITERATIONS < 30,
    reason="with 10 no-slip iterations an off-centre pinch creeps in rotation at about 1.7 "
    "deg/s whatever the squeeze (5-20 N): the no-slip pass has not converged for the coupled "
    "torsional contacts; 30 iterations give 0.09 deg/s, 50 give 0.03 deg/s",
    strict=True,
)
def test_off_centre_pinch_holds_with_enough_squeeze():
    _assert_bar_held(_squeeze(BAR, 10.0, pad_x=-BAR_OFFSET), "10 N per pad")


def test_off_centre_pinch_holds_with_converged_noslip():
    """Diagnostic for the xfail above: the same hold with 50 no-slip iterations."""
    rows = _squeeze(BAR, 10.0, pad_x=-BAR_OFFSET, noslip_iterations=50)
    _assert_bar_held(rows, "10 N per pad, 50 no-slip iterations")


@pytest.mark.parametrize("name", ["soft_toy", "half_tissue", "chips", "candy_pack"])
def test_soft_bodies_slip_and_hold_at_the_coulomb_threshold(name):
    """The flex objects obey the same threshold: the node contacts carry the friction."""
    obj = BUILTIN_OBJECTS[name]
    threshold = obj.mass * G / (2 * obj.friction)
    rows = _squeeze(obj, 0.8 * threshold)
    assert _at(rows, T_LIFT)[1] - _at(rows, T_LIFT + 1.0 - 1e-3)[1] > 0.01, "held at 80%"
    rows = _squeeze(obj, 1.2 * threshold)
    settled = _at(rows, T_LIFT + 0.2)
    assert _at(rows, T_LIFT)[1] - rows[-1, 1] < 2e-3, "fell at 120%"
    assert (settled[1] - rows[-1, 1]) / (rows[-1, 0] - settled[0]) < 1e-3, "creeps"
