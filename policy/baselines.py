"""Hand-written policies the curiosity agent must beat. Both see only what the agent sees (the
observation), so they can fly the same daemon. (The privileged teacher, which reads the env
itself, is :mod:`policy.teacher`; :func:`make_policy` names it "oracle".)

* :class:`RandomPolicy`: uniform over the six actions (the paper's Random).
* :class:`HeuristicPolicy`: ask when not tracking; while tracking, stay and train until the
  detector is confident on the tracked box (or ``max_stays`` rounds), then move on, training during
  transit; mostly orbital steps, with a radial step every ``orbit_steps`` moves so that the trainee
  sees the subject from every orbit. Every ``refresh_moves`` moves it asks again even while
  tracking: a tracker that drifted onto a confusor or the ground goes on "tracking" with
  confidence, and the rounds it feeds teach the detector the wrong thing (without the refresh,
  AP fell from 0.22 to 0 within two minutes on a validation scene). A request that leaves it not
  tracking (nothing to annotate, or the tracker gave up at once) is followed by a move, not by
  another request.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from flight.timing import BACKWARD, FORWARD, LEFT, REQUEST, STAY


class RandomPolicy:
    """Uniform over the six actions, from its own seeded generator."""

    def __init__(self, seed: int = 0):
        self.rng = np.random.default_rng(seed)

    def reset(self) -> None:
        pass

    def __call__(self, obs: dict) -> int:
        return int(self.rng.integers(6))


PRICED_WN_PER_MOVE = 0.075
"""w_n per move added between the priced heuristic's refreshes (:meth:`HeuristicConfig.priced`)."""
STEPPING_ORBIT_STEPS = 2
"""The "stepping" heuristic's ``orbit_steps``: a radial step after every 2 orbital steps, not 4.
Measured on ten validation scenes (VAL_SEEDS[4:14], 300-s episodes,
``scripts/validate_teacher.py A|B 4:14 300 heuristic heuristic:orbit_steps=2 heuristic:orbit_steps=3``):
on A 2.25x the heuristic's first-minute ITB_t (wins 8 of 10) at 0.99x its 5-minute one, on B 1.53x
(7 of 10) at 1.01x; 3 gave 1.41x / 0.96x and 1.10x / 0.99x. The demonstrator of the retrained
w_n 0 agents (``TrainConfig.demo_orbit_steps``); the plain heuristic stays every table's baseline."""


@dataclass
class HeuristicConfig:
    confident: float = 0.6
    """Move on once the best detection overlapping the tracked box has this confidence."""
    max_stays: int = 3
    """... or after this many training rounds at one grid point."""
    orbit_steps: int = 4
    """A radial step after this many orbital steps."""
    refresh_moves: int = 2
    """Ask again after this many moves since the last box, even while tracking.

    Defaults are platform A's; :meth:`for_platform` gives each platform's (see there)."""

    @classmethod
    def for_platform(cls, platform: str) -> "HeuristicConfig":
        """Settings chosen on validation scenes VAL_SEEDS[:3], 90 s episodes
        (``scripts/tune_heuristic.py A|B``; mean AP gain at 60 s / 90 s, clicks in 90 s), re-run for
        the "cells" trainee (issue #4):

        * A: (refresh_moves, max_stays) = (2, 3): 0.26 / 0.45 / 12, against (1, 3) 0.30 / 0.48 / 18,
          (2, 0) 0.30 / 0.37 / 15, (2, 1) 0.29 / 0.32 / 13, (4, 0) 0.14 / 0.39 / 13, (1, 0) 0.27 / 0.30 / 20:
          kept (the whole-head trainee chose it too; (1, 3) gains a little for 50 % more clicks).
        * B: (2, 1): 0.30 / 0.30 / 8, against (1, 0) 0.24 / 0.29 / 15 (the whole-head choice),
          (2, 0) 0.29 / 0.27 / 12, (1, 3) 0.25 / 0.24 / 9, (4, 3) 0.18 / 0.30 / 5, (4, 0) 0.10 / 0.27 / 11:
          (2, 1) is better on all three. (With the whole head, (1, 0) won: 0.25 / 0.31 / 15 against
          (2, 1)'s 0.26 / 0.24 / 8.)

        Three scenes are few: read these as coarse choices."""
        if platform == "A":
            return cls(refresh_moves=2, max_stays=3)
        if platform == "B":
            return cls(refresh_moves=2, max_stays=1)
        raise ValueError(f"unknown platform {platform!r}: use 'A' or 'B'")

    @classmethod
    def priced(cls, platform: str, w_n: float) -> "HeuristicConfig":
        """``platform``'s settings with the refresh spaced out as clicks cost more:
        ``refresh_moves`` grows from the platform's (2) by one move per :data:`PRICED_WN_PER_MOVE`
        (0.075) of w_n: 2 at w_n 0, 6 at 0.3, 10 at 0.6. The
        demonstrator of the w_n > 0 and w_n-conditioned agents (``TrainConfig.demonstrator``
        "priced"), whose reward charges for every click.

        Chosen on ten validation scenes of platform A (VAL_SEEDS[4:14], 300-s episodes,
        ``scripts/validate_teacher.py A 4:14 300 heuristic heuristic:refresh_moves=N ...``), against
        refresh_moves 2 (47.1 clicks): 3 keeps 1.01x its 5-min ITB_t at 1.36x its ITB_u (35.4 clicks),
        4 0.96x / 1.59x (29.3), 6 0.96x / 2.04x (24.0), 8 0.92x / 2.33x (21.1), 10 0.85x / 2.49x (18.9),
        12 0.75x / 2.43x (17.7), 16 0.44x / 1.62x (14.9), never 7.3 clicks and AP below P_0. 6 is the
        paper's w_n 0.3 trade (2.5x ITB_u at 0.95x ITB_t) and 10 the most ITB_u there is; the first
        minute pays for both (0.40x and 0.32x the heuristic's ITB_t)."""
        if not (math.isfinite(w_n) and 0.0 <= w_n <= 1.0):
            raise ValueError(f"w_n must lie in [0, 1], got {w_n!r}")
        base = cls.for_platform(platform)
        return dataclasses.replace(base, refresh_moves=base.refresh_moves + round(w_n / PRICED_WN_PER_MOVE))


class HeuristicPolicy:
    def __init__(self, cfg: HeuristicConfig | None = None):
        self.cfg = cfg or HeuristicConfig()
        self.reset()

    def reset(self) -> None:
        self.last = None
        self.stays = 0
        self.moves = 0
        self.since_click = 0
        self.inward = True

    def _move(self, position: np.ndarray) -> int:
        self.stays = 0
        self.moves += 1
        self.since_click += 1
        if self.moves % (self.cfg.orbit_steps + 1):
            return LEFT
        r_frac = float(position[1])
        if r_frac < 0.2:            # at r_min: turn outward
            self.inward = False
        elif r_frac > 0.99:         # at r_max: turn inward
            self.inward = True
        return FORWARD if self.inward else BACKWARD

    def __call__(self, obs: dict) -> int:
        view, position = obs["view"], obs["position"]
        tracked = view[..., 3] > 0
        if not tracked.any():
            action = self._move(position) if self.last == REQUEST else REQUEST
        elif self.since_click >= self.cfg.refresh_moves and self.last != REQUEST:
            action = REQUEST
        else:
            confidence = float(view[..., 4][tracked].max()) / 255.0
            if confidence < self.cfg.confident and self.stays < self.cfg.max_stays:
                self.stays += 1
                action = STAY
            else:
                action = self._move(position)
        if action == REQUEST:
            self.since_click = 0
            self.stays = 0
        self.last = action
        return action


BASELINES = ("random", "heuristic", "stepping", "priced", "oracle")
"""The policies :func:`make_policy` knows by name (anything else is an agent checkpoint's path)."""


def make_policy(spec: str, seed: int = 0, platform: str = "A", w_n: float | None = None,
                epsilon: float | None = None, env=None, agent_max_stays: int | None = None,
                agent_stay_break: str | None = None, **heuristic):
    """``random``, ``heuristic`` (with ``platform``'s settings, overridden by ``heuristic``),
    ``stepping`` (the same with :data:`STEPPING_ORBIT_STEPS`),
    ``priced`` (the heuristic priced at ``w_n``, :meth:`HeuristicConfig.priced`; None = 0), ``oracle`` (the privileged teacher, :mod:`policy.teacher`: sim only, it needs ``env``, the
    CuriosityEnv it will play), or the path of an agent checkpoint (:mod:`policy.agent`: LSTM
    state carried; a w_n-conditioned agent runs at ``w_n``, None = its card's; ε-greedy at
    ``epsilon``, None = its card's ``act_epsilon``; a stay cap of ``agent_max_stays``, None = its
    card's ``act_max_stays``, broken as ``agent_stay_break``, None = its card's ``act_stay_break``; the
    heuristic's own ``max_stays`` is one of ``heuristic``'s settings)."""
    if spec == "random":
        return RandomPolicy(seed)
    if spec == "heuristic":
        return HeuristicPolicy(dataclasses.replace(HeuristicConfig.for_platform(platform), **heuristic))
    if spec == "stepping":
        return HeuristicPolicy(dataclasses.replace(HeuristicConfig.for_platform(platform),
                                                   **{"orbit_steps": STEPPING_ORBIT_STEPS, **heuristic}))
    if spec == "priced":
        return HeuristicPolicy(dataclasses.replace(HeuristicConfig.priced(platform, w_n or 0.0), **heuristic))
    if spec == "oracle":
        if env is None:
            raise ValueError("the oracle (privileged teacher) looks ahead on the env it plays: "
                             "make_policy('oracle', env=env) with that CuriosityEnv")
        from policy.teacher import TeacherPolicy
        return TeacherPolicy(env)
    from pathlib import Path

    from policy.agent import AgentPolicy
    if not Path(spec).exists():
        raise ValueError(f"unknown policy {spec!r}: use 'random', 'heuristic', 'stepping', 'priced', 'oracle' or the path of an agent "
                         "checkpoint")
    return AgentPolicy.from_checkpoint(spec, w_n, epsilon, max_stays=agent_max_stays, break_with=agent_stay_break)
