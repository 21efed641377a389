"""The disk views payload (``curiosity/{vehicle}/sim/views``): every grid view of the SITL scene.

The SITL camera answers a query on this key with the scene's views as the environment renders
them (``SceneRenderer.render_disk``), so that a daemon in SITL can hold the trainee's AP against
the same 180 views the agent was trained on. Binary: an ``np.savez_compressed`` archive (a ZIP of
``.npy`` arrays, read with ``allow_pickle=False``) holding exactly these arrays:

| array        | dtype   | shape              | meaning                                              |
|--------------|---------|--------------------|------------------------------------------------------|
| ``version``    | int64   | ``()``             | 1                                                    |
| ``scene_seed`` | int64   | ``()``             | the scene's seed (``generate_scene(seed)``), ≥ 0     |
| ``rgb``        | uint8   | ``[K, J, N, N, 3]``| view of grid point (k, j): orbit k inner → outer, angle index j |
| ``box``        | float32 | ``[K, J, 4]``      | the subject's box, view pixels x1, y1, x2, y2; NaN: not visible |
| ``visible``    | bool    | ``[K, J]``         | the subject has at least ``truth.min_visible_px(N)`` pixels |

With the paper's disk and the trainee's size: K = 6 orbits, J = 30 angles, N = 84 (about 3 MB).

Checks on receipt (and before sending), each failure a :class:`PayloadError` naming the array:
exactly the five arrays, each of its dtype (native little-endian) and shape; 1 ≤ K ≤ 64,
1 ≤ J ≤ 360, 16 ≤ N ≤ 1024; ``box`` rows finite exactly where ``visible`` and all NaN elsewhere,
each finite box with 0 ≤ x1 < x2 ≤ N and 0 ≤ y1 < y2 ≤ N. The archive may be at most
:data:`MAX_VIEWS_BYTES` and its arrays at most :data:`MAX_UNPACKED_BYTES` once unpacked (read from
the ZIP directory before anything is decompressed).
"""
from __future__ import annotations

import io
import zipfile
from dataclasses import dataclass

import numpy as np

from hil.link.fields import VERSION, PayloadError, as_int, check_version

MAX_VIEWS_BYTES = 64 * 1024 * 1024
"""Largest accepted archive, bytes."""
MAX_UNPACKED_BYTES = 256 * 1024 * 1024
"""Largest accepted sum of the arrays' unpacked sizes, bytes."""
MAX_ORBITS, MAX_ANGLES, MIN_VIEW_PX, MAX_VIEW_PX = 64, 360, 16, 1024
ARRAYS = ("version", "scene_seed", "rgb", "box", "visible")


@dataclass(frozen=True, eq=False)
class SceneViews:
    """Every disk view of one scene at one size, with the subject's boxes."""

    scene_seed: int
    rgb: np.ndarray
    """uint8 [K, J, N, N, 3]."""
    box: np.ndarray
    """float32 [K, J, 4], view pixels; NaN where not visible."""
    visible: np.ndarray
    """bool [K, J]."""

    @property
    def size_px(self) -> int:
        return int(self.rgb.shape[2])

    @property
    def grid(self) -> tuple[int, int]:
        """(orbits K, angles J)."""
        return int(self.rgb.shape[0]), int(self.rgb.shape[1])


def _array(value, name: str, dtype, ndim: int) -> np.ndarray:
    if not isinstance(value, np.ndarray):
        raise PayloadError(name, f"must be a numpy array, got {type(value).__name__}")
    if value.dtype != np.dtype(dtype) or value.ndim != ndim:
        raise PayloadError(name, f"must be {np.dtype(dtype)} with {ndim} dimensions, got {value.dtype} "
                                 f"{list(value.shape)}")
    return value


def _checked(views: SceneViews) -> SceneViews:
    as_int(views.scene_seed, "scene_seed", 0, 2**63 - 1)
    rgb = _array(views.rgb, "rgb", np.uint8, 5)
    k, j, n, n2, c = rgb.shape
    if not (1 <= k <= MAX_ORBITS and 1 <= j <= MAX_ANGLES and MIN_VIEW_PX <= n <= MAX_VIEW_PX and n2 == n and c == 3):
        raise PayloadError("rgb", f"must be [K, J, N, N, 3] with K ≤ {MAX_ORBITS}, J ≤ {MAX_ANGLES}, "
                                  f"N in {MIN_VIEW_PX}..{MAX_VIEW_PX}, got {list(rgb.shape)}")
    box = _array(views.box, "box", np.float32, 3)
    visible = _array(views.visible, "visible", np.bool_, 2)
    if box.shape != (k, j, 4):
        raise PayloadError("box", f"must have shape {[k, j, 4]} (rgb's grid), got {list(box.shape)}")
    if visible.shape != (k, j):
        raise PayloadError("visible", f"must have shape {[k, j]} (rgb's grid), got {list(visible.shape)}")
    finite, empty = np.isfinite(box).all(axis=-1), np.isnan(box).all(axis=-1)
    bad = np.argwhere(~((visible & finite) | (~visible & empty)))
    if len(bad):
        kk, jj = bad[0]
        raise PayloadError(f"box[{kk},{jj}]", f"must be finite where visible and all NaN elsewhere "
                                              f"(visible={bool(visible[kk, jj])}, box={box[kk, jj].tolist()})")
    b = np.where(visible[..., None], box, np.array([0, 0, 1, 1], np.float32))   # a valid stand-in elsewhere
    ok = (b[..., 0] >= 0) & (b[..., 0] < b[..., 2]) & (b[..., 2] <= n) & (b[..., 1] >= 0) & (b[..., 1] < b[..., 3]) \
        & (b[..., 3] <= n)
    bad = np.argwhere(~ok)
    if len(bad):
        kk, jj = bad[0]
        raise PayloadError(f"box[{kk},{jj}]", f"must have 0 ≤ x1 < x2 ≤ {n} and 0 ≤ y1 < y2 ≤ {n}, "
                                              f"got {box[kk, jj].tolist()}")
    return views


def encode_views(views: SceneViews) -> bytes:
    """The archive of ``views`` (checked with the receiver's rules first)."""
    _checked(views)
    out = io.BytesIO()
    np.savez_compressed(out, version=np.int64(VERSION), scene_seed=np.int64(views.scene_seed),
                        rgb=views.rgb, box=views.box, visible=views.visible)
    data = out.getvalue()
    if len(data) > MAX_VIEWS_BYTES:
        raise PayloadError("payload", f"{len(data)} bytes, more than the {MAX_VIEWS_BYTES} allowed")
    return data


def _scalar(value: np.ndarray, name: str) -> int:
    if value.shape != () or value.dtype.kind not in "iu":
        raise PayloadError(name, f"must be an integer scalar, got {value.dtype} {list(value.shape)}")
    return int(value)


def decode_views(data: bytes) -> SceneViews:
    """The views in an archive, every array checked; :class:`PayloadError` for anything else."""
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise PayloadError("payload", f"must be bytes, got {type(data).__name__}")
    data = bytes(data)
    if len(data) > MAX_VIEWS_BYTES:
        raise PayloadError("payload", f"{len(data)} bytes, more than the {MAX_VIEWS_BYTES} allowed")
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as archive:
            infos = archive.infolist()
    except Exception as exc:  # BadZipFile, or whatever a corrupt directory raises
        raise PayloadError("payload", f"not an npz archive ({exc})") from None
    names = [info.filename.removesuffix(".npy") for info in infos]
    if len(set(names)) != len(names):
        raise PayloadError("payload", f"an array appears twice in {names}")
    for name in ARRAYS:
        if name not in names:
            raise PayloadError(name, "missing")
    for name in names:
        if name not in ARRAYS:
            raise PayloadError(name[:64], "unknown array")
    unpacked = sum(info.file_size for info in infos)
    if unpacked > MAX_UNPACKED_BYTES:
        raise PayloadError("payload", f"{unpacked} bytes unpacked, more than the {MAX_UNPACKED_BYTES} allowed")
    arrays = {}
    name = "payload"
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            for name in ARRAYS:
                arrays[name] = npz[name]
    except Exception as exc:  # a corrupt member, a pickled array, a bad .npy header
        raise PayloadError(name, f"unreadable array ({exc})") from None
    check_version(_scalar(arrays["version"], "version"), VERSION)
    return _checked(SceneViews(_scalar(arrays["scene_seed"], "scene_seed"), arrays["rgb"], arrays["box"],
                               arrays["visible"]))
