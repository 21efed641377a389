"""A picture of a mission log: one camera frame with the boxes logged over it (``/camera/annotations``).

``draw_frame(log, png)`` takes the last annotated frame whose subject has a truth box (else the
last annotated frame) and draws what the log holds for it, with Foxglove's colours: ground truth,
the tracked box and the detections with their confidence, and the frame's centre square (the
trainee's view, ``perception.frames``). It reads the log with ``logs.reader``.
"""
from __future__ import annotations

import base64
from pathlib import Path

import numpy as np

from logs.files import atomic_write
from logs.reader import LogError, read_log


def _colour_bgr(c: dict) -> tuple[int, int, int]:
    return tuple(int(round(255 * c[k])) for k in ("b", "g", "r"))


def draw_frame(log_path: str | Path, png_path: str | Path, scale: int = 2) -> Path:
    """Write one annotated frame of the log as PNG (``scale``× for legibility); returns the path."""
    import cv2

    contents = read_log(log_path, topics=("/camera/image", "/camera/annotations"))
    annotations = contents.messages.get("/camera/annotations", [])
    images = {t: m for t, m in contents.messages.get("/camera/image", [])}
    chosen = None
    for t, ann in reversed(annotations):
        if t in images and (chosen is None or any(x["text"] == "truth" for x in ann["texts"])):
            chosen = (t, ann)
            if any(x["text"] == "truth" for x in ann["texts"]):
                break
    if chosen is None:
        raise LogError(f"{log_path}: no /camera/annotations message with its /camera/image frame")
    t, ann = chosen
    jpeg = np.frombuffer(base64.b64decode(images[t]["data"]), np.uint8)
    img = cv2.imdecode(jpeg, cv2.IMREAD_COLOR)
    img = cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    h, w = img.shape[:2]
    x0 = (w - h) // 2                  # the centre square: what the trainee sees (perception.frames)
    cv2.rectangle(img, (x0, 0), (x0 + h - 1, h - 1), (160, 160, 160), 1)
    cv2.putText(img, "trainee view", (x0 + 4, h - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (160, 160, 160), 1, cv2.LINE_AA)
    labelled: list[tuple[int, int]] = []
    for points, text in zip(ann["points"], ann["texts"]):
        xs = [p["x"] * scale for p in points["points"]]
        ys = [p["y"] * scale for p in points["points"]]
        colour = _colour_bgr(points["outline_color"])
        cv2.rectangle(img, (int(round(min(xs))), int(round(min(ys)))), (int(round(max(xs))), int(round(max(ys)))),
                      colour, 2)
        at = [int(round(min(xs))), max(12, int(round(min(ys))) - 4)]
        while any(abs(at[0] - a) < 60 and abs(at[1] - b) < 14 for a, b in labelled):
            at[1] += 16                    # keep labels of boxes that start together apart
        labelled.append(tuple(at))
        cv2.putText(img, text["text"], tuple(at), cv2.FONT_HERSHEY_SIMPLEX, 0.5, colour, 1, cv2.LINE_AA)
    cv2.putText(img, f"t = {t / 1e9:.1f} s", (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 1, cv2.LINE_AA)
    ok, png = cv2.imencode(".png", img)
    if not ok:
        raise RuntimeError("OpenCV could not encode the PNG")
    return atomic_write(png_path, lambda f: f.write(png.tobytes()))
