"""The improved method's slip and load reflex (`slip_detector`, `external_load`) and the
friction probe (`friction_probe`): the parts alone, then short episodes."""

from __future__ import annotations

import numpy as np
import pytest

from tacdexgrasp.control.external_load import ExternalLoad
from tacdexgrasp.control.friction_probe import FrictionProbe
from tacdexgrasp.control.params import BEFORE_THEY_EXISTED, ControllerParams, recorded_params
from tacdexgrasp.core.types import GRAVITY
from tacdexgrasp.episode import Episode, EpisodeConfig

UP = np.array([0.0, 0.0, 1.0])
OFF = {"reflex": False, "external_load": False, "friction_probe": False, "mu_safety": 1.0}


# -- the external load ------------------------------------------------------------------------
def _settle(load: ExternalLoad, mass: float, bias, frames: int = 20) -> None:
    for _ in range(frames):
        load.observe(mass * GRAVITY * UP + bias, mass, np.zeros(3), True)


def test_a_push_reads_as_load_and_the_bias_stays_out():
    mass, bias = 0.1, np.array([0.2, -0.1, 0.05])  # the pads' calibration in the net force
    load = ExternalLoad(deadband=0.25, absorb=90)
    _settle(load, mass, bias)
    assert not load.active and np.allclose(load.load, 0.0)
    push = np.array([-1.0, 0.0, 0.0]) * mass * GRAVITY  # the contacts must supply -push
    out = load.observe(mass * GRAVITY * UP + bias - push, mass, np.zeros(3), True)
    assert load.active and load.onset
    assert np.allclose(out, -push, atol=1e-9)  # the bias is not counted as load
    _settle(load, mass, bias, 3)  # the push ends
    assert not load.active and np.allclose(load.load, 0.0)


def test_a_slow_pour_is_weight_not_load():
    mass, load = 0.1, ExternalLoad(deadband=0.25, absorb=90)
    _settle(load, mass, np.zeros(3))
    for k in range(20):  # 30 g over 20 frames, the weight estimate following it
        m = mass + 0.0015 * k
        load.observe(m * GRAVITY * UP, m, np.zeros(3), True)
        assert not load.active


def test_a_lasting_load_is_absorbed():
    mass, load = 0.1, ExternalLoad(deadband=0.25, absorb=10)
    _settle(load, mass, np.zeros(3))
    for _ in range(10):
        load.observe(2 * mass * GRAVITY * UP, mass, np.zeros(3), True)
    assert load.active
    load.observe(2 * mass * GRAVITY * UP, mass, np.zeros(3), True)
    assert not load.active  # from now on the weight estimate carries it


def test_no_load_before_the_weight_has_settled():
    load = ExternalLoad(deadband=0.25, absorb=90)
    for k in range(10):  # the weight arriving on the fingers
        load.observe(0.1 * k * UP, 0.02, np.zeros(3), False)
        assert not load.active


def test_an_unusable_frame_changes_nothing():
    load = ExternalLoad(deadband=0.25, absorb=90)
    _settle(load, 0.1, np.zeros(3))
    before = load.bias.copy()
    load.observe(np.array([np.nan, 0.0, 1.0]), 0.1, np.zeros(3), True)
    assert np.array_equal(before, load.bias) and not load.active


# -- the probe on a contact that slips at mu ---------------------------------------------------
@pytest.mark.parametrize("mu_true", [0.45, 0.8, 1.2])
def test_probe_learns_from_below(mu_true):
    """A contact that follows the plan (ratio 0.9 of it) until the plan passes its friction,
    then slips (the detector sees it one frame later): the probe keeps a value below mu."""
    probe = FrictionProbe(step=0.05, step_frames=2, max_mu=1.6, wait=5, min_normal=0.1,
                          threshold=0.1)
    mu_est, fn, slipped = 0.4, 1.0, False
    for _ in range(400):
        plan = probe.mu_plan if np.isfinite(probe.mu_plan) else mu_est
        ratio = min(0.9 * plan, mu_true)
        force = np.array([[fn, ratio * fn, 0.0]])
        probe.observe(force, mu_est, settled=True, disturbed=slipped)
        slipped = 0.9 * plan > mu_true  # seen the frame after
        if probe.state == "done":
            break
    assert probe.state == "done"
    assert probe.learned is not None
    assert probe.learned <= mu_true
    assert probe.learned >= 0.8 * min(mu_true, 0.9 * 1.6)


def test_probe_waits_for_a_quiet_settled_grip():
    probe = FrictionProbe(0.05, 2, 1.6, wait=5, min_normal=0.1, threshold=0.1)
    force = np.array([[1.0, 0.3, 0.0]])
    for k in range(20):
        probe.observe(force, 0.4, settled=True, disturbed=k % 3 == 0)
    assert probe.state == "wait" and not np.isfinite(probe.mu_plan)


# -- parameters ---------------------------------------------------------------------------------
def test_old_recordings_replay_without_the_reflex():
    data = ControllerParams().to_dict()
    for name in OFF:
        del data["robust"][name]
    robust = recorded_params(data).robust
    assert all(getattr(robust, k) == BEFORE_THEY_EXISTED[k] for k in OFF)


def test_bad_values_are_refused():
    with pytest.raises(ValueError, match="mu_safety"):
        ControllerParams().with_changes(mu_safety=1.5)
    with pytest.raises(ValueError, match="reflex"):
        ControllerParams().with_changes(reflex="yes")


# -- short episodes -----------------------------------------------------------------------------
def _run(obj: str, scenario: str, **changes):
    params = ControllerParams().with_changes(**changes)
    ep = Episode(EpisodeConfig(object=obj, method="robust", scenario=scenario, seed=0,
                               params=params))
    records = []
    result = ep.run(on_tick=records.append)
    return result, records


def _mass_during(records, start: float, end: float) -> float:
    return float(np.median([r.mass_est for r in records if start <= r.time <= end]))


def test_a_push_down_does_not_leak_into_the_weight():
    """disturb-z pushes down with the object's weight: without the load estimate the weight
    estimate reads the push (G~ doubles) and the box falls; with it G~ stays the weight and
    the box is held (public criteria). After the push the squeeze stays higher, and the pads'
    calibration then reads the box up to 20% heavy: a known remainder, not the push. (With the
    friction press on, off by default, this one episode turns the box 15 deg in the push while
    G~ stays the weight; the 360 pushes of 5 seeds hold 284 with it.)"""
    with_load, rec_on = _run("white_box", "disturb-z")
    without, rec_off = _run("white_box", "disturb-z", external_load=False)
    t_push = next(r.time for r in rec_on if any(e.startswith("push") for e in r.events))
    truth = rec_on[-1].mass_true
    during_on = _mass_during(rec_on, t_push + 0.3, t_push + 1.9)
    during_off = _mass_during(rec_off, t_push + 0.3, t_push + 1.9)
    assert abs(during_on / truth - 1.0) < 0.15
    assert during_off / truth > 1.5  # the old reading, which the load estimate corrects
    assert 0.9 <= with_load.g_est_over_g <= 1.25 < without.g_est_over_g
    assert with_load.success_public and not without.success_public


def test_the_probe_raises_mu_toward_but_not_above_the_truth():
    """The soft toy (true mu about 1.04) stayed at the 0.4 floor: the probe (off by default,
    as is the press here, which would learn it first) lifts mu~ toward the truth and keeps it
    below; the toy is still held."""
    probed, _ = _run("soft_toy", "lift_hold", friction_probe=True, friction_press=0.0)
    floor, _ = _run("soft_toy", "lift_hold", friction_probe=False, friction_press=0.0)
    assert probed.success_public
    assert probed.mu_est_over_mu <= 1.0
    assert probed.mu_est_over_mu > floor.mu_est_over_mu + 0.2


# -- the cone usage the console draws -----------------------------------------------------------
def test_a_good_hold_is_not_drawn_as_sliding():
    from app.console.geometry import ESTIMATE_CAP, cone_usage, ratio_colors

    est = np.array([1.2, 1.2, 0.5, np.nan])  # mu~ errs low: past it, yet holding
    true = np.array([0.8, np.nan, np.nan, np.nan])
    slips = np.array([False, False, False, False])
    usage = cone_usage(est, true, slips)
    assert usage[0] == 0.8  # the truth where simulated
    assert usage[1] == ESTIMATE_CAP < 1.0  # hardware: capped while the detector is quiet
    assert usage[2] == 0.5 and np.isnan(usage[3])
    red = ratio_colors(np.array([1.0]))[0]
    assert not any(np.array_equal(c, red) for c in ratio_colors(usage[:3]))
    assert cone_usage(est, np.full(4, np.nan), np.array([False, True, False, False]))[1] >= 1.0


def test_the_recorded_cone_usage_tells_estimate_and_truth_apart():
    _, records = _run("white_box", "lift_hold")
    held = [r for r in records if r.stage == "transport" and r.in_contact.any()]
    k = np.flatnonzero(held[-1].in_contact)
    r = held[-1]
    np.testing.assert_allclose(r.force_ratio_true[k] * r.mu_true, r.force_ratio[k] * r.mu_est)
    assert np.all(r.force_ratio_true[k] < 1.0)  # a good hold, at the true mu
