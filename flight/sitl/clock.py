"""The sim clock: fixed physics steps, paced against the wall clock at a speed factor.

Sim time only moves when the vehicle takes a physics step; every timestamp the vehicle sends is
sim time. :class:`SimClock` tells the loop how many steps are due (sim time should equal
``speed × wall time since start``) and how long it may sleep. When the machine cannot keep up
(the steps cost more than real time allows at this speed) the clock slips instead of bursting: it
never runs more than ``max_lag_wall_s`` behind, and it reports the speed actually achieved.
``speed = inf`` runs the physics as fast as the CPU allows (the benchmark's setting).

The wall clock is injected (``wall=``), so the pacing arithmetic is tested without sleeping.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable


@dataclass(frozen=True)
class ClockConfig:
    """Pacing parameters."""

    speed: float = 1.0
    """Speed factor K: sim seconds per wall second (1 = real time, PX4's tests use 20; inf = free run)."""
    max_lag_wall_s: float = 0.25
    """The most the sim may trail its schedule before it gives the time up (wall seconds)."""

    def __post_init__(self) -> None:
        if not (self.speed > 0) or math.isnan(self.speed):
            raise ValueError(f"speed factor must be positive, got {self.speed}")
        if math.isfinite(self.speed) and not 0.1 <= self.speed <= 1000.0:
            raise ValueError(f"speed factor must be in [0.1, 1000] (or inf), got {self.speed}")
        if not (math.isfinite(self.max_lag_wall_s) and self.max_lag_wall_s > 0):
            raise ValueError(f"ClockConfig.max_lag_wall_s must be positive, got {self.max_lag_wall_s}")


class SimClock:
    """Sim time in fixed steps of ``dt_s``, with the pacing schedule of a speed factor."""

    def __init__(self, dt_s: float, cfg: ClockConfig | None = None,
                 wall: Callable[[], float] = time.perf_counter) -> None:
        if not (math.isfinite(dt_s) and dt_s > 0):
            raise ValueError(f"step length must be positive, got {dt_s}")
        self.dt_s = dt_s
        self.cfg = cfg or ClockConfig()
        self._wall = wall
        self.steps = 0
        self._wall0 = wall()
        self._sim0 = 0.0
        self._start_wall = self._wall0
        self.slipped_s = 0.0
        """Sim seconds given up because the machine could not keep up."""

    @property
    def t_s(self) -> float:
        """Sim time since boot, seconds (a whole number of steps)."""
        return self.steps * self.dt_s

    @property
    def speed(self) -> float:
        return self.cfg.speed

    def advance(self) -> float:
        """Count one physics step; returns the new sim time."""
        self.steps += 1
        return self.t_s

    def due_steps(self) -> int:
        """Steps to run now to be back on schedule (large when free-running)."""
        if not math.isfinite(self.cfg.speed):
            return 1 << 30
        now = self._wall()
        target = self._sim0 + (now - self._wall0) * self.cfg.speed
        behind_s = target - self.t_s
        max_lag_sim = self.cfg.max_lag_wall_s * self.cfg.speed
        if behind_s > max_lag_sim:
            # Give up the time we cannot catch up: re-anchor the schedule.
            self.slipped_s += behind_s - max_lag_sim
            self._sim0 = self.t_s - max_lag_sim
            self._wall0 = now
            behind_s = max_lag_sim
        return max(0, int(behind_s / self.dt_s + 1e-9))

    def wait_wall_s(self) -> float:
        """Wall seconds until the next step falls due (0 when one is due)."""
        if not math.isfinite(self.cfg.speed):
            return 0.0
        next_sim = self.t_s + self.dt_s
        due_wall = self._wall0 + (next_sim - self._sim0) / self.cfg.speed
        return max(0.0, due_wall - self._wall())

    def achieved_speed(self) -> float:
        """Sim seconds per wall second since the clock started."""
        elapsed = self._wall() - self._start_wall
        return self.t_s / elapsed if elapsed > 0 else 0.0
