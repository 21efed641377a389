"""The agent's observation (paper §State Representation; DESIGN.md §5).

``view`` is an 84×84×5 uint8 matrix:

======  ====================================================================================
ch.     content
======  ====================================================================================
0–2     the RGB view at the drone's grid point
3       the current ground-truth or tracked box, filled with 255 (all zeros when not tracking)
4       the detector's boxes with confidence ≥ 0.3, filled with ``255·c``, drawn lowest
        confidence first so that more confident boxes cover less confident ones
======  ====================================================================================

``position`` is ``[α/360, r/r_max]`` as float32.
Boxes are pixel ``x1, y1, x2, y2`` in the view's own pixel grid, with ``x2, y2`` exclusive edges
rounded to the nearest pixel boundary; boxes are clipped to the image.
"""
from __future__ import annotations

import numpy as np

DETECTION_THRESHOLD = 0.3
"""Detections below this confidence are not drawn (paper: the SSD output threshold, 0.3)."""


def _fill(channel: np.ndarray, box, value: int) -> None:
    h, w = channel.shape
    x1, y1, x2, y2 = (int(round(float(v))) for v in box)
    x1, x2 = max(0, min(w, x1)), max(0, min(w, x2))
    y1, y2 = max(0, min(h, y1)), max(0, min(h, y2))
    if x2 > x1 and y2 > y1:
        channel[y1:y2, x1:x2] = value


def draw_state(rgb: np.ndarray, track_box, det_boxes: np.ndarray, det_scores: np.ndarray,
               threshold: float = DETECTION_THRESHOLD, out: np.ndarray | None = None) -> np.ndarray:
    """The 5-channel state matrix for one view.

    ``rgb`` is uint8 [H, W, 3]; ``track_box`` a box or None; ``det_boxes`` float [M, 4] with
    ``det_scores`` [M]. ``out`` (uint8 [H, W, 5]) is reused when given.
    """
    h, w, _ = rgb.shape
    if out is None:
        out = np.empty((h, w, 5), np.uint8)
    out[..., :3] = rgb
    out[..., 3:] = 0
    if track_box is not None:
        _fill(out[..., 3], track_box, 255)
    scores = np.asarray(det_scores, np.float64)
    keep = np.flatnonzero(scores >= threshold)
    for i in keep[np.argsort(scores[keep], kind="stable")]:
        _fill(out[..., 4], det_boxes[i], int(round(255.0 * min(scores[i], 1.0))))
    return out


def position_vector(alpha_deg: float, r_m: float, r_max_m: float) -> np.ndarray:
    """``[α/360, r/r_max]`` as float32 (paper §State Representation)."""
    return np.array([(alpha_deg % 360.0) / 360.0, r_m / r_max_m], np.float32)
