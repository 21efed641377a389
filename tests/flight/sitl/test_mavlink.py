"""The vehicle's MAVLink 2 endpoint against a raw pymavlink peer over real UDP.

The vehicle runs in a thread at speed 10; the peer speaks bytes, so it can also send what MAVSDK
never would (unknown commands, NaNs, garbage, wrong targets).
"""
import math
import struct
import time

import pytest

from flight.sitl.params import MAV_PARAM_TYPE_INT32, MAV_PARAM_TYPE_REAL32, pack_int32, unpack_int32
from flight.sitl.telemetry import DEFAULT_RATES_HZ, MAV_SYS_STATUS_GEOFENCE
from tests.flight.sitl.helpers import RawPeer, make_vehicle

ACCEPTED, DENIED, UNSUPPORTED = 0, 2, 3
NAN = math.nan


@pytest.fixture(scope="module")
def sitl():
    v = make_vehicle(speed=10.0).start()
    peer = RawPeer(v.endpoint.local_port)
    peer.send(peer.mav.heartbeat_encode(6, 8, 0, 0, 0))  # a GCS heartbeat makes us a peer
    yield v, peer
    peer.close()
    v.stop()


def command(peer, cmd, *params, target=(1, 1)):
    p = list(params) + [NAN] * (7 - len(params))
    peer.inbox.clear()
    peer.send(peer.mav.command_long_encode(target[0], target[1], cmd, 0, *p))
    return peer.wait_for("COMMAND_ACK", lambda m: m.command == cmd)


def test_heartbeat_is_a_px4_quadrotor_in_hold(sitl):
    v, peer = sitl
    hb = peer.wait_for("HEARTBEAT", lambda m: m.get_srcSystem() == 1)
    assert hb.get_srcComponent() == 1 and hb.autopilot == 12 and hb.type == 2
    assert hb.base_mode & 1 and not hb.base_mode & 128
    assert hb.custom_mode == (4 << 16) | (3 << 24)


def test_timestamps_are_sim_time(sitl):
    v, peer = sitl
    peer.drain()  # what queued before the test: its read time says nothing of when it was sent
    peer.inbox.clear()
    first = peer.wait_for("ATTITUDE")      # may have waited in the socket: its receipt time is late
    a = peer.wait_for("ATTITUDE", lambda m: m.time_boot_ms > first.time_boot_ms)
    b = peer.wait_for("ATTITUDE", lambda m: m.time_boot_ms > a.time_boot_ms + 10_000)
    # both ends timed on receipt while the test was already reading, and 1 wall second apart, so a
    # reader scheduled late on a loaded machine (a tenth of a second) moves the ratio by about 10 %
    ratio = (b.time_boot_ms - a.time_boot_ms) / 1000.0 / (b.rx_monotonic - a.rx_monotonic)
    assert 6.0 < ratio < 12.0, f"sim/wall {ratio:.1f} at speed 10"
    assert abs(b.time_boot_ms / 1000.0 - v.t_s) < 1.0


def test_unknown_command_is_unsupported_and_targeted_at_the_sender(sitl):
    v, peer = sitl
    w0 = time.monotonic()
    ack = command(peer, 31010, 1, 2, 3)
    assert ack.result == UNSUPPORTED
    assert (ack.target_system, ack.target_component) == (250, 190)
    assert time.monotonic() - w0 < 0.5  # MAVSDK waits 0.5 s per try


@pytest.mark.parametrize("cmd,params,result", [
    (400, (NAN,), DENIED),             # arm with no 0/1
    (400, (7.0,), DENIED),
    (176, (0.0, 4.0, 3.0), DENIED),    # DO_SET_MODE without the custom-mode flag
    (176, (1.0, 3.0, 0.0), DENIED),    # POSCTL needs a pilot
    (176, (1.0, 4.0, 4.0), DENIED),    # MISSION: no mission here
    (178, (1.0, NAN), DENIED),         # DO_CHANGE_SPEED to NaN
    (178, (9.0, 5.0), DENIED),         # unknown speed type
    (512, (99999.0,), DENIED),         # REQUEST_MESSAGE for something we do not send
    (511, (77.0, 1e6), DENIED),        # SET_MESSAGE_INTERVAL for a message we do not stream
    (192, (NAN, 1, NAN, NAN, 95.0, 8.5, 500.0), DENIED),   # latitude out of range
    (192, (NAN, 1, NAN, NAN, NAN, 8.5, 500.0), DENIED),    # only one of lat/lon
    (21, (), ACCEPTED),                # land while on the ground: nothing to do
    (20, (), DENIED),                  # return while on the ground
    (22, (), DENIED),                  # take off disarmed
])
def test_bad_or_impossible_commands_are_answered(sitl, cmd, params, result):
    v, peer = sitl
    assert command(peer, cmd, *params).result == result
    assert not v.logic.armed


def test_command_int_with_unknown_frame_is_denied(sitl):
    v, peer = sitl
    peer.send(peer.mav.command_int_encode(1, 1, 17, 192, 0, 0, NAN, 1, NAN, NAN, 473977420, 85455940, 500.0))
    assert peer.wait_for("COMMAND_ACK", lambda m: m.command == 192).result == DENIED


def test_commands_for_other_systems_are_ignored(sitl):
    v, peer = sitl
    peer.send(peer.mav.command_long_encode(7, 1, 31010, 0, 0, 0, 0, 0, 0, 0, 0))
    acks = [m for m in peer.collect(0.4) if m.get_type() == "COMMAND_ACK"]
    assert acks == []


def test_garbage_does_not_stop_the_vehicle(sitl):
    v, peer = sitl
    bad_before = v.endpoint.bad_packets
    good = peer.mav.command_long_encode(1, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0).pack(peer.mav)
    corrupt = bytearray(good)
    corrupt[-1] ^= 0xFF  # checksum broken
    peer.send_raw(bytes(corrupt))
    peer.send_raw(b"\xfd\xff" + bytes(range(200)))  # a v2 start byte and nonsense
    peer.send_raw(good[:7])  # truncated
    peer.send_raw(b"")
    peer.send_raw(struct.pack("<Q", 0xDEADBEEF) * 100)
    assert command(peer, 512, 148).result == ACCEPTED  # still answering
    version = peer.wait_for("AUTOPILOT_VERSION")
    assert version.capabilities & 8  # COMMAND_INT
    assert v.endpoint.bad_packets > bad_before
    assert v._thread.is_alive()


def test_request_message_and_interval(sitl):
    v, peer = sitl
    assert command(peer, 512, 242).result == ACCEPTED
    home = peer.wait_for("HOME_POSITION")
    assert home.latitude == round(v.home[0] * 1e7) and home.altitude == round(v.home[2] * 1000)
    assert command(peer, 511, 24, 1e6).result == ACCEPTED  # GPS_RAW_INT at 1 Hz sim
    assert v.scheduler.interval_s(24) == pytest.approx(1.0)
    assert command(peer, 511, 24, 0).result == ACCEPTED  # back to the default
    assert v.scheduler.interval_s(24) == pytest.approx(0.1)


def test_health_bits_and_extended_state(sitl):
    v, peer = sitl
    st = peer.wait_for("SYS_STATUS")
    for bit in (1, 2, 4, 32, MAV_SYS_STATUS_GEOFENCE):     # the fence is on by default: present, enabled, healthy
        assert st.onboard_control_sensors_present & bit and st.onboard_control_sensors_health & bit
        assert st.onboard_control_sensors_enabled & bit
    assert peer.wait_for("EXTENDED_SYS_STATE").landed_state == 1  # on ground


def param_set(peer, name, wire, ptype):
    peer.inbox.clear()
    peer.send(peer.mav.param_set_encode(1, 1, name.encode(), wire, ptype))
    return peer.wait_for("PARAM_VALUE", lambda m: m.param_id == name)


def test_param_set_echo_rules(sitl):
    v, peer = sitl
    echo = param_set(peer, "MIS_TAKEOFF_ALT", 30.0, MAV_PARAM_TYPE_REAL32)
    assert (echo.param_value, echo.param_type) == (30.0, MAV_PARAM_TYPE_REAL32)
    assert v.params["MIS_TAKEOFF_ALT"] == 30.0
    echo = param_set(peer, "COM_DL_LOSS_T", pack_int32(15), MAV_PARAM_TYPE_INT32)
    assert echo.param_type == MAV_PARAM_TYPE_INT32 and unpack_int32(echo.param_value) == 15
    # Refused sets are answered with the unchanged value, so the sender sees the refusal.
    echo = param_set(peer, "MIS_TAKEOFF_ALT", 500.0, MAV_PARAM_TYPE_REAL32)
    assert echo.param_value == 30.0
    echo = param_set(peer, "COM_DL_LOSS_T", 20.0, MAV_PARAM_TYPE_REAL32)
    assert echo.param_type == MAV_PARAM_TYPE_INT32 and unpack_int32(echo.param_value) == 15
    echo = param_set(peer, "MIS_TAKEOFF_ALT", NAN, MAV_PARAM_TYPE_REAL32)
    assert echo.param_value == 30.0
    # A changed COM_DL_LOSS_T reaches the failsafe (never below 3 missed heartbeats at ×10).
    assert v.failsafe.cfg.loss_timeout_s == 30.0
    param_set(peer, "COM_DL_LOSS_T", pack_int32(40), MAV_PARAM_TYPE_INT32)
    assert v.failsafe.cfg.loss_timeout_s == 40.0


def test_param_read_list_and_unknown(sitl):
    v, peer = sitl
    peer.send(peer.mav.param_request_read_encode(1, 1, b"MPC_XY_CRUISE", -1))
    assert peer.wait_for("PARAM_VALUE", lambda m: m.param_id == "MPC_XY_CRUISE").param_value == 5.0
    peer.send(peer.mav.param_request_list_encode(1, 1))
    names = {m.param_id for m in peer.collect(0.5) if m.get_type() == "PARAM_VALUE"}
    assert names == {v.params.name_at(i) for i in range(len(v.params))}
    peer.send(peer.mav.param_request_read_encode(1, 1, b"NO_SUCH_PARAM", -1))
    peer.send(peer.mav.param_request_read_encode(1, 1, b"", 999))
    assert [m for m in peer.collect(0.3) if m.get_type() == "PARAM_VALUE"] == []


def count_from_vehicle(peer, kind, wall_s):
    return sum(1 for m in peer.collect(wall_s) if m.get_type() == kind and m.get_srcSystem() == 1)


@pytest.mark.parametrize("msg_id,kind,restart_us,at_least", [
    (0, "HEARTBEAT", 0, 2),            # (HEARTBEAT, 0): the default 1 Hz sim, ≈ 4 per 0.4 wall s at ×10
    (0, "HEARTBEAT", 200_000, 8),      # a positive interval: 5 Hz sim, ≈ 20
    (30, "ATTITUDE", 100_000, 15),     # another stream: 10 Hz sim, ≈ 40
])
def test_a_stopped_stream_comes_back(sitl, msg_id, kind, restart_us, at_least):
    v, peer = sitl
    try:
        assert command(peer, 511, msg_id, -1).result == ACCEPTED
        peer.collect(0.05)  # what was already on its way
        assert count_from_vehicle(peer, kind, 0.3) == 0
        assert command(peer, 511, msg_id, restart_us).result == ACCEPTED
        assert count_from_vehicle(peer, kind, 0.4) >= at_least
    finally:
        command(peer, 511, msg_id, 0)


def test_every_stream_stopped_then_the_heartbeat_restarted(sitl):
    v, peer = sitl
    streams = sorted(DEFAULT_RATES_HZ)
    try:
        for msg_id in streams:
            assert command(peer, 511, msg_id, -1).result == ACCEPTED
        peer.collect(0.05)
        assert [m for m in peer.collect(0.3) if m.get_srcSystem() == 1] == []  # silent
        assert command(peer, 511, 0, 0).result == ACCEPTED
        assert count_from_vehicle(peer, "HEARTBEAT", 0.4) >= 2
    finally:
        for msg_id in streams:
            command(peer, 511, msg_id, 0)


MISSION_ACCEPTED, MISSION_ERROR, MISSION_UNSUPPORTED, MISSION_INVALID = 0, 1, 3, 5


def mission_ack(peer, msg):
    peer.inbox.clear()
    peer.send(msg)
    return peer.wait_for("MISSION_ACK")


@pytest.mark.parametrize("mission_type", [0, 1, 2])  # mission, fence, rally
def test_mission_lists_are_answered_empty(sitl, mission_type):
    v, peer = sitl
    peer.send(peer.mav.mission_request_list_encode(1, 1, mission_type))
    count = peer.wait_for("MISSION_COUNT", lambda m: m.mission_type == mission_type)
    assert count.count == 0
    assert (count.target_system, count.target_component) == (250, 190)  # the requester


def test_mission_upload_is_refused_with_a_reason(sitl):
    v, peer = sitl
    ack = mission_ack(peer, peer.mav.mission_count_encode(1, 1, 3, 1))  # 3 fence items
    assert (ack.type, ack.mission_type) == (MISSION_UNSUPPORTED, 1)
    assert (ack.target_system, ack.target_component) == (250, 190)
    text, _ = peer.wait_for_text(lambda t: "upload" in t)
    assert text == "fence upload of 3 items refused: this vehicle flies commands, it stores no plans"
    item = peer.mav.mission_item_int_encode(1, 1, 0, 6, 16, 0, 1, 0, 0, 0, 0, 473977420, 85455940, 30.0, 1)
    assert mission_ack(peer, item).type == MISSION_ERROR  # items without an upload under way
    assert "no fence upload in progress" in peer.wait_for_text(lambda t: "MISSION_ITEM_INT" in t)[0]
    peer.send(peer.mav.mission_request_list_encode(1, 1, 1))
    assert peer.wait_for("MISSION_COUNT", lambda m: m.mission_type == 1).count == 0  # still empty


def test_empty_upload_clear_and_unknown_type(sitl):
    v, peer = sitl
    assert mission_ack(peer, peer.mav.mission_count_encode(1, 1, 0, 0)).type == MISSION_ACCEPTED
    for mission_type in (0, 1, 2, 255):
        ack = mission_ack(peer, peer.mav.mission_clear_all_encode(1, 1, mission_type))
        assert (ack.type, ack.mission_type) == (MISSION_ACCEPTED, mission_type)
    ack = mission_ack(peer, peer.mav.mission_request_list_encode(1, 1, 7))
    assert (ack.type, ack.mission_type) == (MISSION_INVALID, 7)
    assert "mission type 7 is unknown" in peer.wait_for_text(lambda t: "type 7" in t)[0]
    assert mission_ack(peer, peer.mav.mission_request_int_encode(1, 1, 0, 0)).type == MISSION_ERROR
    peer.inbox.clear()
    peer.send(peer.mav.mission_request_list_encode(9, 1, 0))  # another system's
    assert [m for m in peer.collect(0.3) if m.get_type() == "MISSION_COUNT"] == []


def test_long_statustext_arrives_in_chunks(sitl):
    v, peer = sitl
    assert command(peer, 176, 1.0, 4.0, 4.0).result == DENIED  # AUTO.MISSION: a long reason
    text, parts = peer.wait_for_text(lambda t: t.startswith("DO_SET_MODE"))
    assert text == "DO_SET_MODE: AUTO sub-mode 4 is not supported (hold 3, take-off 2, return 5, land 6)"
    assert [m.chunk_seq for m in parts] == [0, 1] and parts[0].id == parts[1].id != 0
    assert len(parts[0].text) == 50
    assert command(peer, 31010).result == UNSUPPORTED  # a short reason: one message, id 0
    text, parts = peer.wait_for_text(lambda t: "31010" in t)
    assert text == "command 31010 is not supported" and [(m.id, m.chunk_seq) for m in parts] == [(0, 0)]
