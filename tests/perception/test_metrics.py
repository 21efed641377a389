"""AP@0.5 (perception.metrics) against pycocotools COCOeval, the reference implementation."""
from __future__ import annotations

import numpy as np
import pytest

from perception.metrics import average_precision, average_precision_dense, average_precision_flat, box_iou
from tests.perception.coco_reference import coco_ap50


def _random_case(rng: np.random.Generator):
    n_views = int(rng.integers(1, 40))
    centre = rng.uniform(10, 74, size=(n_views, 2))
    size = rng.uniform(3, 30, size=(n_views, 2))
    gt = np.concatenate([centre - size / 2, centre + size / 2], axis=1)
    gt[rng.random(n_views) < 0.2] = np.nan
    if np.isnan(gt).all():
        gt[0] = [10, 10, 20, 20]
    boxes, scores = [], []
    quantise = rng.random() < 0.3  # ties in scores, within and across views
    for v in range(n_views):
        m = int(rng.integers(0, 15))
        ref = gt[v] if not np.isnan(gt[v]).any() else np.array([30.0, 30.0, 45.0, 45.0])
        jitter = rng.normal(0, rng.uniform(0.5, 6.0), size=(m, 4))
        b = ref[None] + jitter
        far = rng.random(m) < 0.3
        b[far] = rng.uniform(0, 60, size=(far.sum(), 1)) + np.array([0, 0, 8, 8])[None]
        b = np.concatenate([np.minimum(b[:, :2], b[:, 2:]), np.maximum(b[:, :2], b[:, 2:]) + 0.5], 1)
        s = rng.random(m)
        if quantise:
            s = np.round(s * 4) / 4
        boxes.append(b.astype(np.float32))
        scores.append(s.astype(np.float32))
    return boxes, scores, gt.astype(np.float32)


@pytest.mark.parametrize("seed", range(120))
def test_ap_matches_cocoeval_on_random_cases(seed):
    boxes, scores, gt = _random_case(np.random.default_rng(seed))
    ours = average_precision(boxes, scores, gt)
    ref = coco_ap50(boxes, scores, gt)
    assert ours == pytest.approx(ref, abs=1e-6)


def test_ap_keeps_only_100_best_per_view_like_cocoeval():
    rng = np.random.default_rng(7)
    gt = np.array([[20, 20, 40, 40], [50, 50, 60, 70]], np.float32)
    # 150 false positives in view 0 with high scores, the true positive ranked 120th.
    fp = np.tile(np.array([[0, 0, 5, 5]], np.float32), (150, 1))
    boxes = [np.concatenate([fp[:119], gt[:1], fp[119:]]), gt[1:]]
    scores = [np.concatenate([rng.uniform(0.5, 1.0, 119), [0.4], rng.uniform(0.0, 0.3, 31)]),
              np.array([0.9])]
    ours = average_precision(boxes, scores, gt)
    assert ours == pytest.approx(coco_ap50(boxes, scores, gt), abs=1e-6)
    assert ours < 0.6  # the hidden true positive must not count


def test_perfect_and_empty_detections():
    gt = np.array([[10, 10, 20, 20], [np.nan] * 4, [30, 30, 50, 40]], np.float32)
    perfect = [gt[:1], np.zeros((0, 4)), gt[2:]]
    assert average_precision(perfect, [np.ones(1), np.zeros(0), np.ones(1)], gt) == pytest.approx(1.0)
    none = [np.zeros((0, 4))] * 3
    assert average_precision(none, [np.zeros(0)] * 3, gt) == 0.0
    # a confident detection in the view without a subject ranks first and halves precision there
    fp_first = [gt[:1], np.array([[1, 1, 9, 9]]), gt[2:]]
    ap = average_precision(fp_first, [np.array([0.5]), np.array([0.9]), np.array([0.4])], gt)
    assert ap == pytest.approx(coco_ap50(fp_first, [[0.5], [0.9], [0.4]], gt), abs=1e-6)
    assert 0.5 < ap < 1.0


def test_flat_form_equals_per_view_form():
    boxes, scores, gt = _random_case(np.random.default_rng(99))
    ids = np.repeat(np.arange(len(boxes)), [len(s) for s in scores])
    flat = average_precision_flat(np.concatenate(boxes), np.concatenate(scores), ids, gt)
    assert flat == average_precision(boxes, scores, gt)


@pytest.mark.parametrize("seed", range(40))
def test_dense_form_equals_cocoeval_with_empty_slots_anywhere(seed):
    """The detector's layout: K slots per view, score 0 = empty, slots in any order."""
    rng = np.random.default_rng(1000 + seed)
    boxes, scores, gt = _random_case(rng)
    boxes = [b[s > 0] for b, s in zip(boxes, scores)]       # a score of 0 means "empty" here
    scores = [s[s > 0] for s in scores]
    k = max(len(s) for s in scores) + 3
    dense_b = np.zeros((len(gt), k, 4), np.float32)
    dense_s = np.zeros((len(gt), k), np.float32)
    for v, (b, s) in enumerate(zip(boxes, scores)):
        slots = np.sort(rng.choice(k, len(s), replace=False))   # keeps the given order for ties
        dense_b[v, slots], dense_s[v, slots] = b, s
    ours = average_precision_dense(dense_b, dense_s, gt)
    assert ours == pytest.approx(coco_ap50(boxes, scores, gt), abs=1e-6)
    # the same slots sorted best first per view (as the detector gives them): no per-view sort needed
    order = np.argsort(-dense_s, axis=1, kind="stable")
    sorted_b = np.take_along_axis(dense_b, order[..., None], axis=1)
    assert average_precision_dense(sorted_b, np.take_along_axis(dense_s, order, axis=1), gt, presorted=True) == ours
    assert ours == pytest.approx(average_precision(boxes, scores, gt), abs=1e-12)


def test_dense_form_refuses_bad_input():
    gt = np.array([[10, 10, 20, 20]], np.float32)
    with pytest.raises(ValueError, match=r"\[V, K, 4\]"):
        average_precision_dense(np.zeros((1, 4)), np.ones(1), gt)
    with pytest.raises(ValueError, match="rows for"):
        average_precision_dense(np.zeros((2, 1, 4)), np.ones((2, 1)), gt)
    with pytest.raises(ValueError, match="finite"):
        average_precision_dense(np.full((1, 1, 4), np.nan), np.ones((1, 1)), gt)
    with pytest.raises(ValueError, match="x2 < x1"):
        average_precision_dense(np.array([[[5, 5, 1, 9]]]), np.ones((1, 1)), gt)
    with pytest.raises(ValueError, match="no view has a ground-truth box"):
        average_precision_dense(np.zeros((1, 1, 4)), np.zeros((1, 1)), np.full((1, 4), np.nan))
    assert average_precision_dense(np.zeros((1, 2, 4)), np.zeros((1, 2)), gt) == 0.0


def test_bad_inputs_raise_naming_the_problem():
    gt = np.array([[10, 10, 20, 20]], np.float32)
    with pytest.raises(ValueError, match="no view has a ground-truth box"):
        average_precision([np.zeros((0, 4))], [np.zeros(0)], np.full((1, 4), np.nan))
    with pytest.raises(ValueError, match="not finite"):
        average_precision([np.array([[1, np.nan, 3, 4]])], [np.ones(1)], gt)
    with pytest.raises(ValueError, match="x2 < x1"):
        average_precision([np.array([[5, 5, 1, 9]])], [np.ones(1)], gt)
    with pytest.raises(ValueError, match="scores must be finite"):
        average_precision([np.array([[1, 1, 3, 4]])], [np.array([np.inf])], gt)
    with pytest.raises(ValueError, match="shape"):
        average_precision([np.zeros((0, 4))] * 2, [np.zeros(0)] * 2, gt)
    with pytest.raises(ValueError, match="view ids"):
        average_precision_flat(np.zeros((1, 4)), np.ones(1), np.array([3]), gt)


def test_box_iou():
    a = np.array([[0, 0, 10, 10], [0, 0, 10, 10], [0, 0, 0, 0]], float)
    b = np.array([[5, 0, 15, 10], [20, 20, 30, 30], [0, 0, 0, 0]], float)
    np.testing.assert_allclose(box_iou(a, b), [50 / 150, 0.0, 0.0])


def test_ap_matches_cocoeval_on_real_detector_outputs(scene):
    """The shipped base model and the same model after a few rounds, on a rendered scene."""
    from perception.trainee import Trainee
    t = Trainee()
    cache = t.prepare_views(scene.rgb)
    rng = np.random.default_rng(3)
    cases = 0
    for rounds in (0, 5, 20):
        while t.rounds < rounds:
            v = int(rng.choice(np.flatnonzero(scene.visible)))
            t.train_round_cached(cache, v, scene.box[v])
        for n_views in (180, 30, 30):
            views = np.sort(rng.choice(180, n_views, replace=False)) if n_views < 180 else np.arange(180)
            dets = t.detect_cached(cache, views)
            gt = scene.box[views]
            ours = t.average_precision_cached(cache, views, gt)
            assert ours == pytest.approx(coco_ap50([d[0] for d in dets], [d[1] for d in dets], gt), abs=1e-6)
            assert ours == average_precision([d[0] for d in dets], [d[1] for d in dets], gt)
            cases += 1
    assert cases == 9
