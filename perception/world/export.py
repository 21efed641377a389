"""Rendered scenes on disk: ``views.npz``, ``scene.json``, ``contact_sheet.png`` (atomic writes).

``write_views`` writes everything into a fresh temporary folder beside the target, then moves it
into place: a new folder is renamed as a whole; an existing folder has each file replaced with
``os.replace`` only after all three are written. An error leaves no partial output either way.

``views.npz`` keys: ``rgb`` uint8 [6, 30, N, N, 3] (orbit inner -> outer, angle index 0..29),
``mask`` uint8 [6, 30, N, N] (instance ids, see ``perception.world.scene``), ``box`` float32
[6, 30, 4] (x1, y1, x2, y2; NaN where not visible), ``visible`` bool [6, 30], ``visible_frac``
float32 [6, 30], ``visible_px`` int32 [6, 30], ``confusor_box`` float32 [6, 30, 2, 4].
"""
from __future__ import annotations

import io
import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from perception.world.render import DiskViews
from perception.world.scene import Scene

ARRAYS = ("rgb", "mask", "box", "visible", "visible_frac", "visible_px", "confusor_box")
FILES = ("views.npz", "scene.json", "contact_sheet.png")


def _npz_bytes(views: DiskViews) -> bytes:
    buf = io.BytesIO()
    np.savez_compressed(buf, **{name: getattr(views, name) for name in ARRAYS})
    return buf.getvalue()


def write_views(views: DiskViews, out_dir, sheet_png: bytes | None = None) -> dict[str, Path]:
    """Write the views, the scene's JSON and a contact sheet (made here unless given) to ``out_dir``.

    Returns the written paths by file name. Raises ``OSError`` (with the folder named) when the
    folder cannot be written, and leaves nothing behind.
    """
    from perception.world.sheet import contact_sheet, encode_png

    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"{out} exists and is not a folder")
    payload = {
        "views.npz": _npz_bytes(views),
        "scene.json": (json.dumps(views.scene.to_json(), indent=1) + "\n").encode(),
        "contact_sheet.png": sheet_png if sheet_png is not None else encode_png(contact_sheet(views)),
    }
    parent = out.parent if str(out.parent) else Path(".")
    parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=parent))
    try:
        for name, data in payload.items():
            with open(tmp / name, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
        if out.exists():
            for name in payload:
                os.replace(tmp / name, out / name)
            tmp.rmdir()
        else:
            tmp.chmod(0o755)
            os.rename(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return {name: out / name for name in payload}


def load_views(out_dir) -> DiskViews:
    """The ``DiskViews`` that ``write_views`` wrote; a missing or damaged file raises ValueError."""
    out = Path(out_dir)
    try:
        scene = Scene.from_json(json.loads((out / "scene.json").read_text()))
        with np.load(out / "views.npz", allow_pickle=False) as z:
            arrays = {name: z[name] for name in ARRAYS}
    except (OSError, KeyError, json.JSONDecodeError, ValueError) as exc:
        raise ValueError(f"{out}: not a readable rendered scene ({exc})") from exc
    grid = (scene.disk.n_orbits, scene.disk.n_angles)
    rgb = arrays["rgb"]
    if rgb.ndim != 5 or rgb.shape[:2] != grid or rgb.dtype != np.uint8 or arrays["box"].shape != grid + (4,):
        raise ValueError(f"{out}/views.npz: arrays do not match the scene's {grid} disk")
    return DiskViews(scene=scene, size=int(rgb.shape[2]), **arrays)
