"""Auto-disarm on the ground (PX4's COM_DISARM_PRFLT and COM_DISARM_LAND), driven by an injected
clock: the mode logic is stepped with hand-made vehicle states and plain sim times."""
import pytest

from flight.sitl.control import ControlConfig, SetpointShaper
from flight.sitl.dynamics import VehicleState
from flight.sitl.modes import Mode, ModeLogic, Result
from flight.sitl.params import ParamStore

DT_S = 0.1


def state(t_s: float, up_m: float = 0.0, on_ground: bool = True) -> VehicleState:
    return VehicleState(t_s, 0.0, 0.0, -up_m, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                        47.4, 8.5, 500.0 + up_m, on_ground)


def mode_logic(**params) -> ModeLogic:
    return ModeLogic(SetpointShaper(ControlConfig()), ParamStore(params))


def run(logic: ModeLogic, t_from_s: float, t_to_s: float, **state_kw) -> list[tuple[float, str]]:
    """Tick from t_from to t_to (excluded) every DT_S; the notices, with the time each came."""
    out = []
    for i in range(int(round((t_to_s - t_from_s) / DT_S))):
        t = round(t_from_s + i * DT_S, 6)
        notice = logic.tick(state(t, **state_kw), t)
        if notice is not None:
            out.append((t, notice))
    return out


def test_armed_and_left_on_the_ground_disarms_after_com_disarm_prflt():
    logic = mode_logic()  # PX4 default COM_DISARM_PRFLT = 10 s
    assert logic.arm(state(0.0))[0] is Result.ACCEPTED
    notices = run(logic, 0.0, 30.0)
    assert [t for t, _ in notices] == [10.0]
    assert "COM_DISARM_PRFLT" in notices[0][1] and "10 s" in notices[0][1]
    assert not logic.armed and logic.mode is Mode.HOLD


@pytest.mark.parametrize("delay_s,expect_t", [(3.0, 3.0), (0.5, 0.5), (0.0, None), (-1.0, None)])
def test_the_delay_follows_the_parameter_and_zero_or_less_turns_it_off(delay_s, expect_t):
    logic = mode_logic(COM_DISARM_PRFLT=delay_s)
    logic.arm(state(0.0))
    notices = run(logic, 0.0, 100.0)
    assert [t for t, _ in notices] == ([expect_t] if expect_t is not None else [])
    assert logic.armed is (expect_t is None)


def test_a_take_off_in_time_stops_the_countdown():
    logic = mode_logic(MIS_TAKEOFF_ALT=10.0)
    logic.arm(state(0.0))
    assert run(logic, 0.0, 9.0) == []
    assert logic.takeoff(state(9.0))[0] is Result.ACCEPTED
    assert run(logic, 9.0, 60.0, up_m=10.0, on_ground=False) == []
    assert logic.armed and logic.in_air


def test_re_arming_starts_a_new_countdown():
    logic = mode_logic()
    logic.arm(state(0.0))
    run(logic, 0.0, 5.0)
    assert logic.disarm(state(5.0))[0] is Result.ACCEPTED
    run(logic, 5.0, 6.0)
    logic.arm(state(6.0))
    assert [t for t, _ in run(logic, 6.0, 30.0)] == [16.0]


def test_the_wall_time_floor_lengthens_but_never_shortens_the_delay():
    logic = mode_logic()
    logic.preflight_disarm_floor_s = 40.0  # what the SITL sets at speed 20 (2 wall s × 20)
    logic.arm(state(0.0))
    assert [t for t, _ in run(logic, 0.0, 60.0)] == [40.0]
    logic = mode_logic(COM_DISARM_PRFLT=-1.0)
    logic.preflight_disarm_floor_s = 40.0
    logic.arm(state(0.0))
    assert run(logic, 0.0, 60.0) == []  # off stays off


def test_after_a_flight_com_disarm_land_applies_not_the_pre_flight_timeout():
    logic = mode_logic(MIS_TAKEOFF_ALT=5.0, COM_DISARM_LAND=2.0)
    logic.arm(state(0.0))
    logic.takeoff(state(1.0))
    assert run(logic, 1.0, 20.0, up_m=5.0, on_ground=False) == []
    assert logic.land(state(20.0, up_m=5.0, on_ground=False))[0] is Result.ACCEPTED
    notices = run(logic, 20.0, 30.0)  # on the ground from t = 20 s: touchdown counts after 0.3 s
    assert len(notices) == 1 and "COM_DISARM_LAND" in notices[0][1]
    assert notices[0][0] == pytest.approx(20.0 + 0.3 + 2.0, abs=DT_S + 1e-9)
    assert not logic.armed
