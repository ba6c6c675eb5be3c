"""The centre-of-mass probe's estimator on synthetic forces and clouds, the layouts that
reach a shifted grasp, and one episode in which an off-centre object is grasped again."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tacdexgrasp.core.types import GRAVITY
from tacdexgrasp.episode.com_probe import (
    ComProbeParams,
    ProbeReading,
    contact_tilt,
    grip_lever,
    resting_ends,
    solve_com,
)

S = np.array([1.0, 0.0, 0.0])
U = np.cross([0.0, 0.0, 1.0], S)


def _suspended_grip(d: float, weight: float = 1.8, a: float = 0.045, squeeze: float = 2.0):
    """Contacts of a pinch (thumb opposite two fingers at +-a along s) holding `weight` [N]
    whose centre of mass is `d` [m] along s from the grip: forces in equilibrium."""
    points = np.array([[0.0, 0.03, 0.0], [a, -0.03, 0.0], [-a, -0.03, 0.0]])
    f_hi = (weight / 2.0 + weight * d / a) / 2.0  # the thumb carries half the weight,
    f_lo = weight / 2.0 - f_hi  # the fingers the other half and the moment
    forces = np.array([
        -2.0 * squeeze * U + [0.0, 0.0, weight / 2.0],  # the thumb pushes towards -u
        squeeze * U + [0.0, 0.0, f_hi],
        squeeze * U + [0.0, 0.0, f_lo],
    ])
    com = np.array([d, 0.0, 0.0])
    moment = np.cross(points - com, forces).sum(axis=0)
    assert np.allclose(forces.sum(axis=0), [0.0, 0.0, weight]) and np.allclose(moment, 0.0)
    return points, forces


@pytest.mark.parametrize("d", [-0.03, -0.01, 0.0, 0.02, 0.04])
def test_grip_lever_of_a_suspended_object_is_its_centre_of_mass_offset(d):
    points, forces = _suspended_grip(d)
    lever, fz = grip_lever(points, forces, S)
    assert fz == pytest.approx(1.8)
    assert lever == pytest.approx(d, abs=1e-12)
    # the same grasp turned about z (the long axis along world y) reads the same
    yaw = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    lever_y, _ = grip_lever(points @ yaw.T, forces @ yaw.T, yaw @ S)
    assert lever_y == pytest.approx(d, abs=1e-12)


def test_grip_lever_without_upward_force_and_bad_input():
    points, forces = _suspended_grip(0.01)
    forces[:, 2] = 0.0
    lever, fz = grip_lever(points, forces, S)
    assert math.isnan(lever) and fz == 0.0
    with pytest.raises(ValueError, match="as many points as forces"):
        grip_lever(points, forces[:2], S)
    with pytest.raises(ValueError, match="must not be vertical"):
        grip_lever(*_suspended_grip(0.01), np.array([0.0, 0.0, 1.0]))


@pytest.mark.parametrize("theta", [np.radians(-3.0), np.radians(0.7), np.radians(5.0)])
def test_contact_tilt_reads_a_turn_about_the_pinch_axis(theta):
    ref = np.array([[-0.045, -0.03, -0.15], [0.0, 0.03, -0.15], [0.045, -0.03, -0.15]])
    c, s = math.cos(theta), math.sin(theta)
    turn = np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])  # +s end rises for theta > 0
    pivot = ref.mean(axis=0)
    now = (ref - pivot) @ turn.T + pivot + [0.0, 0.0, -0.002]  # and the pads sag 2 mm
    z = np.array([0.0, 0.0, 1.0])
    assert contact_tilt(ref, now, S, z) == pytest.approx(theta, abs=1e-3 * abs(theta))
    assert math.isnan(contact_tilt(ref[:1], now[:1], S, z))  # one contact: no slope


def test_resting_ends_of_a_flat_top_and_a_lying_capsule():
    rng = np.random.default_rng(0)
    s = rng.uniform(-0.1, 0.1, 4000)
    box = np.column_stack([s, rng.uniform(-0.02, 0.02, s.size), np.full(s.size, 0.03)])
    lo, hi = resting_ends(box)
    assert lo == pytest.approx(-0.1, abs=0.004) and hi == pytest.approx(0.1, abs=0.004)
    r, half = 0.03, 0.095  # a capsule 190 mm end to end, its top seen from above
    x = rng.uniform(-half, half, 6000)
    core = np.clip(np.abs(x) - (half - r), 0.0, None)
    top = r + np.sqrt(np.clip(r**2 - core**2, 0.0, None))
    lo, hi = resting_ends(np.column_stack([x, np.zeros_like(x), top]))
    # the ends rest on their spheres' lowest points, 65 mm out
    assert hi == pytest.approx(0.065, abs=0.006) and lo == pytest.approx(-0.065, abs=0.006)
    with pytest.raises(ValueError, match=">= 3 points"):
        resting_ends(box[:2])


def _pivot(weight, s_c, grip, lever, s_table):
    """A probe's reading that the lever rule makes from the true weight and centre of mass."""
    lam = grip + lever
    force = weight * (s_c - s_table) / (lam - s_table)
    return ProbeReading(grip, lever, force, -0.01, True, s_table)


def test_solve_com_from_pivots_on_both_ends_is_exact():
    weight, s_c = 0.13 * GRAVITY, 0.069
    one = _pivot(weight, s_c, 0.0, -0.003, 0.104)  # grip on the light side: heavy end down
    two = _pivot(weight, s_c, 0.085, 0.004, -0.104)  # past it: the light end stays down
    assert 0 < one.force < weight and 0 < two.force < weight
    est, w, observed = solve_com([one, two])
    assert observed and est == pytest.approx(s_c, abs=1e-9) and w == pytest.approx(weight)


def test_solve_com_one_pivot_takes_the_prior_and_a_clear_lift_measures_it():
    weight, s_c = 1.79, 0.0285
    one = _pivot(weight, s_c, 0.0, 0.005, 0.067)
    est, w, observed = solve_com([one], alpha=0.4)
    lam = one.grip + one.lever
    assert not observed and w == pytest.approx(one.force / 0.6)
    assert est == pytest.approx(lam + 0.4 * (one.s_table - lam))
    assert lam < est < one.s_table  # between the grip's lever and the resting end
    clear = ProbeReading(0.028, -0.002, weight, 0.0, False)
    est, w, observed = solve_com([one, clear])
    assert observed and est == pytest.approx(0.026) and w == pytest.approx(weight)
    with pytest.raises(ValueError, match="at least one"):
        solve_com([])


@pytest.mark.parametrize(
    ("field", "value"), [("tilt", 0.0), ("alpha", 1.0), ("max_regrasps", -1), ("lever", -1.0)]
)
def test_probe_params_refuse_bad_values(field, value):
    with pytest.raises(ValueError, match=field):
        ComProbeParams(**{field: value})


def _probe_lift(d: float, tilt: float, seconds: float = 0.6):
    """Feed a ComProbe a gentle lift (10 mm/s, 30 Hz) of a pinch whose contacts turn by
    `tilt` [rad] about the pinch axis (+: the +s end rises) within the first 0.1 s while their
    forces hold a mass `d` [m] off the grip (`_suspended_grip`); the first reading, or None."""
    from types import SimpleNamespace

    from tacdexgrasp.episode.com_regrasp import ComProbe

    cloud = np.array([[x, y, z] for x in np.linspace(-0.08, 0.08, 17)
                      for y in (-0.02, 0.02) for z in (0.0, 0.04)])
    estimate = SimpleNamespace(centre=np.zeros(3), axes=np.eye(3), points=cloud,
                               extents=np.array([0.16, 0.04, 0.04]), to_local=lambda x: x)
    probe = ComProbe(SimpleNamespace(estimate=estimate), ComProbeParams())
    points, forces = _suspended_grip(d)
    for k in range(int(seconds * 30)):
        t = k / 30.0
        turn = tilt * min(t / 0.1, 1.0)
        rise = 0.01 * t
        turned = points + np.outer(points[:, 0] * np.sin(turn), [0.0, 0.0, 1.0])
        wrist = SimpleNamespace(rotation=np.eye(3), position=np.array([0.0, 0.0, rise]))
        contacts = [SimpleNamespace(finger=f, position=turned[i] + [0.0, 0.0, rise],
                                    force_world=forces[i])
                    for i, f in enumerate(("thumb", "index", "ring"))]
        obs = SimpleNamespace(wrist=wrist, contacts=SimpleNamespace(contacts=contacts))
        reading = probe.step(obs, t, gate_time=seconds - 0.05)
        if reading is not None:
            return reading
    return None


def test_a_tilt_is_a_pivot_only_with_a_moment_towards_the_end_that_went_down():
    """The +s end goes down by 1 deg: a pivot when the pads hold a moment towards +s (a mass
    6 mm that way), not when the moment is nil or points the other way (the object turned
    in the pads, after a change of squeeze: its end never stayed on the table)."""
    down = -math.radians(1.0)
    heavy = _probe_lift(0.006, down)
    assert heavy is not None and heavy.pivot and heavy.s_table > 0
    assert heavy.lever == pytest.approx(0.006, abs=1e-9)
    for d in (0.0, -0.006, 0.003):
        clear = _probe_lift(d, down)
        assert clear is not None and not clear.pivot, d
        assert clear.lever == pytest.approx(d, abs=1e-9)
    assert _probe_lift(-0.006, -down).pivot  # the mirror: the -s end down, the moment to -s


def test_a_shifted_layout_closes_its_pads_up_to_reach_the_shift():
    from tacdexgrasp.planning.layouts import FINGER_SPACING, MIN_SPACING, _full_width_span, layout
    from tacdexgrasp.planning.options import FINGER_ORDER, PlannerOptions
    from tacdexgrasp.planning.side_profile import SideProfile

    s = np.linspace(-0.093, 0.093, 187)  # a capsule's side: full width over +-62 mm
    hw = np.where(np.abs(s) <= 0.062, 0.03, np.sqrt(np.clip(0.03**2 - (np.abs(s) - 0.062) ** 2,
                                                             0.0, None)))
    profile = SideProfile(s, hw, s, hw)
    lo, hi = _full_width_span(profile)  # pad centres within 6 mm of the widest: +-70 mm
    centred = layout(profile, PlannerOptions(), FINGER_ORDER)
    shifted = layout(profile, PlannerOptions(off_center=0.045), FINGER_ORDER)
    assert centred.off_center == 0.0 and hi - FINGER_SPACING < 0.045  # spaced: it stops short
    assert shifted.off_center == pytest.approx(0.045)
    pads = np.sort(np.array(list(shifted.s_targets.values())))
    assert lo - 1e-9 <= pads.min() and pads.max() <= hi + 1e-9
    assert np.diff(pads).min() >= MIN_SPACING - 1e-9
    beyond = layout(profile, PlannerOptions(off_center=0.2), FINGER_ORDER)  # past the end
    pads = np.sort(np.array(list(beyond.s_targets.values())))
    assert pads.max() <= hi + 1e-9 and np.diff(pads).min() >= MIN_SPACING - 1e-9


def test_an_off_centre_object_is_grasped_again_over_its_centre_of_mass():
    from tacdexgrasp.episode import Episode, EpisodeConfig

    def run(method, **changes):
        config = EpisodeConfig(object="shampoo", method=method, seed=0, vary_object=True)
        if changes:
            config = EpisodeConfig(object="shampoo", method=method, seed=0, vary_object=True,
                                   params=config.params.with_changes(**changes))
        ep = Episode(config)
        return ep, ep.run()

    ep, res = run("robust")
    assert res.regrasps == 1 and ep.com.regrasps == 1
    assert abs(res.com_error) < 0.01  # the estimate after the probe, against the truth
    assert ep.plan.off_center == pytest.approx(res.com_estimate, abs=0.01)
    assert res.grip_capacity_over_g >= 1.2  # the grasp over the centre of mass is holdable
    assert ep.com.regrasp_time < 5.0
    _, paper = run("tacdexgrasp")  # the paper's method is not probed
    assert paper.regrasps == 0 and math.isnan(paper.com_estimate)


def test_a_probe_that_does_not_fire_changes_nothing():
    """The probe alone: with the slip reflex on, its raise in the lift's first millimetres
    tilts this pack 0.7 deg and the probe reads a pivot (docs/reflex.md, known limits)."""
    from tacdexgrasp.episode import Episode, EpisodeConfig

    def run(on: bool):
        config = EpisodeConfig(object="juice_pack", method="robust", seed=1, vary_object=True)
        params = config.params.with_changes(com_probe=on, reflex=False)
        return Episode(EpisodeConfig(object="juice_pack", method="robust", seed=1,
                                     vary_object=True, params=params)).run()

    probed, plain = run(True), run(False)
    assert probed.regrasps == 0 and abs(probed.com_error) < 0.005  # centred: measured, kept
    assert math.isnan(plain.com_estimate)
    a, b = probed.summary(), plain.summary()
    for key in ("com_estimate", "com_error"):
        a.pop(key), b.pop(key)
    assert a == b
    for key in ("time", "total_force", "mass_est", "wrist_z"):
        assert np.array_equal(probed.traces[key], plain.traces[key], equal_nan=True)
