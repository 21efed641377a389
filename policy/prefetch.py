"""Scenes prepared ahead, in a worker process, so that an environment's reset does not wait for them.

A new scene costs far more than an episode's steps: rendering its 180 views (MuJoCo on Mesa's
software renderer) and computing what the trainee's online layers take for them
(:meth:`perception.trainee.Trainee.prepare_views`) take most of a second, while a training episode
under a good policy lasts about half a second. The environment draws each next scene one episode
ahead and hands it to a :class:`ScenePrefetcher`; its worker (a spawned process with its own
renderer and its own copy of the trainee's frozen layers) loads the scene from the disk cache or
renders it (and writes it to the cache), prepares the trainee's inputs, and sends both back. The
results are the same arrays the environment would compute itself (the same code on the same
frames, one thread); the environment checks one view of each against its own trainee.

A daemonic process may not start children: inside a vector env's worker, prefetching needs
``gym.make_vec(..., vector_kwargs={"daemon": False})``; otherwise the environment prepares its
scenes itself (:attr:`ScenePrefetcher.available` is False).
"""
from __future__ import annotations

import multiprocessing as mp
import os
import queue
import traceback
from pathlib import Path

import numpy as np

from perception.trainee import TraineeConfig

MAX_AHEAD = 3
"""Scenes asked for or prepared but not yet taken, at most (each holds ≈ 20 MB)."""


def _worker(requests, results, size: int, cache_dir, n_obs, trainee_cfg: TraineeConfig) -> None:
    """The worker's loop: one request (a scene seed) in, ``(seed, arrays, error)`` out."""
    os.environ.setdefault("LP_NUM_THREADS", "1")          # Mesa's llvmpipe: one core, the env has the other
    from perception.trainee import Trainee
    from policy.scenes import SceneSupply

    supply = SceneSupply(size, memory_scenes=1, cache_dir=cache_dir, n_obs=n_obs)
    trainee = Trainee(trainee_cfg)
    while True:
        seed = requests.get()
        if seed is None:
            return
        try:
            views = supply.get(seed)
            cache = trainee.prepare_views(views.rgb)
            inputs = cache.frozen if cache.frozen is not None else cache.features.numpy()
            results.put((seed, {"rgb": views.rgb, "box": views.box, "visible": views.visible,
                                "visible_frac": views.visible_frac, "inputs": inputs}, None))
        except Exception:                                   # reported to the env, which prepares it itself
            results.put((seed, None, traceback.format_exc()))


class ScenePrefetcher:
    """One worker process preparing scenes by seed, in the order asked, one or more ahead."""

    def __init__(self, size: int, cache_dir: Path | None, n_obs: int | None, trainee_cfg: TraineeConfig,
                 *, timeout_s: float = 120.0):
        self._args = (int(size), cache_dir, n_obs, trainee_cfg)
        self.timeout_s = float(timeout_s)
        self._proc = None
        self._pending: list[int] = []
        self._ready: dict[int, dict] = {}
        self.errors: list[str] = []
        self.stats = {"requested": 0, "taken": 0, "waited_s": 0.0}

    @property
    def available(self) -> bool:
        """False inside a daemonic process (it may not start the worker)."""
        return not mp.current_process().daemon

    def request(self, seed: int) -> None:
        """Start preparing ``seed`` (no-op if it is already asked for or ready)."""
        seed = int(seed)
        if not self.available or seed in self._pending or seed in self._ready \
                or len(self._pending) + len(self._ready) >= MAX_AHEAD:
            return
        if self._proc is None:
            ctx = mp.get_context("spawn")
            self._requests, self._results = ctx.Queue(), ctx.Queue()
            self._proc = ctx.Process(target=_worker, args=(self._requests, self._results, *self._args),
                                     daemon=True, name="curiosity-scene-prefetch")
            self._proc.start()
        self._requests.put(seed)
        self._pending.append(seed)
        self.stats["requested"] += 1

    def take(self, seed: int) -> dict | None:
        """The prepared arrays of ``seed`` if it was asked for (waiting for it if needed), else None.
        A worker that failed or died yields None and the caller prepares the scene itself."""
        import time

        seed = int(seed)
        if seed not in self._pending and seed not in self._ready:
            return None
        t0 = time.perf_counter()
        while seed not in self._ready:
            try:
                got_seed, arrays, error = self._results.get(timeout=self.timeout_s)
            except queue.Empty:
                self.errors.append(f"scene {seed}: no answer from the prefetch worker in {self.timeout_s} s")
                self.close()
                return None
            self._pending.remove(got_seed)
            if error is not None:
                self.errors.append(f"scene {got_seed}: {error}")
                if got_seed == seed:
                    return None
                continue
            self._ready[got_seed] = arrays
            while len(self._ready) > MAX_AHEAD:              # asked for, never taken (a reseeded env)
                self._ready.pop(next(iter(self._ready)))
        self.stats["waited_s"] += time.perf_counter() - t0
        self.stats["taken"] += 1
        return self._ready.pop(seed)

    def drop_others(self, keep: int | None = None) -> None:
        """Forget prepared scenes other than ``keep`` (a reseeded env drew a new sequence)."""
        self._ready = {s: a for s, a in self._ready.items() if s == keep}

    def close(self) -> None:
        if self._proc is not None:
            try:
                self._requests.put(None)
                self._proc.join(timeout=5)
            except (OSError, ValueError):
                pass
            if self._proc.is_alive():
                self._proc.terminate()
            self._proc = None
        self._pending.clear()
        self._ready.clear()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass


def check_same_inputs(mine: np.ndarray, theirs: np.ndarray, seed: int) -> None:
    """The worker's trainee inputs for view 0 must equal this process's (same weights, same code)."""
    if mine.shape != theirs.shape or not np.array_equal(mine, theirs):
        raise RuntimeError(f"scene {seed}: the prefetch worker's trainee inputs differ from this process's "
                           f"(different weights or settings?); build the env with prefetch=False")
