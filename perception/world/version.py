"""The world's version: what a rendered scene depends on, as one short hash.

A cached rendering is only valid for the code and parameters that made it. ``world_version()``
hashes the source of every module that decides what a scene looks like (the generator, the shapes,
the MJCF builder, the camera, the renderer, the ground truth, the parameters) together with the
default world and render parameters and MuJoCo's version. Any change to one of them gives a new
version, so a cache keyed by it never serves views made by older code (a docstring edit counts as
a change too: a needless re-render is cheaper than a stale view). The disk geometry lives in
``flight.geometry`` and is hashed as well.
"""
from __future__ import annotations

import hashlib
import importlib
import importlib.metadata
import importlib.util
from functools import lru_cache

WORLD_MODULES = (
    "flight.geometry",
    "perception.world.camera",
    "perception.world.config",
    "perception.world.generate",
    "perception.world.mjcf",
    "perception.world.primitives",
    "perception.world.render",
    "perception.world.scene",
    "perception.world.shapes",
    "perception.world.truth",
)
"""Modules whose source decides a scene's views and ground truth."""


@lru_cache(maxsize=None)
def world_version() -> str:
    """16 hex digits: the hash of ``WORLD_MODULES``' source, the default world and render
    parameters, and the MuJoCo version."""
    h = hashlib.sha256()
    for name in WORLD_MODULES:
        spec = importlib.util.find_spec(name)
        if spec is None or spec.origin is None:
            raise RuntimeError(f"world_version: cannot find the source of {name}")
        with open(spec.origin, "rb") as f:
            h.update(name.encode() + b"\0" + f.read() + b"\0")
    from perception.world.config import DEFAULT_WORLD
    from perception.world.truth import MIN_VISIBLE_AREA_FRAC, MIN_VISIBLE_FLOOR_PX
    h.update(repr((DEFAULT_WORLD, MIN_VISIBLE_AREA_FRAC, MIN_VISIBLE_FLOOR_PX)).encode())
    h.update(importlib.metadata.version("mujoco").encode())
    return h.hexdigest()[:16]
