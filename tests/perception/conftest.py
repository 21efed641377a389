"""Shared fixtures of the trainee tests: one real rendered scene (MuJoCo), made once per session."""
from __future__ import annotations

import pytest

from perception import study

SCENE_SEED = 10_000
"""A validation seed (perception.world.seeds.VAL_SEEDS): never an evaluation scene."""


@pytest.fixture(scope="session")
def scene() -> study.SceneData:
    return next(study.load_scenes([SCENE_SEED], progress=False))
