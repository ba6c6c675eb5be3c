"""Friction and weight estimators on synthetic tactile streams."""

import math

import numpy as np
import pytest

from tacdexgrasp.control.contact import Contact
from tacdexgrasp.control.estimators import FrictionEstimator, GraspEstimator, WeightEstimator
from tacdexgrasp.control.params import EstimatorParams
from tacdexgrasp.core.types import FINGERS, GRAVITY

RATE = 30.0  # [Hz] tactile frames
NORMALS = np.array([[1.0, 0, 0], [-1.0, 0.3, 0], [-1.0, 0, 0], [-1.0, -0.3, 0]])

FRICTION = dict(mu_init=0.4, force_threshold=0.05)
WEIGHT = dict(mass_init=0.02, force_threshold=0.05)
"""Estimator settings of these tests (the paper's floors, a low load threshold)."""


def contacts_with_ratio(rng, ratio, f_n=1.0, noise=0.0):
    """Four contacts, each with |f_t| / f_n = ratio (+ noise) in a random tangent direction."""
    out = []
    for finger, normal in zip(FINGERS, NORMALS, strict=True):
        c = Contact.from_normal(finger, np.zeros(3), normal, np.zeros(3))
        phi = rng.uniform(0, 2 * math.pi)
        r = ratio + rng.normal(0.0, noise)
        force = f_n * c.normal + r * f_n * (math.cos(phi) * c.d + math.sin(phi) * c.c)
        out.append(Contact(finger, c.position, c.normal, c.d, c.c, force))
    return out


def grasp_contacts(rng, mass, acceleration, squeeze=1.0, noise=0.0):
    """Contacts whose world forces sum to m (a + g z) plus noise, with internal squeeze."""
    needed = mass * (np.asarray(acceleration, float) + GRAVITY * np.array([0, 0, 1.0]))
    normals = NORMALS / np.linalg.norm(NORMALS, axis=1, keepdims=True)
    squeeze_dirs = normals - normals.mean(axis=0)  # the squeeze parts cancel
    out = []
    for finger, normal, sq in zip(FINGERS, normals, squeeze_dirs, strict=True):
        force = needed / len(normals) + squeeze * sq + rng.normal(0.0, noise, 3)
        out.append(Contact.from_normal(finger, np.zeros(3), normal, force))
    return out


# ---- friction -----------------------------------------------------------------------------


def test_friction_converges_to_window_max_of_noisy_ratios():
    rng = np.random.default_rng(0)
    est = FrictionEstimator(window=15, **FRICTION)
    true, sigma = 0.7, 0.02
    for _ in range(60):
        assert est.update(contacts_with_ratio(rng, true, noise=sigma))
    # mean of 4 contacts has std sigma/2; the max of 15 such means sits above the truth
    assert true <= est.mu <= true + 3 * sigma
    assert est.n_samples == 15


def test_friction_window_forgets_and_init_is_a_floor():
    rng = np.random.default_rng(1)
    est = FrictionEstimator(window=10, **FRICTION)
    assert est.mu == 0.4
    for _ in range(10):
        est.update(contacts_with_ratio(rng, 0.9))
    assert est.mu == pytest.approx(0.9)
    for _ in range(9):
        est.update(contacts_with_ratio(rng, 0.5))
    assert est.mu == pytest.approx(0.9)  # one 0.9 sample still in the window
    est.update(contacts_with_ratio(rng, 0.5))
    assert est.mu == pytest.approx(0.5)
    for _ in range(10):
        est.update(contacts_with_ratio(rng, 0.1))  # a firm squeeze shows small ratios
    assert est.mu == 0.4  # never below the initial lower bound
    assert est.last_observation == pytest.approx(0.1)
    est.reset()
    assert est.mu == 0.4 and est.n_samples == 0


def test_friction_ignores_unloaded_contacts_and_caps_ratio():
    rng = np.random.default_rng(2)
    est = FrictionEstimator(window=5, force_threshold=0.05, mu_max=1.5, mu_init=0.4)
    contacts = contacts_with_ratio(rng, 0.6)
    light = contacts_with_ratio(rng, 5.0, f_n=0.01)  # below threshold: ignored
    assert est.update(contacts[:2] + light[2:])
    assert est.last_observation == pytest.approx(0.6)
    just_above = contacts_with_ratio(rng, 10.0, f_n=0.06)  # noisy tiny contact: capped
    assert est.update(just_above)
    assert est.last_observation == pytest.approx(1.5)


@pytest.mark.parametrize("case", ["nan", "inf", "negative normal", "empty", "all unloaded"])
def test_friction_bad_samples_keep_previous_estimate(case):
    rng = np.random.default_rng(3)
    est = FrictionEstimator(window=5, **FRICTION)
    for _ in range(5):
        est.update(contacts_with_ratio(rng, 0.8))
    before = est.mu
    contacts = contacts_with_ratio(rng, 0.3)
    c0 = contacts[0]
    if case == "nan":
        contacts[0] = Contact(c0.finger, c0.position, c0.normal, c0.d, c0.c, [np.nan, 0, 0])
    elif case == "inf":
        contacts[0] = Contact(c0.finger, c0.position, np.full(3, np.inf), c0.d, c0.c, c0.normal)
    elif case == "negative normal":
        contacts[0] = Contact(c0.finger, c0.position, c0.normal, c0.d, c0.c, -2.0 * c0.normal)
    elif case == "empty":
        contacts = []
    else:
        contacts = contacts_with_ratio(rng, 0.3, f_n=0.0)
    assert est.update(contacts) is False
    assert est.mu == before and math.isfinite(est.mu)
    assert est.rejected + est.skipped == 1
    assert (est.rejected == 1) == (case in ("nan", "inf", "negative normal"))


def test_friction_rejects_bad_parameters():
    bad = (dict(window=0, mu_init=0.4), dict(window=3, mu_init=0.0), dict(window=3, mu_init=-1))
    for kwargs in bad:
        with pytest.raises(ValueError):
            FrictionEstimator(**{"force_threshold": 0.05, **kwargs})


# ---- weight -------------------------------------------------------------------------------


def test_weight_converges_with_noise_and_follows_a_mass_step():
    rng = np.random.default_rng(4)
    est = WeightEstimator(window=15, **WEIGHT)
    assert est.mass == pytest.approx(0.020)
    history = []
    for k in range(120):
        mass = 0.10 if k < 60 else 0.25  # rice poured into the cup at tick 60
        est.update(grasp_contacts(rng, mass, [0, 0, 0], noise=0.02), [0, 0, 0])
        history.append(est.mass)
    assert history[59] == pytest.approx(0.10, rel=0.04)
    assert history[60 + 15 - 1] == pytest.approx(0.25, rel=0.04)  # one window after the step
    assert history[-1] == pytest.approx(0.25, rel=0.04)
    np.testing.assert_allclose(est.gravity_support, [0, 0, est.mass * GRAVITY])
    assert est.gravity_support[2] > 0  # support points up


def test_shaking_wrist_corrected_estimate_stays_near_truth():
    """Vertical shaking at 2 Hz, +-6 m/s^2: inertia compensation keeps m~ at the truth."""
    rng = np.random.default_rng(5)
    mass, amp, freq = 0.15, 6.0, 2.0
    corrected = WeightEstimator(window=5, **WEIGHT)
    uncorrected = WeightEstimator(window=5, **WEIGHT)
    err_c, err_u = [], []
    for k in range(int(3 * RATE)):
        a = np.array([0.0, 0.0, amp * math.sin(2 * math.pi * freq * k / RATE)])
        contacts = grasp_contacts(rng, mass, a, noise=0.01)
        assert corrected.update(contacts, a)
        uncorrected.update(contacts, np.zeros(3))  # as if the wrist stood still
        if k >= 10:
            err_c.append(abs(corrected.mass / mass - 1))
            err_u.append(abs(uncorrected.mass / mass - 1))
    assert max(err_c) < 0.05
    assert max(err_u) > 0.3


def test_sideways_acceleration_uses_full_vector():
    """Lateral shaking: m^ = F.(a + g z)/|a + g z|^2 is exact; |F|/g would overestimate."""
    rng = np.random.default_rng(6)
    mass = 0.2
    est = WeightEstimator(window=10, **WEIGHT)
    naive = []
    for k in range(60):
        a = np.array([6.0 * math.sin(k / 3.0), 4.0 * math.cos(k / 5.0), 2.0 * math.sin(k / 7.0)])
        contacts = grasp_contacts(rng, mass, a, noise=0.01)
        assert est.update(contacts, a)
        assert est.last_observation == pytest.approx(mass, rel=0.05)
        total = np.sum([c.force_world for c in contacts], axis=0)
        naive.append(np.linalg.norm(total) / GRAVITY)
    assert est.mass == pytest.approx(mass, rel=0.02)
    assert max(naive) > 1.15 * mass


def test_weight_floor_free_fall_and_bad_input():
    rng = np.random.default_rng(7)
    est = WeightEstimator(window=5, **WEIGHT)
    assert est.update(grasp_contacts(rng, 0.005, [0, 0, 0]), [0, 0, 0])
    assert est.mass == 0.02  # below the initial lower bound: floored
    for _ in range(5):
        est.update(grasp_contacts(rng, 0.12, [0, 0, 0]), [0, 0, 0])
    before = est.mass
    assert before == pytest.approx(0.12, rel=1e-6)
    good = grasp_contacts(rng, 0.5, [0, 0, 0])
    c0 = good[0]
    nan_force = [Contact(c0.finger, c0.position, c0.normal, c0.d, c0.c, [np.nan] * 3)] + good[1:]
    pulling = [Contact(c0.finger, c0.position, c0.normal, c0.d, c0.c, -c0.normal)] + good[1:]
    cases = [
        (nan_force, [0, 0, 0]),
        (pulling, [0, 0, 0]),
        ([], [0, 0, 0]),
        (good, [0, 0, np.nan]),
        (good, [0, 0, -GRAVITY]),  # free fall: weight unobservable
        (grasp_contacts(rng, 0.5, [0, 0, 0], squeeze=0.0)[:0], [0, 0, 0]),
    ]
    for contacts, a in cases:
        assert est.update(contacts, a) is False
        assert est.mass == before
        assert np.all(np.isfinite(est.gravity_support))
    assert est.rejected == 3 and est.skipped == 3
    est.reset()
    assert est.mass == 0.02 and est.n_samples == 0


def test_grasp_estimator_combines_both():
    rng = np.random.default_rng(8)
    est = GraspEstimator.from_params(
        EstimatorParams(
            mu_window=10, weight_window=10, friction_threshold=0.05, weight_threshold=0.05
        )
    )
    for _ in range(20):
        used = est.update(grasp_contacts(rng, 0.1, [0, 0, 1.0], squeeze=2.0), [0, 0, 1.0])
        assert used == (True, True)
    assert est.mass == pytest.approx(0.1, rel=1e-6)
    assert est.mu >= 0.4
    np.testing.assert_allclose(est.gravity_support, [0, 0, 0.1 * GRAVITY], rtol=1e-6)
    est.reset()
    assert est.mass == 0.02 and est.mu == 0.4


def test_resize_keeps_the_most_recent_samples():
    rng = np.random.default_rng(9)
    friction = FrictionEstimator(window=10, **FRICTION)
    weight = WeightEstimator(window=10, **WEIGHT)
    for k in range(10):
        friction.update(contacts_with_ratio(rng, 0.9 if k < 7 else 0.5))
        weight.update(grasp_contacts(rng, 0.1 if k < 7 else 0.3, [0, 0, 0]), [0, 0, 0])
    friction.resize(3)
    weight.resize(3)
    assert friction.n_samples == 3 and friction.mu == pytest.approx(0.5)
    assert weight.n_samples == 3 and weight.mass == pytest.approx(0.3)
    with pytest.raises(ValueError):
        weight.resize(0)


def test_friction_largest_is_the_window_samples_max():
    """`largest()` (read by the robust estimator's mu~ every tick) is samples.max() as the
    window fills, slides past an old maximum and is reset."""
    rng = np.random.default_rng(4)
    est = FrictionEstimator(window=12, **FRICTION)
    assert est.largest() is None
    for k in range(60):
        ratio = 0.9 if k == 5 else rng.uniform(0.1, 0.6)  # the peak leaves the window
        est.update(contacts_with_ratio(rng, ratio, noise=0.01))
        assert est.largest() == est.samples.max()
    assert est.largest() < 0.8
    est.reset()
    assert est.largest() is None
