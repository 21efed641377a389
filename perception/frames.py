"""From a camera frame to the trainee's view, and boxes between the two (pure numpy).

The trainee, the tracker and the agent's state all work on square ``size × size`` views (84 × 84,
the size the environment renders and the base detector was trained on). A camera frame is wider
than tall; its vertical field of view is the disk's ``fov_deg`` (37.2°, the paper's square crop),
so the frame's centre square, ``height × height`` pixels, spans exactly the view's field of view.

:class:`FrameGeometry` maps one to the other:

* **the view** of a frame is its centre square brought down to ``size``. When ``height`` is an
  odd multiple ``m·size`` of the view size (the SITL camera's default 748 × 420 is ``m = 5``) the
  view takes the pixel at the centre of each ``m × m`` block: pixel ``(i, j)`` of the view is frame
  pixel ``(m·i + (m − 1)/2, x0 + m·j + (m − 1)/2)``, whose centre lies on exactly the ray of the
  environment's direct ``size`` render (``(i + ½)/size`` of the field of view). The trainee then
  sees in flight what it was built for, up to JPEG noise. Other heights fall back to OpenCV's
  area resize (an anti-aliased image, which the base detector never saw: measured, not assumed);
* **boxes** (pixel ``x1, y1, x2, y2``, edges) scale by ``size / height`` and shift by the
  crop's left edge ``x0 = (width − height) / 2``. A frame box reaching outside the centre square
  is clipped to it; one left with no area is ``None`` (the subject is outside the view).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class FrameGeometry:
    """The centre-square crop of a ``width × height`` frame, brought down to ``size × size``."""

    width_px: int
    height_px: int
    size: int = 84

    def __post_init__(self) -> None:
        for name in ("width_px", "height_px", "size"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"FrameGeometry.{name} must be a positive integer, got {value!r}")
        if self.width_px < self.height_px:
            raise ValueError(f"FrameGeometry: the frame must be at least as wide as tall, got "
                             f"{self.width_px}×{self.height_px}")
        if self.height_px < self.size:
            raise ValueError(f"FrameGeometry: frame height {self.height_px} is below the view size {self.size}")

    @property
    def x0_px(self) -> int:
        """Left edge of the centre square in the frame, pixels."""
        return (self.width_px - self.height_px) // 2

    @property
    def scale(self) -> float:
        """View pixels per frame pixel."""
        return self.size / self.height_px

    @property
    def decimation(self) -> int | None:
        """``m`` when the height is an odd multiple ``m·size`` (exact sample points), else None."""
        m, rest = divmod(self.height_px, self.size)
        return m if rest == 0 and m % 2 == 1 else None

    def view(self, frame: np.ndarray) -> np.ndarray:
        """The trainee's uint8 ``[size, size, 3]`` view of an RGB frame ``[height, width, 3]``."""
        frame = np.asarray(frame)
        if frame.shape != (self.height_px, self.width_px, 3) or frame.dtype != np.uint8:
            raise ValueError(f"frame must be uint8 [{self.height_px}, {self.width_px}, 3], got "
                             f"{frame.dtype} {list(frame.shape)}")
        square = frame[:, self.x0_px:self.x0_px + self.height_px]
        m = self.decimation
        if m is not None:
            half = (m - 1) // 2
            return np.ascontiguousarray(square[half::m, half::m])
        import cv2
        return cv2.resize(square, (self.size, self.size), interpolation=cv2.INTER_AREA)

    def box_to_view(self, box) -> np.ndarray | None:
        """A frame box as a view box (float32 ``[4]``), clipped to the view; None if nothing is left."""
        b = _finite_box(box)
        s = self.scale
        x1, x2 = (b[0] - self.x0_px) * s, (b[2] - self.x0_px) * s
        y1, y2 = b[1] * s, b[3] * s
        x1, x2 = min(max(x1, 0.0), self.size), min(max(x2, 0.0), self.size)
        y1, y2 = min(max(y1, 0.0), self.size), min(max(y2, 0.0), self.size)
        if x2 - x1 <= 0.0 or y2 - y1 <= 0.0:
            return None
        return np.array([x1, y1, x2, y2], np.float32)

    def box_to_frame(self, box) -> np.ndarray:
        """A view box in frame pixels (float64 ``[4]``)."""
        b = _finite_box(box)
        s = 1.0 / self.scale
        return np.array([b[0] * s + self.x0_px, b[1] * s, b[2] * s + self.x0_px, b[3] * s])


def _finite_box(box) -> np.ndarray:
    b = np.asarray(box, np.float64).reshape(-1)
    if b.shape != (4,) or not all(math.isfinite(v) for v in b):
        raise ValueError(f"a box must be four finite numbers x1, y1, x2, y2, got {box!r}")
    if not (b[2] > b[0] and b[3] > b[1]):
        raise ValueError(f"a box needs x1 < x2 and y1 < y2, got {b.tolist()}")
    return b
