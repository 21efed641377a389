"""The compiled kernels against the numpy formulations they replaced (tests/perception/numpy_reference.py).

Peaks and duplicate suppression must agree exactly, ties and NaN included; the AP kernel is pinned
to pycocotools and to the numpy form in test_metrics.py; the loss gradient and Adam kernels are
checked against torch's autograd and optimiser in test_cellhead.py and here against the plain
numpy arithmetic.
"""
from __future__ import annotations

import numpy as np
import pytest

from perception import kernels
from perception.detector import DetectorConfig, peak_cells, suppress_duplicates
from tests.perception import numpy_reference as ref

CFG = DetectorConfig()


def _logits(rng, kind):
    lg = rng.normal(-3.0, 2.0, (17, 441)).astype(np.float32)
    if kind == "plateaus":                       # exact ties: whole rows and blocks equal
        lg[2] = 0.0
        lg[5, 100:160] = 1.5
        lg = np.round(lg)
    elif kind == "nan":
        lg[rng.random(lg.shape) < 0.02] = np.nan
    elif kind == "few_peaks":                    # a smooth bump: one peak, the rest padding
        yy, xx = np.mgrid[0:21, 0:21]
        lg[:] = (-((yy - 7.3) ** 2 + (xx - 12.1) ** 2) / 30.0).astype(np.float32).reshape(-1)
    return lg


@pytest.mark.parametrize("kind", ["random", "plateaus", "nan", "few_peaks"])
@pytest.mark.parametrize("seed", range(5))
def test_peaks_equal_the_numpy_formulation(kind, seed):
    lg = _logits(np.random.default_rng(seed), kind)
    idx, scores = peak_cells(lg, CFG)
    idx_ref, scores_ref = ref.peak_cells(lg, CFG)
    np.testing.assert_array_equal(idx, idx_ref)
    np.testing.assert_array_equal(scores, scores_ref)


@pytest.mark.parametrize("seed", range(30))
def test_duplicate_suppression_equals_the_numpy_formulation(seed):
    rng = np.random.default_rng(seed)
    b, k = int(rng.integers(1, 40)), 10
    centre, size = rng.uniform(0, 84, (b, k, 2)), rng.uniform(0, 40, (b, k, 2))
    if seed % 3 == 0:                            # boxes on a coarse lattice: exact duplicates and nestings
        centre, size = np.round(centre / 8) * 8, np.round(size / 8) * 8
    boxes = np.clip(np.concatenate([centre - size / 2, centre + size / 2], 2), 0, 84).astype(np.float32)
    scores = np.sort(rng.random((b, k)).astype(np.float32) * (rng.random((b, k)) > 0.1), axis=1)[:, ::-1].copy()
    np.testing.assert_array_equal(suppress_duplicates(boxes, scores, 0.5, 0.8),
                                  ref.suppress_duplicates(boxes, scores, 0.5, 0.8))


def test_focal_loss_gradient_matches_plain_numpy():
    rng = np.random.default_rng(7)
    logit = rng.normal(-2, 3, 2000).astype(np.float32)
    heat = np.clip(rng.random(2000) ** 4, 0, 1).astype(np.float32)
    heat[::97] = 1.0
    weight = (rng.random(2000) > 0.1).astype(np.float32)
    loss, grad = kernels.focal_loss_grad(logit, heat, weight, 3.0)
    x = logit.astype(np.float64)
    p = 1 / (1 + np.exp(-x))
    pos = heat >= 1
    w = (1 - heat) ** 4 * weight
    expect_loss = -(np.where(pos, (1 - p) ** 2 * np.log(p), w * p * p * np.log1p(-p))).sum() / 3
    expect_grad = np.where(pos, -(1 - p) ** 2 * ((1 - p) - 2 * p * np.log(p)),
                           w * (p ** 3 - 2 * p * p * (1 - p) * np.log1p(-p))) / 3
    assert loss == pytest.approx(expect_loss, rel=1e-5)
    np.testing.assert_allclose(grad, expect_grad, rtol=1e-4, atol=1e-7)


def test_adam_update_matches_plain_numpy_in_float32():
    rng = np.random.default_rng(8)
    p, m, v = (rng.normal(0, 1, 300).astype(np.float32) for _ in range(3))
    v = np.abs(v)
    g = rng.normal(0, 1, 300).astype(np.float32)
    p2, m2, v2 = p.copy(), m.copy(), v.copy()
    kernels.adam_update(p, g, m, v, 0.01, 0.05, 0.9, 1 - 0.9, 0.999, 1 - 0.999, 1e-8)
    m2 = m2 * np.float32(0.9) + np.float32(1 - 0.9) * g
    v2 = v2 * np.float32(0.999) + np.float32(1 - 0.999) * g * g
    p2 -= np.float32(0.01) * m2 / (np.sqrt(v2) / np.float32(0.05) + np.float32(1e-8))
    np.testing.assert_array_equal(m, m2)
    np.testing.assert_array_equal(v, v2)
    np.testing.assert_allclose(p, p2, rtol=0, atol=1e-7)
