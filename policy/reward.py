"""The reward of one action-step and the win condition (paper §Reward Function, §Episode Termination).

    R_T = w_p·R_l + (1 − w_p)·R_n,      R_n = w_n·R_behave + (1 − w_n)·R_time
    R_l = clip(10·(P_i − P_{i−1}), −1, 1)
    R_behave = −1 when the action is a request (a_i = 1), else 0
    R_time = −c_t·t_i

Every term lies in [−1, 1] (``R_time`` as long as ``c_t·t_i ≤ 1``, which the paper's time model
keeps: its longest step, an orbital step at r_max on platform A, costs 0.35), and so does their
convex combination. A step that reaches the win condition (``P_i ≥ 0.85`` or
``P_i − P_0 ≥ 0.70``) is given ``R_T = 1`` instead and ends a training episode.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from flight.timing import REQUEST


@dataclass(frozen=True)
class RewardConfig:
    """Reward weights and the win condition."""

    w_p: float = 0.5
    """w_p: weight of the learning reward against the negative reward. The paper does not give its
    value; we weigh the two equally, so that with w_n = 0 an AP gain of 0.01 in a step (R_l = 0.1)
    pays for 1.25 s of flight (R_time = −0.1), and a whole 5-minute episode's time penalty (about
    −24·(1 − w_p)) is of the order of the AP it can gain (10·ΔAP·w_p ≈ 4 for ΔAP = 0.8)."""
    w_n: float = 0.0
    """w_n: weight of the annoyance penalty against the time penalty. 0 is the paper's time-optimal
    agent (Agents A and B); §Results retrains Agent A with 0.3 and 0.6."""
    c_t: float = 0.08
    """c_t: time penalty per second (paper: 0.08, so that a 2.5 s step costs −0.2)."""
    learn_scale: float = 10.0
    """Factor on the AP difference in R_l (paper: 10)."""
    win_ap: float = 0.85
    """Win when AP reaches this (paper: 0.85)."""
    win_gain: float = 0.70
    """... or when AP has gained this much over P_0 (paper: 0.70, for scenes that start near 0)."""

    def __post_init__(self) -> None:
        for name in ("w_p", "w_n"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and 0.0 <= value <= 1.0):
                raise ValueError(f"RewardConfig.{name} must lie in [0, 1], got {value!r}")
        for name in ("c_t", "learn_scale", "win_ap", "win_gain"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"RewardConfig.{name} must be positive and finite, got {value!r}")


@dataclass(frozen=True)
class RewardTerms:
    """The terms of one step's reward, kept for logging (``info`` and ``/policy/step``)."""

    r_l: float
    r_behave: float
    r_time: float
    r_n: float
    total: float
    win: bool

    def as_dict(self) -> dict:
        return {"r_l": self.r_l, "r_behave": self.r_behave, "r_time": self.r_time,
                "r_n": self.r_n, "reward": self.total, "win": self.win}


def is_win(cfg: RewardConfig, ap: float, p0: float) -> bool:
    """The paper's two win conditions."""
    return ap >= cfg.win_ap or ap - p0 >= cfg.win_gain


def step_reward(cfg: RewardConfig, *, action: int, ap: float, ap_prev: float, p0: float,
                t_i_s: float) -> RewardTerms:
    """The reward of one action-step that took ``t_i_s`` and moved AP from ``ap_prev`` to ``ap``."""
    for name, value in (("ap", ap), ("ap_prev", ap_prev), ("p0", p0), ("t_i_s", t_i_s)):
        if not math.isfinite(value):
            raise ValueError(f"step_reward: {name} is not finite ({value!r})")
    r_l = min(max(cfg.learn_scale * (ap - ap_prev), -1.0), 1.0)
    r_behave = -1.0 if action == REQUEST else 0.0
    r_time = -cfg.c_t * t_i_s
    r_n = cfg.w_n * r_behave + (1.0 - cfg.w_n) * r_time
    win = is_win(cfg, ap, p0)
    total = 1.0 if win else cfg.w_p * r_l + (1.0 - cfg.w_p) * r_n
    return RewardTerms(r_l, r_behave, r_time, r_n, total, win)
