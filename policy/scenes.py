"""Scene supply for the environment: rendered disk views by scene seed, cached so that rendering
is not what an environment step waits for.

Two caches, both keyed by ``(seed, size)``:

* in memory, the last ``memory_scenes`` scenes (an 84-px scene is 3.8 MB of pixels);
* on disk (``cache_dir``, default ``~/.cache/curiosity/scenes``; ``None`` turns it off), one
  compressed ``.npz`` per scene (zlib level 1), written atomically. Loading one takes a few milliseconds, against
  a few hundred for rendering it. Each entry carries the world's version
  (:func:`perception.world.version.world_version`, a hash of the generator's and renderer's code
  and parameters): an entry of another version is stale, rendered again and overwritten, never
  served.

Training episodes draw their scene from a fixed pool of ``n_train_scenes`` training seeds (see
:func:`training_pool`), so over a long run every scene is rendered once and then reused with new
reward views and a fresh trainee; evaluation uses its own, disjoint seeds. The renderer is built
lazily in the process that first needs it, so a vector env's workers each build their own after
the fork.
"""
from __future__ import annotations

import os
import zipfile
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from logs.files import atomic_write
from perception.world import DiskViews, SceneRenderer, generate_scene
from perception.world import seeds as world_seeds
from perception.world.version import world_version


def write_npz(f, compresslevel: int = 1, **arrays: np.ndarray) -> None:
    """``np.savez_compressed`` at zlib level ``compresslevel`` (numpy's is fixed at 6): a scene's
    views in 0.06 s instead of 0.17 s of CPU, 0.72 MB instead of 0.60 MB; ``np.load`` reads it."""
    with zipfile.ZipFile(f, "w", zipfile.ZIP_DEFLATED, compresslevel=compresslevel) as z:
        for name, a in arrays.items():
            with z.open(f"{name}.npy", "w", force_zip64=True) as member:
                np.lib.format.write_array(member, np.asanyarray(a), allow_pickle=False)


def default_cache_dir() -> Path:
    return Path(os.environ.get("CURIOSITY_CACHE", Path.home() / ".cache" / "curiosity")) / "scenes"


def training_pool(n_train_scenes: int) -> np.ndarray:
    """The first ``n_train_scenes`` training seeds (never an evaluation seed)."""
    train = world_seeds.TRAIN_SEEDS
    if not 1 <= n_train_scenes <= len(train):
        raise ValueError(f"n_train_scenes must be in 1..{len(train)}, got {n_train_scenes}")
    return np.asarray(train[:n_train_scenes], dtype=np.int64)


@dataclass(frozen=True)
class SceneViews:
    """What the environment needs of one rendered scene, flattened to view index ``k·30 + j``."""

    seed: int
    rgb: np.ndarray          # uint8 [V, N, N, 3]
    box: np.ndarray          # float32 [V, 4], NaN where the subject is not visible
    visible: np.ndarray      # bool [V]
    visible_frac: np.ndarray  # float32 [V]

    @classmethod
    def from_disk_views(cls, seed: int, dv: DiskViews) -> "SceneViews":
        n_views = dv.rgb.shape[0] * dv.rgb.shape[1]
        return cls(seed, np.ascontiguousarray(dv.rgb.reshape(n_views, *dv.rgb.shape[2:])),
                   dv.box.reshape(n_views, 4).astype(np.float32), dv.visible.reshape(n_views),
                   dv.visible_frac.reshape(n_views).astype(np.float32))


class SceneSupply:
    """Rendered scenes by seed, from memory, disk or the renderer, in that order."""

    def __init__(self, size: int = 84, memory_scenes: int = 16, cache_dir: Path | str | None = "default",
                 n_obs: int | None = None):
        self.size = int(size)
        self.memory_scenes = int(memory_scenes)
        self.cache_dir = default_cache_dir() if cache_dir == "default" else (Path(cache_dir) if cache_dir else None)
        self.n_obs = n_obs
        self._memory: OrderedDict[int, SceneViews] = OrderedDict()
        self._renderer: SceneRenderer | None = None
        self.stats = {"memory": 0, "disk": 0, "rendered": 0, "stale": 0}

    def get(self, seed: int) -> SceneViews:
        seed = int(seed)
        if seed in self._memory:
            self._memory.move_to_end(seed)
            self.stats["memory"] += 1
            return self._memory[seed]
        views = self._load(seed)
        if views is None:
            views = self._render(seed)
            self._save(views)
        self.put(views)
        return views

    def put(self, views: SceneViews) -> None:
        """Keep ``views`` in memory (a scene another process prepared, or one just loaded)."""
        self._memory[views.seed] = views
        self._memory.move_to_end(views.seed)
        while len(self._memory) > self.memory_scenes:
            self._memory.popitem(last=False)

    def _path(self, seed: int) -> Path | None:
        if self.cache_dir is None:
            return None
        tag = "" if self.n_obs is None else f"_obs{self.n_obs}"
        return self.cache_dir / f"{self.size}px{tag}" / f"{seed}.npz"

    def _load(self, seed: int) -> SceneViews | None:
        path = self._path(seed)
        if path is None or not path.exists():
            return None
        try:
            with np.load(path) as z:
                if "version" not in z or str(z["version"]) != world_version():
                    self.stats["stale"] += 1
                    return None    # made by other world code: rendered again and overwritten
                views = SceneViews(seed, z["rgb"], z["box"], z["visible"], z["visible_frac"])
        except (OSError, KeyError, ValueError, EOFError):
            return None            # a damaged cache entry is rendered again and overwritten
        self.stats["disk"] += 1
        return views

    def _save(self, views: SceneViews) -> None:
        path = self._path(views.seed)
        if path is None:
            return
        try:
            atomic_write(path, lambda f: write_npz(
                f, version=np.array(world_version()), rgb=views.rgb, box=views.box, visible=views.visible,
                visible_frac=views.visible_frac))
        except OSError:
            pass                   # an unwritable cache only costs speed

    def _render(self, seed: int) -> SceneViews:
        if self._renderer is None:
            self._renderer = SceneRenderer(sizes=(self.size,))
        scene = generate_scene(seed, n_obs=self.n_obs)
        self.stats["rendered"] += 1
        return SceneViews.from_disk_views(seed, self._renderer.render_disk(scene)[self.size])
