"""The improved method's estimator: mu~ as a window quantile, and the side load in G~."""

import numpy as np
import pytest
from test_methods import frame, observe

from tacdexgrasp.control.estimators import mean
from tacdexgrasp.control.params import ControllerParams
from tacdexgrasp.control.robust_estimator import RobustEstimator
from tacdexgrasp.core.types import GRAVITY


def _estimator(**changes):
    p = ControllerParams().with_changes(**changes)
    return RobustEstimator(p.estimator, p.robust)


def test_side_load_adds_the_measured_horizontal_net_force_to_the_support():
    obs = observe(frame(1, fn=0.8, ft=(0.3, 0.1)))
    net = obs.contacts.forces_world.sum(axis=0)
    assert np.hypot(net[0], net[1]) > 0.05  # the frame loads the grasp sideways
    plain = _estimator(side_load_window=0).observe(obs)
    assert plain.gravity_support[:2].tolist() == [0.0, 0.0]
    sided = _estimator(side_load_window=3).observe(obs)
    np.testing.assert_allclose(sided.gravity_support[:2], net[:2], atol=1e-12)
    assert sided.gravity_support[2] == plain.gravity_support[2] == plain.mass * GRAVITY


def test_side_load_is_averaged_over_its_window_and_forgotten_on_reset():
    est = _estimator(side_load_window=2)
    loads = []
    for k, ft in enumerate([(0.3, 0.0), (0.0, 0.3), (-0.3, 0.0)]):
        obs = observe(frame(k + 1, ft=ft))
        loads.append(obs.contacts.forces_world.sum(axis=0)[:2])
        out = est.observe(obs)
    np.testing.assert_allclose(out.gravity_support[:2], np.mean(loads[-2:], axis=0), atol=1e-12)
    est.reset()
    assert len(est.side_loads) == 0


def test_mu_at_the_top_quantile_is_numpys_quantile_exactly():
    rng = np.random.default_rng(3)
    for q in (1.0, 0.9, 0.5):
        est = _estimator(mu_quantile=q, mu_floor=0.05, mu_safety=1.0, friction_probe=False)
        safe = _estimator(mu_quantile=q, mu_floor=0.05, mu_safety=0.9, friction_probe=False)
        for k in range(40):
            obs = observe(frame(k + 1, fn=0.8, ft=tuple(rng.uniform(0.0, 0.4, 2))))
            est.observe(obs)
            safe.observe(obs)
        samples = est.friction.samples
        assert est.mu == max(0.05, float(np.quantile(samples, q)))
        assert safe.mu == max(0.05, 0.9 * float(np.quantile(samples, q)))  # errs low


def test_mean_is_numpys_mean_exactly():
    rng = np.random.default_rng(4)
    for n in (1, 3, 7, 8, 9, 30, 301):
        values = rng.normal(size=n) * 10 ** rng.uniform(-3, 3)
        assert mean(values) == float(np.mean(values))
        assert mean(list(values)) == float(np.mean(values))


def test_mass_memory_keeps_the_largest_mass_seen_when_the_load_lifts_off():
    loaded = [observe(frame(k + 1, fn=0.8, ft=(0.4, 0.0))) for k in range(12)]  # 2.4 N up
    unloaded = [observe(frame(k + 13, fn=0.8, ft=(-0.4, 0.0))) for k in range(12)]  # down
    # the external load estimate would read the sudden lift-off as a load (G~ stays): off here
    forgetful = _estimator(mass_memory=0.0, external_load=False)
    keeping = _estimator(mass_memory=0.9, external_load=False)
    for obs in loaded:
        heavy = forgetful.observe(obs).mass
        assert keeping.observe(obs).mass == heavy
    assert heavy > 2 * ControllerParams().estimator.mass_init  # the frames carry a load
    for obs in unloaded:
        light, kept = forgetful.observe(obs).mass, keeping.observe(obs).mass
    assert light < 0.5 * heavy  # without memory m~ follows the load down
    assert kept >= 0.9 * heavy - 1e-12
    keeping.reset()
    fresh = _estimator(mass_memory=0.0, external_load=False).observe(unloaded[0]).mass
    assert keeping.observe(unloaded[0]).mass == fresh


def test_a_recording_without_the_mass_memory_replays_without_it():
    from tacdexgrasp.control.params import recorded_params

    old = ControllerParams().to_dict()
    del old["robust"]["mass_memory"]  # written before the field existed
    assert recorded_params(old).robust.mass_memory == 0.0
    assert recorded_params(ControllerParams().to_dict()).robust.mass_memory == 0.9
    assert ControllerParams.from_dict(old).robust.mass_memory == 0.9  # a preset: the default
    del old["robust"]["mu_hold_settled"]
    assert recorded_params(old).robust.mu_hold_settled is False


def test_mu_is_held_once_the_weight_has_settled_on_the_fingers():
    """With mu_hold_settled, friction seen after G~ settled under a load (a push driving the
    contacts past the estimate) no longer raises mu~; before it, mu~ learns as without."""
    settle = [observe(frame(k + 1, fn=0.8, ft=(0.4, 0.0))) for k in range(15)]  # ratio 0.5
    pushed = [observe(frame(k + 16, fn=0.8, ft=(0.4, 0.3))) for k in range(15)]  # 0.625
    learning, holding = _estimator(mu_hold_settled=False), _estimator(mu_hold_settled=True)
    for obs in settle:
        before = learning.observe(obs).mu
        assert holding.observe(obs).mu == before
    assert holding.mu_held and holding.mass > ControllerParams().estimator.mass_init
    for obs in pushed:
        rising, held = learning.observe(obs).mu, holding.observe(obs).mu
    assert held == before
    assert rising > before + 0.05
    holding.reset()
    assert not holding.mu_held


def test_mu_is_not_held_at_the_empty_floor():
    """G~ settled at mass_init (nothing lifted yet) does not hold mu~."""
    # the tangential part cancels the normals' upward part: no net vertical load
    empty = [observe(frame(k + 1, fn=0.8, ft=(-0.24, 0.0))) for k in range(15)]
    holding = _estimator(mu_hold_settled=True)
    for obs in empty:
        holding.observe(obs)
    assert holding.settled and holding.mass == ControllerParams().estimator.mass_init
    assert not holding.mu_held


def test_the_wrists_recent_acceleration_is_carried_in_the_support():
    """G~ holds m~ times the largest wrist acceleration of the last inertia_window ticks
    beyond the load margin's share of g, upward: a shake's load is known from the arm before
    the pads feel it (a gentle motion's is within the margin: nothing); once the window has
    passed, the support is the weight again; a rig without an accelerometer (NaN) adds none."""
    from dataclasses import replace

    from test_methods import WRIST

    def step(est, k, a):
        obs = observe(frame(k))
        return est.observe(replace(obs, wrist=replace(WRIST, acceleration=np.array(a))))

    est = _estimator(inertia_window=3, side_load_window=0)
    covered = est.robust.load_margin * GRAVITY  # what the plan's margin carries already
    for k, a in enumerate(([0.0, 0.0, 6.0], [3.0, 0.0, 0.0], [0.0, -2.0, 0.0])):
        out = step(est, k + 1, a)  # the largest |a| of the window: 6 m/s^2 each time
        assert out.gravity_support[2] == pytest.approx(out.mass * (GRAVITY + 6.0 - covered))
        assert out.gravity_support[:2].tolist() == [0.0, 0.0]
    plain = step(_estimator(inertia_window=0, side_load_window=0), 1, [0.0, 0.0, 6.0])
    assert plain.gravity_support[2] == pytest.approx(plain.mass * GRAVITY)
    gentle = step(_estimator(inertia_window=3, side_load_window=0), 1, [0.0, 0.0, 1.5])
    assert gentle.gravity_support[2] == pytest.approx(gentle.mass * GRAVITY)
    for k in range(3, 6):
        out = step(est, k, [0.0, 0.0, 0.0])
    assert out.gravity_support[2] == pytest.approx(out.mass * GRAVITY)
    blind = _estimator(inertia_window=3, side_load_window=0)
    out = step(blind, 1, [np.nan, np.nan, np.nan])
    assert np.all(np.isfinite(out.gravity_support))
    assert out.gravity_support[2] == pytest.approx(out.mass * GRAVITY)
