"""The failsafe state machines, driven by an injected clock (plain numbers: no sleeping)."""
import math

import pytest

from flight.sitl.failsafe import (FailsafeAction, Geofence, GeofenceConfig, LinkLossConfig,
                                  LinkLossFailsafe, LinkState)


def run_until(fs, t_from, t_to, dt=0.1, in_air=True):
    """Step the failsafe from t_from to t_to; returns [(time, action)] for every action emitted."""
    out = []
    n = int(round((t_to - t_from) / dt))
    for i in range(n + 1):
        t = t_from + i * dt
        action = fs.update(t, in_air)
        if action is not None:
            out.append((round(t, 6), action))
    return out


def test_no_failsafe_before_first_heartbeat():
    fs = LinkLossFailsafe(LinkLossConfig(loss_timeout_s=10, hold_delay_s=5))
    assert run_until(fs, 0, 100) == []
    assert fs.state is LinkState.NEVER_SEEN


def test_loss_holds_then_returns_after_delay():
    fs = LinkLossFailsafe(LinkLossConfig(loss_timeout_s=10, hold_delay_s=5, action=FailsafeAction.RTL))
    fs.heartbeat(1.0)
    actions = run_until(fs, 1.0, 30.0)
    # Hold on the first step past 10 s of silence, the action 5 s later, nothing else.
    assert actions == [(11.1, FailsafeAction.HOLD), (16.1, FailsafeAction.RTL)]
    assert fs.state is LinkState.LOST_ACTED


@pytest.mark.parametrize("action", [FailsafeAction.LAND, FailsafeAction.RTL])
def test_configured_action_is_used(action):
    fs = LinkLossFailsafe(LinkLossConfig(loss_timeout_s=2, hold_delay_s=1, action=action))
    fs.heartbeat(0.0)
    assert [a for _, a in run_until(fs, 0, 10)] == [FailsafeAction.HOLD, action]


def test_hold_only_action_emits_no_second_command():
    fs = LinkLossFailsafe(LinkLossConfig(loss_timeout_s=2, hold_delay_s=1, action=FailsafeAction.HOLD))
    fs.heartbeat(0.0)
    assert [a for _, a in run_until(fs, 0, 10)] == [FailsafeAction.HOLD]
    fs2 = LinkLossFailsafe(LinkLossConfig(loss_timeout_s=2, hold_delay_s=1, action=None))
    fs2.heartbeat(0.0)
    assert [a for _, a in run_until(fs2, 0, 10)] == [FailsafeAction.HOLD]


def test_heartbeats_keep_the_link():
    fs = LinkLossFailsafe(LinkLossConfig(loss_timeout_s=10, hold_delay_s=5))
    for t in range(0, 100, 9):
        fs.heartbeat(float(t))
        assert run_until(fs, t, t + 9 - 0.1) == []
    assert fs.state is LinkState.OK


def test_link_back_during_hold_cancels_the_action():
    fs = LinkLossFailsafe(LinkLossConfig(loss_timeout_s=10, hold_delay_s=5))
    fs.heartbeat(0.0)
    assert run_until(fs, 0, 12) == [(10.1, FailsafeAction.HOLD)]
    fs.heartbeat(12.0)
    assert fs.state is LinkState.OK
    assert run_until(fs, 12, 21.9) == []  # no return: the operator is back


def test_on_the_ground_nothing_happens_and_takeoff_later_triggers():
    fs = LinkLossFailsafe(LinkLossConfig(loss_timeout_s=10, hold_delay_s=5))
    fs.heartbeat(0.0)
    assert run_until(fs, 0, 50, in_air=False) == []
    assert fs.update(50.0, True) is FailsafeAction.HOLD  # airborne with a dead link


def test_landing_during_hold_stops_the_countdown():
    fs = LinkLossFailsafe(LinkLossConfig(loss_timeout_s=1, hold_delay_s=5))
    fs.heartbeat(0.0)
    assert fs.update(1.5, True) is FailsafeAction.HOLD
    assert fs.update(10.0, False) is None


def test_bad_inputs_raise():
    with pytest.raises(ValueError, match="loss_timeout_s"):
        LinkLossConfig(loss_timeout_s=0)
    with pytest.raises(ValueError, match="hold_delay_s"):
        LinkLossConfig(hold_delay_s=math.nan)
    with pytest.raises(ValueError, match="action"):
        LinkLossConfig(action="return")
    fs = LinkLossFailsafe()
    with pytest.raises(ValueError, match="finite"):
        fs.heartbeat(math.inf)
    with pytest.raises(ValueError, match="finite"):
        fs.update(math.nan, True)


def test_geofence():
    fence = Geofence(GeofenceConfig(max_radius_m=100, max_alt_m=50, min_alt_m=2))
    assert fence.violation(60, 60, 30) is None
    assert "beyond the 100 m fence" in fence.violation(80, 80, 30)
    assert "ceiling" in fence.violation(0, 0, 50.5)
    assert "floor" in fence.violation(0, 0, 1.0)
    assert "finite" in fence.violation(math.nan, 0, 10)
    open_fence = Geofence(GeofenceConfig(max_radius_m=0, max_alt_m=0, min_alt_m=0))
    assert open_fence.violation(1e5, 0, 1e4) is None
    with pytest.raises(ValueError, match="min_alt_m"):
        GeofenceConfig(max_alt_m=10, min_alt_m=20)
    with pytest.raises(ValueError, match="max_radius_m"):
        GeofenceConfig(max_radius_m=-1)
