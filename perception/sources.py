"""Frame sources for a real camera, through OpenCV: a V4L2 device, a GStreamer pipeline, a video file.

    with VideoSource.open(device="/dev/video0") as src:      # or gstreamer="...", or file="x.avi"
        rgb = src.read()                                      # uint8 [H, W, 3], or None at the end

A Jetson's CSI camera needs a GStreamer pipeline string (``nvarguscamerasrc ! ... ! appsink``),
which OpenCV opens with ``cv2.CAP_GSTREAMER`` when it was built with GStreamer (the pip wheel is
not: use a system OpenCV there). A source that cannot be opened, or whose first frame cannot be
read, raises :class:`SourceError` naming it and what to check; a file that ends returns None.
"""
from __future__ import annotations

import os
from dataclasses import dataclass

import cv2
import numpy as np


class SourceError(ValueError):
    """A camera source that cannot be opened or read; the message names it."""


@dataclass
class VideoSource:
    capture: cv2.VideoCapture
    name: str
    is_file: bool
    fps: float

    @classmethod
    def open(cls, *, device: str | None = None, gstreamer: str | None = None, file: str | None = None) -> "VideoSource":
        given = [x for x in (device, gstreamer, file) if x is not None]
        if len(given) != 1:
            raise SourceError("give exactly one camera source: a device, a GStreamer pipeline or a video file")
        if file is not None:
            if not os.path.isfile(file):
                raise SourceError(f"video file {file!r} does not exist")
            cap, name = cv2.VideoCapture(file), f"video file {file!r}"
        elif device is not None:
            if not os.path.exists(device):
                raise SourceError(f"camera device {device!r} does not exist (is the camera plugged in? ls /dev/video*)")
            cap, name = cv2.VideoCapture(device, cv2.CAP_V4L2), f"camera device {device!r}"
        else:
            cap, name = cv2.VideoCapture(gstreamer, cv2.CAP_GSTREAMER), f"GStreamer pipeline {gstreamer!r}"
        if not cap.isOpened():
            cap.release()
            hint = " (is this OpenCV built with GStreamer?)" if gstreamer is not None else ""
            raise SourceError(f"cannot open {name}{hint}")
        fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
        src = cls(cap, name, file is not None, fps if np.isfinite(fps) and fps > 0 else 0.0)
        src._first = src._grab()
        if src._first is None:
            src.close()
            raise SourceError(f"{name} opened but gave no frame (not a video OpenCV can decode?)")
        return src

    def _grab(self) -> np.ndarray | None:
        ok, bgr = self.capture.read()
        if not ok or bgr is None:
            return None
        if bgr.ndim == 2:
            bgr = cv2.cvtColor(bgr, cv2.COLOR_GRAY2BGR)
        return np.ascontiguousarray(bgr[..., ::-1])

    def read(self) -> np.ndarray | None:
        """The next RGB frame, or None when a file has ended (a live source that fails raises)."""
        first = getattr(self, "_first", None)
        if first is not None:
            self._first = None
            return first
        rgb = self._grab()
        if rgb is None and not self.is_file:
            raise SourceError(f"{self.name} stopped giving frames")
        return rgb

    def close(self) -> None:
        self.capture.release()

    def __enter__(self) -> "VideoSource":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
