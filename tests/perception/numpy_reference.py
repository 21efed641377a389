"""numpy references of the compiled kernels in :mod:`perception.kernels` (the formulations they
replaced), for the tests that pin the kernels to them."""
import numpy as np


def peak_cells(logits: np.ndarray, cfg) -> tuple[np.ndarray, np.ndarray]:
    """Objectness logits ``[B, L]`` → the ``K`` best local peaks per view: flat cell indices
    ``[B, K]`` (int64) and their sigmoid scores ``[B, K]`` (0 where a view has fewer peaks).
    Ties keep the lower cell index first."""
    b, g = logits.shape[0], cfg.grid
    k = min(cfg.top_k, g * g)
    # 3 × 3 maximum of the logits (the sigmoid is monotone: same peaks, and it is then needed
    # only for the k kept), separably, on a -inf border (what max_pool2d's padding does)
    hp = np.full((b, g + 2, g + 2), -np.inf, np.float32)
    hp[:, 1:-1, 1:-1] = logits.reshape(b, g, g)
    logit = hp[:, 1:-1, 1:-1]
    rows = np.maximum(np.maximum(hp[:, :, :-2], hp[:, :, 1:-1]), hp[:, :, 2:])
    local_max = np.maximum(np.maximum(rows[:, :-2], rows[:, 1:-1]), rows[:, 2:])
    peaks = np.where(local_max == logit, logit, np.float32(-np.inf)).reshape(b, -1)
    idx = np.argsort(-peaks, axis=1, kind="stable")[:, :k]
    top = np.take_along_axis(peaks, idx, axis=1)
    with np.errstate(over="ignore"):
        scores = np.where(np.isfinite(top), 1.0 / (1.0 + np.exp(-top)), 0.0).astype(np.float32)
    return idx, scores


def suppress_duplicates(boxes: np.ndarray, scores: np.ndarray, max_iou: float, max_containment: float) -> np.ndarray:
    """Greedy NMS over each view's peaks (``boxes`` ``[B, K, 4]``, ``scores`` ``[B, K]``, sorted
    best first): a box whose IoU with a better kept box exceeds ``max_iou``, or that lies inside
    one by more than ``max_containment`` of its own area, gets score 0. A big subject often yields
    several heatmap peaks (a train's cars, a plane's wings); without this they are confident false
    positives. Returns the new scores (all views at once; the loop runs over the K ranks)."""
    x1, y1, x2, y2 = (boxes[..., i] for i in range(4))
    iw = np.clip(np.minimum(x2[:, :, None], x2[:, None]) - np.maximum(x1[:, :, None], x1[:, None]), 0, None)
    ih = np.clip(np.minimum(y2[:, :, None], y2[:, None]) - np.maximum(y1[:, :, None], y1[:, None]), 0, None)
    inter = iw * ih
    area = (x2 - x1) * (y2 - y1)
    # IoU > t and inside > c without the divisions: inter > t·union, inter > c·area of box j
    union = area[:, :, None] + area[:, None] - inter
    dup = (inter > max_iou * np.maximum(union, 1e-9)) | (inter > max_containment * np.maximum(area[:, None], 1e-9))
    k = scores.shape[1]
    dup &= np.triu(np.ones((k, k), bool), 1)                   # [b, i, j]: box i duplicates later box j
    keep = scores > 0
    for i in np.flatnonzero(dup.any(axis=(0, 2))):             # only ranks that duplicate anything
        # box i, if still kept, suppresses every later box it duplicates
        keep &= ~(keep[:, i:i + 1] & dup[:, i])
    return np.where(keep, scores, np.float32(0.0))


