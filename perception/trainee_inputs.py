"""What the trainee takes in: a scene's prepared views (:class:`ViewCache`) and the checks on a
frame and a box; :mod:`perception.trainee` re-exports these names."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch


@dataclass(frozen=True)
class ViewCache:
    """What the online layers need of a scene's views, made by :meth:`Trainee.prepare_views`.

    Its inputs depend only on the frames and the frozen layers, not on training: keep it for a
    scene and reuse it across episodes and ``reset()``. With "all_synced" it also holds each view's
    scored context output, which does depend on training; its ``stamps`` say which block made each
    row, and the trainee recomputes a row whose stamp is not the current block's before reading it.
    """

    owner_key: int
    """The token of the trainee that made it, unique in the process (never reused, unlike
    ``id()``): a cache from another trainee is refused."""
    features: torch.Tensor | None = None
    """With ``online_layers = "all"``: float32 ``[V, C, G, G]`` (channels-last in memory), the
    frozen backbone's output. None otherwise."""
    frozen: np.ndarray | None = None
    """With ``online_layers = "cells"``: float32 ``[V, L, C + 1]``, the frozen context block's
    per-cell output with a column of ones (the learner's layout, :func:`perception.cellhead.with_ones`;
    ≈ 15 MB for a scene's 180 views). With "all_synced": the same layout, the *scored* context
    block's output, filled per view when it is read after a sync (``stamps``). None with "all"."""
    cells: np.ndarray | None = None
    """With ``online_layers = "all_synced"``: float32 ``[V, L, C]``, the frozen backbone's output
    per cell (what the context block trains on). None otherwise."""
    stamps: np.ndarray | None = None
    """With "all_synced": int64 ``[V]``, the scored context block's version each view's ``frozen``
    row was computed with (−1: never). None otherwise."""

    @property
    def n_views(self) -> int:
        return int((self.features if self.frozen is None else self.frozen).shape[0])

    @property
    def inputs(self) -> np.ndarray:
        """The array :meth:`Trainee.adopt_views` takes to rebuild this cache in another process."""
        if self.cells is not None:
            return self.cells
        return self.frozen if self.frozen is not None else self.features.numpy()


def check_frame(frame: np.ndarray, size: int, name: str = "frame") -> None:
    if not isinstance(frame, np.ndarray):
        raise ValueError(f"{name} must be a numpy array, got {type(frame).__name__}")
    if frame.dtype != np.uint8:
        raise ValueError(f"{name} must be uint8 RGB, got dtype {frame.dtype}")
    if frame.shape[-3:] != (size, size, 3):
        raise ValueError(f"{name} must have shape [..., {size}, {size}, 3], got {frame.shape}")


def check_box(box, size: int) -> np.ndarray:
    """A box as float64 x1, y1, x2, y2 inside the ``size`` × ``size`` image, or ValueError."""
    b = np.asarray(box, dtype=np.float64) if box is not None else None
    if b is None or b.shape != (4,):
        raise ValueError(f"box must be 4 numbers x1, y1, x2, y2 in pixels, got {box!r}")
    if not np.isfinite(b).all():
        raise ValueError(f"box is not finite (NaN means 'no subject': nothing to train on): {b.tolist()}")
    if b[2] <= b[0] or b[3] <= b[1]:
        raise ValueError(f"box has zero or negative area (need x2 > x1 and y2 > y1): {b.tolist()}")
    if b[0] < 0 or b[1] < 0 or b[2] > size or b[3] > size:
        raise ValueError(f"box lies outside the {size}×{size} image: {b.tolist()}")
    return b


def stack_targets(per_view: list[tuple]) -> tuple:
    """One-view ``make_targets`` results → the batch's targets, equal to ``make_targets`` on all
    the views' boxes at once (same rows in the same order), without redoing the Gaussians."""
    if len(per_view) == 1:
        return per_view[0]
    heat, batch_idx, cell_idx, reg, n_obj, _ = zip(*per_view)
    return (torch.cat(heat), torch.cat([torch.full_like(c, i) for i, c in enumerate(cell_idx)]),
            torch.cat(cell_idx), torch.cat(reg), sum(n_obj), None)
