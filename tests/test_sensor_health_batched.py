"""The sensor health's one-pass frame values (`frame_values`, `noise_sigmas`) against the
per-pad functions they replace (`pad_is_finite`, `_any`, `noise_sigma`): the same values,
bit for bit, and the same checks over a stream with faults."""

from __future__ import annotations

import numpy as np
import pytest

from tacdexgrasp.control import sensor_health as sh
from tacdexgrasp.control.sensor_health import (
    SensorHealth,
    frame_values,
    noise_sigma,
    noise_sigmas,
    pad_is_finite,
)
from tacdexgrasp.core.types import FINGERS, PadReading, TactileFrame

XY = np.stack(np.meshgrid(np.arange(10) * 1e-3, np.arange(10) * 1e-3, indexing="ij"), axis=-1)


def _bits(values) -> list[bytes]:
    return [np.float64(v).tobytes() for v in values]


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # the NaN and infinite cases, on purpose
@pytest.mark.parametrize("shape", [(10, 10, 3), (3, 3, 3), (1, 1, 1), (2, 1, 1), (5, 4, 3)])
def test_noise_sigmas_are_noise_sigma_of_each_pad(shape):
    rng = np.random.default_rng(sum(shape))
    for trial in range(60):
        k = 1 + trial % 4
        now = rng.normal(0.0, 10.0 ** rng.uniform(-4, 0), (k, *shape))
        before = rng.normal(0.0, 1e-3, (k, *shape))
        if trial % 5 == 0:  # exact zeros and signed zeros, repeated values
            now[..., 0] = 0.0
            before[..., 0] = -0.0
            now[..., -1] = before[..., -1] = 0.25
        if trial % 7 == 0:  # a non-finite difference: one by one, numpy's answer
            now[trial % k].flat[trial % now[0].size] = [np.nan, np.inf, -np.inf][trial % 3]
        expected = [noise_sigma(a, b) for a, b in zip(now, before, strict=True)]
        got = noise_sigmas(now, before)
        assert len(got) == k
        assert _bits(got) == _bits(expected)


def _reading(rng, finger, *, bad: str = "", zero: bool = False, positions=XY):
    taxels = rng.normal(0.0, 1e-3, (10, 10, 3))
    taxels[4:6, 4:6, 2] -= rng.uniform(0.0, 0.5)
    if zero:
        taxels[:] = 0.0
    normal = np.array([0.0, 0.0, 1.0])
    resultant = taxels.reshape(-1, 3).sum(axis=0) * 1.01 if rng.uniform() < 0.5 else None
    if bad == "taxel":
        taxels[rng.integers(10), rng.integers(10), rng.integers(3)] = rng.choice(
            [np.nan, np.inf, -np.inf])
    elif bad == "positions":
        positions = positions.copy()
        positions[1, 2, 0] = np.nan
    elif bad == "normal":
        normal = np.array([np.nan, 0.0, 1.0])
    elif bad == "resultant":
        resultant = np.array([0.0, np.inf, -1.0])
    elif bad == "overflow":  # finite taxels whose sum is not
        taxels[0, 0, 0] = taxels[0, 0, 1] = 1.7e308
    elif bad == "list_normal":  # not an array: numpy decides
        normal = [0.0, 0.0, 1.0]
    return PadReading(finger, taxels, positions, normal, resultant)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # the overflowing sums, on purpose
def test_frame_values_are_the_per_pad_checks():
    rng = np.random.default_rng(7)
    kinds = ["", "", "", "taxel", "positions", "normal", "resultant", "overflow", "list_normal"]
    for trial in range(300):
        shared = XY if trial % 3 else XY.copy()
        readings = [
            _reading(rng, f, bad=kinds[rng.integers(len(kinds))], zero=rng.uniform() < 0.1,
                     positions=shared if trial % 2 else XY.copy())
            for f in FINGERS if rng.uniform() < 0.85
        ]
        previous = [None if rng.uniform() < 0.15 else rng.normal(0.0, 1e-3, (10, 10, 3))
                    for _ in readings]
        values = frame_values(readings, previous)
        if not readings:
            assert not values.finite and not values.sigma
            continue
        for r, p in zip(readings, previous, strict=True):
            assert values.finite[r.finger] == pad_is_finite(r)
            assert values.nonzero[r.finger] == sh._any(r.taxel_forces)
            if p is None:
                assert r.finger not in values.sigma
            else:
                assert _bits([values.sigma[r.finger]]) == _bits([noise_sigma(r.taxel_forces, p)])


def test_frame_values_leave_mixed_grids_to_the_per_pad_checks():
    rng = np.random.default_rng(1)
    a = _reading(rng, "thumb")
    b = PadReading("index", rng.normal(0.0, 1e-3, (5, 5, 3)), XY[:5, :5])
    c = PadReading("middle", a.taxel_forces.astype(np.float32), XY)
    for readings in ([a, b], [a, c]):
        values = frame_values(readings, [None] * len(readings))
        assert not values.finite and not values.nonzero and not values.sigma


class _PerPad(SensorHealth):
    """The checks as they were: every value computed pad by pad."""

    def _frame_values(self, frame):
        return sh.FrameValues()


def _stream(seed: int, n: int = 160):
    """Frames with noise, presses, dropouts, a flatline, a NaN pad and a noise burst."""
    rng = np.random.default_rng(seed)
    for k in range(1, n + 1):
        pads = {}
        for i, f in enumerate(FINGERS):
            if rng.uniform() < 0.05:
                continue  # a dropout
            noise = 5e-3 if (f == "ring" and 100 < k < 130) else 1e-3
            taxels = rng.normal(0.0, noise, (10, 10, 3))
            taxels[4:6, 4:6, 2] -= 0.2 * (1 + i) * min(k / 40, 1.0)
            if f == "middle" and 60 < k < 70:
                taxels[:] = 0.0  # a flatline
            if f == "index" and k == 140:
                taxels[2, 2, 2] = np.nan
            pads[f] = PadReading(f, taxels, XY, np.array([0.0, 0.0, 1.0]))
        yield TactileFrame(k / 30, k, pads)


def test_the_health_checks_are_those_of_the_per_pad_checks():
    q = np.zeros(16)
    command = np.full(16, 0.2)
    closing = np.ones(16)
    for seed in range(3):
        fast, slow = SensorHealth(), _PerPad()
        for frame in _stream(seed):
            engaged = frame.sequence > 20
            a = fast.check(frame, frame.stamp + 1e-3, q, np.zeros(16), command, closing,
                           engaged=engaged)
            b = slow.check(frame, frame.stamp + 1e-3, q, np.zeros(16), command, closing,
                           engaged=engaged)
            assert (a.good, a.new, a.active, a.faulty, a.stale) == (
                b.good, b.new, b.active, b.faulty, b.stale)
            assert a.usable.pads.keys() == b.usable.pads.keys()
            assert all(a.usable.pads[f] is b.usable.pads[f] for f in a.usable.pads)
        assert [f.as_dict() for f in fast.faults] == [f.as_dict() for f in slow.faults]
        assert fast.faults, "the stream must show faults"
        assert fast.floors == slow.floors
        for f in FINGERS:
            assert list(fast._pads[f].recent) == list(slow._pads[f].recent)


def test_the_median_window_is_the_median_of_its_values():
    rng = np.random.default_rng(3)
    pool = [0.0, -0.0, 1e-3, 2e-3, 2e-3, np.nan, 5e-4, -1e-3]
    for trial in range(200):
        window = sh.MedianWindow()
        size = 1 + trial % 16
        for _ in range(60):
            value = float(rng.choice(pool)) if rng.uniform() < 0.5 else float(rng.normal(0, 1e-3))
            window.append(value)
            while len(window) > size:
                window.popleft()
            values = list(window)
            got, expected = window.median(), sh._median_list(values)
            assert np.float64(got).tobytes() == np.float64(expected).tobytes(), values
