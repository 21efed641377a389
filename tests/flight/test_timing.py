"""The time model, pinned with hand-computed cases (paper §Timing; DESIGN.md §3)."""
import math

import pytest

from flight.geometry import DEFAULT_DISK
from flight.timing import (BACKWARD, FORWARD, LEFT, PLATFORM_A, PLATFORM_B, REQUEST, RIGHT, STAY,
                           PlatformProfile, TimingConfig, step_time_s, t_move_orbital_s, t_move_radial_s)

R_MIN, R_MAX, DR, DA = DEFAULT_DISK.r_min_m, DEFAULT_DISK.r_max_m, DEFAULT_DISK.dr_m, DEFAULT_DISK.dalpha_deg
A, B = TimingConfig(PLATFORM_A), TimingConfig(PLATFORM_B)

# By hand: 2π·51.9615·(12/360) = 10.8828 m and 2π·8.6603·(12/360) = 1.8138 m of arc; Δr = 8.6603 m.
HAND = {
    ("A", "orbit", "r_max"): 10.8828 / 2.5, ("A", "orbit", "r_min"): 1.8138 / 2.5, ("A", "radial"): 8.6603 / 2.5,
    ("B", "orbit", "r_max"): 10.8828 / 10.0, ("B", "orbit", "r_min"): 1.8138 / 10.0, ("B", "radial"): 8.6603 / 10.0,
}


def t(cfg, action, r, trained, annotated=True):
    return step_time_s(cfg, action, r_m=r, dr_m=DR, dalpha_deg=DA, trained=trained, annotated=annotated)


@pytest.mark.parametrize("cfg", [A, B], ids=["A", "B"])
def test_move_times_at_r_min_and_r_max(cfg):
    name = cfg.platform.name
    for action in (LEFT, RIGHT):
        assert t(cfg, action, R_MAX, False) == pytest.approx(HAND[(name, "orbit", "r_max")], rel=1e-4)
        assert t(cfg, action, R_MIN, False) == pytest.approx(HAND[(name, "orbit", "r_min")], rel=1e-4)
    for action in (FORWARD, BACKWARD):
        for r in (R_MIN, R_MAX):   # a blocked edge step costs the same as a real one
            assert t(cfg, action, r, False) == pytest.approx(HAND[(name, "radial")], rel=1e-4)


def test_training_during_a_move_takes_the_longer_of_the_two():
    assert t(A, LEFT, R_MAX, True) == pytest.approx(4.3531, rel=1e-4)      # the move dominates
    assert t(A, LEFT, R_MIN, True) == pytest.approx(0.72552, rel=1e-4)     # still the move (> 0.305)
    assert t(B, LEFT, R_MAX, True) == 2.5 and t(B, FORWARD, R_MIN, True) == 2.5   # training dominates
    tiny = TimingConfig(PlatformProfile("fast", s_a_mps=100.0, t_train_s=0.305))
    assert t(tiny, RIGHT, R_MIN, True) == 0.305


def test_request_and_stay():
    assert t(A, REQUEST, R_MAX, True) == pytest.approx(0.9 + 0.305)
    assert t(B, REQUEST, R_MAX, True) == pytest.approx(0.9 + 2.5)
    assert t(A, REQUEST, R_MAX, False, annotated=False) == pytest.approx(0.9)
    assert t(A, STAY, R_MAX, True) == pytest.approx(0.305)
    assert t(A, STAY, R_MAX, False) == pytest.approx(0.305)          # default idle = t_train
    assert t(TimingConfig(PLATFORM_A, t_idle_s=0.1), STAY, R_MAX, False) == pytest.approx(0.1)


def test_formulas():
    assert t_move_orbital_s(10.0, 36.0, 2.0) == pytest.approx(2 * math.pi * 10 / 10 / 2.0)
    assert t_move_radial_s(8.0, 4.0) == 2.0


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_non_positive_speeds_and_times_are_refused_at_the_call(bad):
    with pytest.raises(ValueError, match="s_a_mps"):
        PlatformProfile("x", s_a_mps=bad, t_train_s=1.0)
    with pytest.raises(ValueError, match="t_train_s"):
        PlatformProfile("x", s_a_mps=1.0, t_train_s=bad)
    with pytest.raises(ValueError, match="t_click_s"):
        TimingConfig(t_click_s=bad)
    with pytest.raises(ValueError, match="t_idle_s"):
        TimingConfig(t_idle_s=bad)


def test_unknown_action_and_platform():
    with pytest.raises(ValueError, match="action 6"):
        t(A, 6, R_MAX, False)
    with pytest.raises(ValueError, match="platform 'C'"):
        A.with_platform("C")


def test_each_kind_of_step_takes_its_own_extra_and_zero_is_the_papers_model():
    x = TimingConfig(PLATFORM_A, move_extra_s=0.2, stay_extra_s=0.05, request_extra_s=0.1)
    for action in (LEFT, RIGHT, FORWARD, BACKWARD):
        for trained in (False, True):
            assert t(x, action, R_MAX, trained) == pytest.approx(t(A, action, R_MAX, trained) + 0.2, abs=1e-12)
    assert t(x, STAY, R_MAX, True) == pytest.approx(0.305 + 0.05, abs=1e-12)
    assert t(x, STAY, R_MAX, False) == pytest.approx(0.305 + 0.05, abs=1e-12)
    assert t(x, REQUEST, R_MAX, True) == pytest.approx(0.9 + 0.305 + 0.1, abs=1e-12)
    assert t(x, REQUEST, R_MAX, True, annotated=False) == pytest.approx(0.9 + 0.1, abs=1e-12)
    assert t(TimingConfig(PLATFORM_A, 0.9, None, 0.0, 0.0, 0.0), LEFT, R_MAX, False) == t(A, LEFT, R_MAX, False)


@pytest.mark.parametrize("bad", [-0.1, math.nan, math.inf, True, "0.2"])
def test_a_bad_extra_is_refused_naming_it(bad):
    for name in ("move_extra_s", "stay_extra_s", "request_extra_s"):
        with pytest.raises(ValueError, match=name):
            TimingConfig(PLATFORM_A, **{name: bad})


def test_the_envs_step_extras_reach_its_time_model_and_bad_ones_are_refused():
    from policy.env import EnvConfig
    timing = EnvConfig(platform="B", step_extra_s=(0.3, 0.1, 0.2)).timing
    assert (timing.move_extra_s, timing.stay_extra_s, timing.request_extra_s) == (0.3, 0.1, 0.2)
    assert EnvConfig().timing == A
    for bad in ((0.1, 0.2), 0.2, (0.1, -1.0, 0.0)):
        with pytest.raises(ValueError, match="extra"):
            EnvConfig(step_extra_s=bad)
