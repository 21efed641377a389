"""Procedurally generated scenes, rendered headless with MuJoCo from the flight disk.

One seed gives one scene (subject, obstructions, confusors, ground and light, aim error); the
renderer draws every disk view, or any camera pose, as RGB plus an instance mask, and derives the
subject's ground-truth box from its visible pixels.

    from perception.world import generate_scene, SceneRenderer, TRAINEE_SIZE
    scene = generate_scene(seed)                     # perception.world.generate
    renderer = SceneRenderer(sizes=(84, TRAINEE_SIZE))   # once per process
    views = renderer.render_disk(scene)[84]          # DiskViews: rgb, mask, box, visible, ...
    rgb, mask = renderer.render_pose(scene, pose, 84)

"Visible" means at least ``truth.min_visible_px(N)`` subject pixels in the view: 18 pixels of an
84×84 view (0.25 % of the image, at least 8 pixels), the smallest a person can box; boxes are the
pixel-edge bounds of the visible pixels and NaN where not visible (see ``truth``). Seeds for
training, validation and evaluation are split in ``perception.world.seeds``.

Importing this package does not import MuJoCo; ``SceneRenderer`` and ``DiskViews`` load it
(and choose ``MUJOCO_GL=egl`` unless set) on first use.
"""
from __future__ import annotations

from flight.geometry import DEFAULT_DISK, DiskConfig
from perception.world.config import DEFAULT_WORLD, WorldConfig
from perception.world.generate import generate_scene, hue_distance
from perception.world.scene import Ground, Light, Scene, SceneObject
from perception.world.seeds import DEMO_SEED, EVAL_SEEDS, PAPER_EVAL_SEEDS, PRETRAIN_SEEDS, TRAIN_SEEDS, VAL_SEEDS
from perception.world.shapes import OBSTRUCTION_TYPES, SUBJECT_TYPES
from perception.world.truth import min_visible_px

TRAINEE_SIZE = 84
"""The trainee's input resolution, pixels (square). The trainee's engineer owns this value."""

__all__ = [
    "DEFAULT_DISK", "DEFAULT_WORLD", "DEMO_SEED", "EVAL_SEEDS", "OBSTRUCTION_TYPES", "PAPER_EVAL_SEEDS",
    "PRETRAIN_SEEDS", "SUBJECT_TYPES", "TRAINEE_SIZE", "TRAIN_SEEDS", "VAL_SEEDS", "DiskConfig", "DiskViews",
    "Ground", "Light", "RenderConfig", "Scene", "SceneObject", "SceneRenderer", "WorldConfig", "generate_scene",
    "hue_distance", "min_visible_px",
]

_LAZY = {"SceneRenderer", "DiskViews", "RenderConfig"}


def __getattr__(name: str):
    if name in _LAZY:
        from perception.world import render
        return getattr(render, name)
    raise AttributeError(f"module 'perception.world' has no attribute {name!r}")
