"""Contact sheets: a scene's disk views on one image, boxes drawn, so a person sees it at a glance.

Layout: one row per orbit (inner at the top), one column per angle index (α = 0° at the left),
a title line and row/column labels. The subject's visible box is drawn in white, the confusors'
in magenta; a view where the subject is not visible gets a red corner mark.
"""
from __future__ import annotations

import cv2
import numpy as np

from perception.world.render import DiskViews

SUBJECT_RGB = (255, 255, 255)
CONFUSOR_RGB = (255, 0, 255)
HIDDEN_RGB = (255, 40, 40)
_FONT = cv2.FONT_HERSHEY_SIMPLEX


def _rect(img: np.ndarray, box: np.ndarray, colour, x0: int, y0: int, scale: float) -> None:
    if not np.all(np.isfinite(box)):
        return
    x1, y1, x2, y2 = box * scale
    cv2.rectangle(img, (x0 + int(x1), y0 + int(y1)), (x0 + max(int(x1), int(np.ceil(x2)) - 1),
                                                       y0 + max(int(y1), int(np.ceil(y2)) - 1)), colour, 1)


def contact_sheet(views: DiskViews, angles=None, tile_px: int | None = None, labels: bool = True) -> np.ndarray:
    """An RGB uint8 image of the views of ``views`` (all angles, or the angle indices ``angles``).

    ``tile_px`` resizes each view (default: its own size).
    """
    disk = views.scene.disk
    angles = list(range(disk.n_angles)) if angles is None else [int(j) for j in angles]
    if not angles or any(not 0 <= j < disk.n_angles for j in angles):
        raise ValueError(f"angle indices must be in 0..{disk.n_angles - 1}, got {angles!r}")
    n = views.size
    t = n if tile_px is None else int(tile_px)
    if t < 8:
        raise ValueError(f"tile_px must be at least 8, got {t}")
    scale = t / n
    left, top = (56, 30) if labels else (0, 0)
    img = np.full((top + disk.n_orbits * t, left + len(angles) * t, 3), 24, np.uint8)
    for k in range(disk.n_orbits):
        y0 = top + k * t
        for c, j in enumerate(angles):
            x0 = left + c * t
            tile = views.rgb[k, j]
            if t != n:
                tile = cv2.resize(tile, (t, t), interpolation=cv2.INTER_AREA)
            img[y0:y0 + t, x0:x0 + t] = tile
            for b in views.confusor_box[k, j]:
                _rect(img, b, CONFUSOR_RGB, x0, y0, scale)
            if views.visible[k, j]:
                _rect(img, views.box[k, j], SUBJECT_RGB, x0, y0, scale)
            else:
                cv2.rectangle(img, (x0, y0), (x0 + 3, y0 + 3), HIDDEN_RGB, -1)
        if labels:
            cv2.putText(img, f"r={disk.radius_m(k):.1f}", (2, y0 + t // 2 + 4), _FONT, 0.35, (230, 230, 230), 1,
                        cv2.LINE_AA)
    if labels:
        s = views.scene
        title = (f"seed {s.seed}: {s.subject.type}, {len(s.obstructions)} obstructions, "
                 f"visible in {int(views.visible.sum())}/{views.visible.size} views")
        cv2.putText(img, title, (2, 12), _FONT, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
        step = max(1, len(angles) // 10)
        for c in range(0, len(angles), step):
            cv2.putText(img, f"{disk.alpha_deg(angles[c]):.0f}", (left + c * t + 2, top - 4), _FONT, 0.33,
                        (200, 200, 200), 1, cv2.LINE_AA)
    return img


def encode_png(rgb: np.ndarray, colours: int | None = None) -> bytes:
    """PNG bytes of an RGB image; ``colours`` (2..256) stores it with a palette (much smaller)."""
    if colours is None:
        ok, buf = cv2.imencode(".png", np.ascontiguousarray(rgb[..., ::-1]), [cv2.IMWRITE_PNG_COMPRESSION, 9])
        if not ok:
            raise ValueError("OpenCV could not encode the image as PNG")
        return buf.tobytes()
    if not 2 <= colours <= 256:
        raise ValueError(f"palette size must be in 2..256, got {colours}")
    import io

    from PIL import Image
    out = io.BytesIO()
    Image.fromarray(rgb).quantize(colours, method=Image.Quantize.MEDIANCUT).save(out, format="PNG", optimize=True)
    return out.getvalue()
