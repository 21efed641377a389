"""Sim-clock pacing at a speed factor, with an injected wall clock."""
import math

import pytest

from flight.sitl.clock import ClockConfig, SimClock


class FakeWall:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def test_speed_factor_schedules_k_sim_seconds_per_wall_second():
    wall = FakeWall()
    clock = SimClock(0.004, ClockConfig(speed=10.0), wall=wall)
    assert clock.due_steps() == 0
    wall.t += 0.1  # 0.1 wall s at ×10 = 1 sim s = 250 steps
    n = clock.due_steps()
    assert n == 250
    for _ in range(n):
        clock.advance()
    assert clock.t_s == pytest.approx(1.0)
    assert clock.due_steps() == 0
    assert clock.wait_wall_s() == pytest.approx(0.0004)
    assert clock.achieved_speed() == pytest.approx(10.0)


def test_falling_behind_slips_instead_of_bursting():
    wall = FakeWall()
    clock = SimClock(0.004, ClockConfig(speed=1.0, max_lag_wall_s=0.25), wall=wall)
    wall.t += 5.0  # the process was stalled for 5 s
    assert clock.due_steps() == int(round(0.25 / 0.004))
    assert clock.slipped_s == pytest.approx(4.75)


def test_free_running_and_bad_speeds():
    clock = SimClock(0.004, ClockConfig(speed=math.inf))
    assert clock.due_steps() > 10**6 and clock.wait_wall_s() == 0.0
    for bad in (0.0, -1.0, math.nan, 5000.0):
        with pytest.raises(ValueError, match="speed factor"):
            ClockConfig(speed=bad)
    with pytest.raises(ValueError, match="step length"):
        SimClock(0.0)
