"""Average precision at IoU 0.5 for one class over a set of views (paper §Reward: P_i).

The paper scores the trainee by the AP of its detector over the views of a scene. This module
computes that figure exactly as COCO's reference evaluator does (``pycocotools`` COCOeval with
``iouThrs=[0.5]``, area range "all", ``maxDets=[100]``, one category), but vectorised over all
views at once with numpy instead of a Python loop over images:

1. per view, keep the ``max_dets`` highest-scoring detections (ties keep their given order);
2. per view, walk its detections from the highest score down: the first one whose IoU with the
   view's ground-truth box is ≥ 0.5 is a true positive, every other detection a false positive
   (each view holds at most one ground-truth box: the subject; a view without one, NaN, only
   contributes false positives);
3. merge all views, sort by score (stable: ties in view order, then in per-view order, as
   COCOeval's merge sort does), accumulate precision and recall, make precision monotone from the
   right, and average it at the 101 recall thresholds 0, 0.01, ..., 1.

Boxes are pixels ``x1, y1, x2, y2``. Agreement with pycocotools to 1e-6 is tested on randomised
cases and on real detector outputs (tests/perception/test_metrics.py).
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from perception import kernels

IOU_THRESHOLD = 0.5
"""COCO's AP50 threshold; the paper's AP (it used SSD's VOC-style AP at 0.5)."""
MAX_DETS = 100
"""COCOeval's default largest maxDets: detections per view beyond the 100 best are ignored."""
RECALL_THRESHOLDS = np.linspace(0.0, 1.0, 101)
"""COCOeval's recThrs: precision is averaged at these 101 recall levels."""


def _check_boxes(name: str, boxes: np.ndarray, allow_nan: bool) -> np.ndarray:
    boxes = np.asarray(boxes, dtype=np.float64)
    if boxes.ndim != 2 or boxes.shape[1] != 4:
        raise ValueError(f"{name} must have shape [n, 4] (x1, y1, x2, y2), got {boxes.shape}")
    finite = np.isfinite(boxes)
    rows_nan = np.isnan(boxes).all(axis=1) if allow_nan else np.zeros(len(boxes), bool)
    bad = ~finite.all(axis=1) & ~rows_nan
    if bad.any():
        raise ValueError(f"{name} row {int(np.flatnonzero(bad)[0])} is not finite: "
                         f"{boxes[bad][0].tolist()} (use a whole row of NaN for 'no box')")
    ok = ~rows_nan
    inverted = ok & ((boxes[:, 2] < boxes[:, 0]) | (boxes[:, 3] < boxes[:, 1]))
    if inverted.any():
        raise ValueError(f"{name} row {int(np.flatnonzero(inverted)[0])} has x2 < x1 or y2 < y1: "
                         f"{boxes[inverted][0].tolist()}")
    return boxes


def _ground_truth(gt: np.ndarray, max_dets: int) -> tuple[np.ndarray, int]:
    """Which views have a ground-truth box, and how many; raises where AP is undefined."""
    if max_dets < 1:
        raise ValueError(f"max_dets must be at least 1, got {max_dets}")
    has_gt = ~np.isnan(gt).any(axis=1)
    n_gt = int(has_gt.sum())
    if n_gt == 0:
        raise ValueError("no view has a ground-truth box: AP is undefined")
    return has_gt, n_gt


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise IoU of two ``[n, 4]`` arrays of x1, y1, x2, y2 boxes (0 where the union is 0)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    iw = np.minimum(a[..., 2], b[..., 2]) - np.maximum(a[..., 0], b[..., 0])
    ih = np.minimum(a[..., 3], b[..., 3]) - np.maximum(a[..., 1], b[..., 1])
    inter = np.clip(iw, 0.0, None) * np.clip(ih, 0.0, None)
    area_a = (a[..., 2] - a[..., 0]) * (a[..., 3] - a[..., 1])
    area_b = (b[..., 2] - b[..., 0]) * (b[..., 3] - b[..., 1])
    union = area_a + area_b - inter
    with np.errstate(invalid="ignore", divide="ignore"):
        iou = np.where(union > 0.0, inter / union, 0.0)
    return iou


def average_precision_flat(boxes: np.ndarray, scores: np.ndarray, view_ids: np.ndarray,
                           gt_boxes: np.ndarray, max_dets: int = MAX_DETS) -> float:
    """AP@0.5 from detections given as flat arrays.

    ``boxes`` ``[D, 4]``, ``scores`` ``[D]`` and ``view_ids`` ``[D]`` (an index into ``gt_boxes``)
    list every detection of every view; within a view, detections keep their given order for ties.
    ``gt_boxes`` ``[V, 4]`` holds each view's subject box, or a row of NaN where it is not visible.
    Raises ``ValueError`` for malformed input and when no view has a ground-truth box (AP is then
    undefined; COCOeval reports -1).
    """
    gt = _check_boxes("gt_boxes", gt_boxes, allow_nan=True)
    boxes = _check_boxes("detection boxes", boxes, allow_nan=False)
    scores = np.asarray(scores, dtype=np.float64).reshape(-1)
    view_ids = np.asarray(view_ids).reshape(-1)
    if not (len(scores) == len(view_ids) == len(boxes)):
        raise ValueError(f"detections disagree in length: {len(boxes)} boxes, {len(scores)} scores, "
                         f"{len(view_ids)} view ids")
    if not np.isfinite(scores).all():
        raise ValueError("detection scores must be finite")
    if len(view_ids) and (not np.issubdtype(view_ids.dtype, np.integer)
                          or view_ids.min() < 0 or view_ids.max() >= len(gt)):
        raise ValueError(f"view ids must be integers in 0..{len(gt) - 1}")
    has_gt, n_gt = _ground_truth(gt, max_dets)
    if len(scores) == 0:
        return 0.0

    # Per view, by score descending; ties keep the given order (COCOeval's per-image mergesort).
    order = np.lexsort((np.arange(len(scores)), -scores, view_ids))
    v = view_ids[order]
    s = scores[order]
    first = np.r_[True, v[1:] != v[:-1]]
    start = np.flatnonzero(first)
    rank = np.arange(len(v)) - np.repeat(start, np.diff(np.r_[start, len(v)]))
    keep = rank < max_dets
    order, v, s = order[keep], v[keep], s[keep]

    # A detection matches if its view has a box and IoU >= 0.5; only the first match per view is a TP.
    iou = box_iou(boxes[order], np.nan_to_num(gt[v]))
    match = has_gt[v] & (iou >= IOU_THRESHOLD)
    tp = np.zeros(len(v), dtype=bool)
    if match.any():
        idx = np.flatnonzero(match)
        first_match = idx[np.r_[True, v[idx][1:] != v[idx][:-1]]]
        tp[first_match] = True

    return _ap_from_ranked(s, tp, n_gt)


def _ap_from_ranked(s: np.ndarray, tp: np.ndarray, n_gt: int) -> float:
    """Step 3: detections' scores ``s`` and true-positive flags ``tp`` in view order (then
    per-view order) → AP."""
    # Merge views: stable by score, so ties keep view order then per-view order.
    merged = np.argsort(-s, kind="mergesort")
    tp = tp[merged]
    tp_sum = np.cumsum(tp, dtype=np.float64)
    fp_sum = np.cumsum(~tp, dtype=np.float64)
    recall = tp_sum / n_gt
    precision = tp_sum / (tp_sum + fp_sum + np.spacing(1))
    precision = np.maximum.accumulate(precision[::-1])[::-1]
    inds = np.searchsorted(recall, RECALL_THRESHOLDS, side="left")
    q = np.zeros(len(RECALL_THRESHOLDS))
    valid = inds < len(precision)
    q[valid] = precision[inds[valid]]
    return float(q.mean())


def average_precision_dense(boxes: np.ndarray, scores: np.ndarray, gt_boxes: np.ndarray,
                            max_dets: int = MAX_DETS, presorted: bool = False) -> float:
    """AP@0.5 from detections in fixed-size slots, the detector's own layout: ``boxes``
    ``[V, K, 4]`` and ``scores`` ``[V, K]`` with a score of 0 for an empty slot (a detection needs
    a positive score), ``gt_boxes`` ``[V, 4]`` (NaN rows: not visible). Equal to
    :func:`average_precision_flat` on the non-empty slots in slot order, without its sorting by
    view. ``presorted``: the caller guarantees that each view's non-empty slots are already in
    descending score order (the detector's output is); the per-view sort is then skipped and
    the work done in one compiled loop (:func:`perception.kernels.average_precision_presorted`).
    Detections are compared in float64, as the flat form does."""
    boxes, scores = np.asarray(boxes), np.asarray(scores)
    if boxes.ndim != 3 or boxes.shape[2] != 4 or scores.shape != boxes.shape[:2]:
        raise ValueError(f"boxes must be [V, K, 4] and scores [V, K], got {boxes.shape} and {scores.shape}")
    gt = _check_boxes("gt_boxes", gt_boxes, allow_nan=True)
    if len(gt) != len(scores):
        raise ValueError(f"gt_boxes has {len(gt)} rows for {len(scores)} views of detections")
    if max_dets < 1:
        raise ValueError(f"max_dets must be at least 1, got {max_dets}")
    if presorted:        # the compiled loop (perception.kernels), same result as the code below
        q, status = kernels.average_precision_presorted(
            np.ascontiguousarray(boxes, dtype=np.float64), np.ascontiguousarray(scores, dtype=np.float64),
            gt, max_dets, IOU_THRESHOLD)
        if status:
            raise ValueError({1: "detection boxes and scores must be finite",
                              2: "a detection box has x2 < x1 or y2 < y1",
                              3: "no view has a ground-truth box: AP is undefined"}[status])
        return float(q.mean())
    boxes, scores = boxes.astype(np.float64), scores.astype(np.float64)
    if not np.isfinite(scores).all() or not np.isfinite(boxes).all():
        raise ValueError("detection boxes and scores must be finite")
    if ((boxes[..., 2] < boxes[..., 0]) | (boxes[..., 3] < boxes[..., 1]))[scores > 0].any():
        raise ValueError("a detection box has x2 < x1 or y2 < y1")
    has_gt, n_gt = _ground_truth(gt, max_dets)
    order = np.argsort(-scores, axis=1, kind="stable")       # per view, best first; ties in slot order
    scores = np.take_along_axis(scores, order, axis=1)
    boxes = np.take_along_axis(boxes, order[..., None], axis=1)
    valid = scores > 0.0
    valid &= np.cumsum(valid, axis=1) <= max_dets            # each view's max_dets best
    iou = box_iou(boxes, np.nan_to_num(gt)[:, None, :])
    match = valid & has_gt[:, None] & (iou >= IOU_THRESHOLD)
    tp = match & (np.cumsum(match, axis=1) == 1)             # the first match of each view
    if not valid.any():
        return 0.0
    return _ap_from_ranked(scores[valid], tp[valid], n_gt)


def average_precision(det_boxes: Sequence[np.ndarray], det_scores: Sequence[np.ndarray],
                      gt_boxes: np.ndarray, max_dets: int = MAX_DETS) -> float:
    """AP@0.5 for one class over views.

    ``det_boxes[i]`` ``[M_i, 4]`` and ``det_scores[i]`` ``[M_i]`` are view ``i``'s detections;
    ``gt_boxes`` ``[V, 4]`` the subject's box per view (a row of NaN where it is not visible).
    """
    if len(det_boxes) != len(det_scores):
        raise ValueError(f"{len(det_boxes)} views of boxes but {len(det_scores)} views of scores")
    gt = np.asarray(gt_boxes, dtype=np.float64)
    if gt.ndim != 2 or len(gt) != len(det_boxes):
        raise ValueError(f"gt_boxes must have shape [{len(det_boxes)}, 4] (one row per view), got {gt.shape}")
    counts = [len(np.asarray(s).reshape(-1)) for s in det_scores]
    view_ids = np.repeat(np.arange(len(counts)), counts)
    boxes = (np.concatenate([np.asarray(b, np.float64).reshape(-1, 4) for b in det_boxes])
             if det_boxes else np.zeros((0, 4)))
    scores = (np.concatenate([np.asarray(s, np.float64).reshape(-1) for s in det_scores])
              if det_scores else np.zeros(0))
    return average_precision_flat(boxes, scores, view_ids, gt, max_dets=max_dets)
