"""``DebugEnv``: a tiny Gymnasium environment with CuriosityEnv's spaces, where one action is best.

For testing the training machinery in seconds, not for learning anything about drones. It has
exactly :class:`policy.env.CuriosityEnv`'s spaces — ``Dict(view=Box(0, 255, (84, 84, 5), uint8),
position=Box(0, 1, (2,), float32))`` and ``Discrete(6)`` — so the same network, actors, replay and
learner run on it unchanged.

* **Observation**: a view of uniform noise drawn from the env's generator (nothing in it predicts
  the reward); position ``[t / length, 0.5]``, the fraction of the episode gone.
* **Reward**: 1 for ``best_action`` (default 4, "forward": neither the first nor the last index,
  so an argmax that is wrong by an index shows), 0 for every other action.
* **End**: *terminated* after ``length`` steps (default 24: a sequence of 20 + 40 + 5 steps then
  spans two episodes, with padding, as the real env's short episodes do).

The optimal Q-value of ``best_action`` exceeds every other action's by exactly 1 at every step,
so a learner that works ranks it first within a few hundred updates. ``reset(options=...)``
accepts (and ignores) ``scene_seed``, as the actors pass one to every env; there is no scene
prefetcher (``prefetcher`` is None). Deterministic under a seed (``check_env`` passes).
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

VIEW_SIZE = 84


class DebugEnv(gym.Env):
    metadata = {"render_modes": []}

    def __init__(self, best_action: int = 4, length: int = 24):
        if not 0 <= best_action < 6:
            raise ValueError(f"DebugEnv.best_action must be in 0..5, got {best_action}")
        if length < 1:
            raise ValueError(f"DebugEnv.length must be at least 1, got {length}")
        self.best_action, self.length = int(best_action), int(length)
        self.observation_space = spaces.Dict({
            "view": spaces.Box(0, 255, (VIEW_SIZE, VIEW_SIZE, 5), np.uint8),
            "position": spaces.Box(0.0, 1.0, (2,), np.float32),
        })
        self.action_space = spaces.Discrete(6)
        self.t = 0
        self.prefetcher = None

    def _obs(self) -> dict:
        view = self.np_random.integers(0, 256, (VIEW_SIZE, VIEW_SIZE, 5), dtype=np.uint8)
        return {"view": view, "position": np.array([self.t / self.length, 0.5], np.float32)}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.t = 0
        return self._obs(), {"win": False}

    def step(self, action):
        if not self.action_space.contains(action):
            raise ValueError(f"action {action!r} is not one of 0..5")
        reward = 1.0 if int(action) == self.best_action else 0.0
        self.t += 1
        terminated = self.t >= self.length
        return self._obs(), reward, terminated, False, {"win": False}
