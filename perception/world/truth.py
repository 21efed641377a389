"""Ground truth from instance masks (pure numpy): boxes of visible pixels, visible fractions.

Definitions used everywhere in the project:

* a box is ``x1, y1, x2, y2`` in pixels, the pixel-edge bounds of the object's visible pixels:
  ``x1`` = leftmost column, ``x2`` = rightmost column + 1 (likewise rows), so ``x2 - x1`` is the
  width in pixels (COCO's ``w``);
* ``visible_px``: the object's pixels in the view (hidden parts and parts outside the image do not
  count);
* ``visible_frac``: ``visible_px`` over the pixels the object would cover in the same view with
  nothing in front of it (so it measures occlusion, not cropping by the image edge); 0 when the
  object would not be in the view at all;
* ``visible``: at least :func:`min_visible_px` pixels, ``max(floor_px, ceil(area_frac · N²))`` --
  by default 18 pixels of an 84×84 view (about a 4×4 block), the smallest a person can box.
  Boxes are NaN where not visible.
"""
from __future__ import annotations

import math

import numpy as np

MIN_VISIBLE_AREA_FRAC = 0.0025
"""Default fraction of the image a subject must cover to count as visible (ours)."""
MIN_VISIBLE_FLOOR_PX = 8
"""Default lower bound of the visible threshold for tiny images (ours)."""


def min_visible_px(size: int, area_frac: float = MIN_VISIBLE_AREA_FRAC, floor_px: int = MIN_VISIBLE_FLOOR_PX) -> int:
    """Pixels an object needs in a ``size × size`` view to count as visible (annotatable)."""
    if size < 1:
        raise ValueError(f"image size must be positive, got {size}")
    return max(int(floor_px), math.ceil(area_frac * size * size))


def instance_boxes(mask: np.ndarray, instance_id: int) -> tuple[np.ndarray, np.ndarray]:
    """Boxes and pixel counts of one instance in a stack of masks.

    ``mask``: int [V, H, W]; returns ``box`` float32 [V, 4] (NaN where the instance has no pixel)
    and ``count`` int32 [V].
    """
    mask = np.asarray(mask)
    if mask.ndim != 3:
        raise ValueError(f"masks must be [views, height, width], got shape {mask.shape}")
    hit = mask == instance_id
    rows, cols = hit.any(axis=2), hit.any(axis=1)
    count = hit.sum(axis=(1, 2), dtype=np.int64).astype(np.int32)
    h, w = mask.shape[1:]
    box = np.stack([cols.argmax(axis=1), rows.argmax(axis=1),
                    w - cols[:, ::-1].argmax(axis=1), h - rows[:, ::-1].argmax(axis=1)], axis=1).astype(np.float32)
    box[count == 0] = np.nan
    return box, count


def visibility(mask: np.ndarray, unoccluded_px: np.ndarray, instance_id: int, min_px: int):
    """Box (NaN where not visible), ``visible``, ``visible_frac`` and ``visible_px`` of an instance.

    ``unoccluded_px`` [V]: its pixel count in each view rendered with nothing else in the scene.
    """
    box, count = instance_boxes(mask, instance_id)
    unoccluded = np.asarray(unoccluded_px, dtype=np.int64)
    if unoccluded.shape != count.shape:
        raise ValueError(f"unoccluded_px has shape {unoccluded.shape}, expected {count.shape}")
    if np.any(count > unoccluded):
        raise ValueError("an instance has more visible pixels than it covers unoccluded: masks disagree")
    frac = np.where(unoccluded > 0, count / np.maximum(unoccluded, 1), 0.0).astype(np.float32)
    visible = count >= min_px
    box[~visible] = np.nan
    return box, visible, frac, count
