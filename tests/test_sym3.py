"""The closed-form pseudo-inverse of a symmetric PSD 3 x 3 matrix against np.linalg.pinv."""

import numpy as np
import pytest

from tacdexgrasp.control.force_pid import NET_FORCE_RCOND as RCOND  # the cutoff in use
from tacdexgrasp.control.sym3 import eigenvalues_psd3, pinv_psd3


def _projections(rng, m: int, spread: float) -> np.ndarray:
    """sum n n^T of m unit normals around one axis (spread 0: parallel, a pinch)."""
    n = np.array([0.0, 0.0, 1.0]) + spread * rng.normal(size=(m, 3))
    n[rng.random(m) < 0.5] *= -1.0
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return (n[:, :, None] * n[:, None, :]).sum(axis=0)


def test_eigenvalues_match_numpy():
    """Within 1e-7 of the largest (the arccosine's error near a double eigenvalue, which
    the pinv's MARGIN covers); the largest itself within 1e-13 when the others are below
    it by a tenth (the one-kept case, whose v v^T / l1 uses it)."""
    rng = np.random.default_rng(3)
    for _ in range(500):
        a = _projections(rng, int(rng.integers(1, 6)), rng.uniform(0.0, 2.0))
        want = np.sort(np.linalg.eigvalsh(a))[::-1]
        got = eigenvalues_psd3(a.tolist())
        assert np.allclose(got, want, rtol=0.0, atol=1e-7 * want[0])
        if want[1] < 0.1 * want[0]:
            assert abs(got[0] - want[0]) <= 1e-13 * want[0]


@pytest.mark.parametrize("rcond", [0.1, RCOND])
@pytest.mark.parametrize("seed", range(4))
def test_pinv_matches_numpy_within_1e_12(seed, rcond):
    """Over contact sets from a pinch to a spread grasp: every closed-form answer is within
    1e-12 / lambda_1 of numpy's per entry (measured: 7e-14), and both closed-form cases
    are exercised."""
    rng = np.random.default_rng(seed)
    cases = {"full": 0, "one": 0, "svd": 0}
    for _ in range(1000):
        a = _projections(rng, int(rng.integers(1, 6)), rng.uniform(0.0, 2.5))
        want = np.linalg.pinv(a, rcond=rcond)
        got = pinv_psd3(a, rcond)
        s = np.linalg.svd(a, compute_uv=False)
        kept = int(np.sum(s > rcond * s[0]))
        if got is None:
            cases["svd"] += 1
            assert kept == 2 or np.min(np.abs(s[1:] / s[0] - rcond)) < 1e-8
            continue
        cases["full" if kept == 3 else "one"] += 1
        assert kept in (1, 3)
        assert np.max(np.abs(got - want)) <= 1e-12 / s[0]
    assert cases["full"] > 50 and cases["one"] > 50


def test_pinv_of_identity_and_rank_one():
    assert np.array_equal(pinv_psd3(np.eye(3) * 2.0, RCOND), np.eye(3) / 2.0)
    n = np.array([0.6, 0.0, 0.8])
    got = pinv_psd3(3.0 * np.outer(n, n), RCOND)
    assert np.allclose(got, np.outer(n, n) / 3.0, atol=1e-15)
    assert pinv_psd3(np.zeros((3, 3)), RCOND) is None  # nothing to invert: the SVD's zeros
