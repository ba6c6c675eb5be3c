"""The controller tick's cheap numpy forms give the same bits as the calls they replace, and
its per-tick caches give the values computed afresh."""

import numpy as np

from tacdexgrasp.control.exact_ops import all_finite, clip, norm, pinv, row_norms
from tacdexgrasp.control.once import once
from tacdexgrasp.control.tactile_contacts import contacts_from_frame
from tacdexgrasp.core.types import PadReading, WristState
from tacdexgrasp.hand.kinematics import HandKinematics
from tacdexgrasp.perf.tick_bench import grasp_q, synthetic_frames

SPECIAL = np.array([-0.0, 0.0, 1.0, -1.0, np.nan, np.inf, -np.inf, 0.5, -2.5, 1e-300])


def bits(a) -> bytes:
    return np.asarray(a, float).tobytes()


def test_clip_is_np_clip_bit_for_bit():
    x = np.repeat(SPECIAL, 100)
    lo = np.tile(np.repeat(SPECIAL, 10), 10)
    hi = np.tile(SPECIAL, 100)
    assert bits(clip(x, lo, hi)) == bits(np.clip(x, lo, hi))
    rng = np.random.default_rng(0)
    y = rng.normal(size=(50, 16))
    assert bits(clip(y, -0.3, 0.3)) == bits(np.clip(y, -0.3, 0.3))
    assert bits(np.maximum(x, 0.0)) == bits(np.clip(x, 0.0, None))  # types.center_of_pressure


def test_norms_are_np_linalg_norm_bit_for_bit():
    rng = np.random.default_rng(1)
    for _ in range(200):
        v = rng.normal(size=3) * 10.0 ** rng.integers(-6, 6)
        assert bits(norm(v)) == bits(np.linalg.norm(v))
        x = rng.normal(size=(4, 3))
        assert bits(row_norms(x)) == bits(np.linalg.norm(x, axis=1, keepdims=True))
    assert np.isnan(norm(np.array([np.nan, 0.0, 1.0])))


def test_pinv_is_np_linalg_pinv_bit_for_bit():
    rng = np.random.default_rng(2)
    for k in range(300):
        n = rng.normal(size=(k % 4 + 1, 3))
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        a = (n[:, :, None] * n[:, None, :]).sum(axis=0)  # the PID's summed projections
        if k % 5 == 0:
            a = rng.normal(size=(3, 3))
        for rcond in (0.1, 1e-15):
            assert bits(pinv(a, rcond)) == bits(np.linalg.pinv(a, rcond=rcond))


def test_all_finite():
    assert all_finite(np.zeros((4, 3)))
    for bad in (np.nan, np.inf, -np.inf):
        a = np.zeros((4, 3, 3))
        a[2, 1, 0] = bad
        assert not all_finite(a)


def test_once_computes_once_per_instance():
    calls = []

    class Box:
        @once
        def value(self):
            calls.append(1)
            return len(calls)

    a, b = Box(), Box()
    assert (a.value, a.value, b.value) == (1, 1, 2)


def test_contact_set_pad_sums_only_reuse_their_own_reading():
    kin = HandKinematics()
    kin.update(grasp_q())
    frame = synthetic_frames(3)[2]
    wrist = WristState(0.0, np.array([0.0, 0.0, 0.2]), np.eye(3))
    cset = contacts_from_frame(frame, kin, wrist)
    for f, reading in frame.pads.items():
        total, cop = cset.pad_sums(f, reading)
        assert bits(total) == bits(reading.taxel_sum)
        assert bits(cop) == bits(reading.center_of_pressure())
        other = PadReading(f, reading.taxel_forces * 2.0, reading.taxel_positions)
        total2, _ = cset.pad_sums(f, other)  # another reading: computed afresh
        assert bits(total2) == bits(other.taxel_sum)


def test_robust_weight_summary_is_the_numpy_forms():
    """RobustEstimator._weighed (m~, settled) against its numpy form, over window sizes."""
    from tacdexgrasp.control.estimators import mean
    from tacdexgrasp.control.params import EstimatorParams, RobustParams
    from tacdexgrasp.control.robust_estimator import RobustEstimator

    rng = np.random.default_rng(9)
    for ww, settle, rise in ((10, 10, 3), (20, 10, 3), (5, 12, 2), (10, 4, 1)):
        est = RobustEstimator(EstimatorParams(weight_window=ww),
                              RobustParams(settle_window=settle, weight_rise_window=rise))
        init, tol = est.params.mass_init, est.robust.settle_tolerance
        for size in range(0, 30):
            samples = 0.2 + rng.normal(0.0, 0.004 * (size % 3), size)
            if size == 0:
                assert est._weighed(samples) == (init, False)
                continue
            mass = max(init, mean(samples[-ww:]), mean(samples[-rise:]))
            settled = False
            if size >= settle:
                last = samples[-settle:]
                average = mean(last)
                level = max(average, init)
                settled = float(np.abs(last - average).max()) <= tol * level
            assert est._weighed(samples) == (mass, settled)
