"""The SITL vehicle's MAVLink handling under random and mutated input, in process, over real UDP.

Each case sends a few packets from a raw pymavlink peer: commands (COMMAND_LONG and COMMAND_INT)
with known and unknown ids and random parameters (NaN, ±inf, huge, negative), parameter
reads and writes with random names, types and values, mission-protocol messages, and byte
strings (random, or a valid packet with bytes flipped, cut or inserted). The vehicle then steps.
What must hold: no handler bug (the catch-all that turns an exception into a FAILED ack never
fires), every command answered with an ACK, the physics state finite, and afterwards the vehicle
still heartbeats and obeys a command.
"""
import math
import socket
import time

from hypothesis import given
from hypothesis import strategies as st

from flight.sitl.modes import Result
from tests.flight.sitl.helpers import RawPeer, make_vehicle
from tests.fuzz.settings import FUZZ, Count

NAN = math.nan
TEMPLATES = {     # a valid parameter vector per supported command; a case mutates some of its entries
    20: [0.0] * 7, 21: [0, 0, 0, NAN, NAN, NAN, NAN], 22: [0, 0, 0, NAN, NAN, NAN, 30.0],
    176: [1, 4, 3, 0, 0, 0, 0], 178: [1, 5.0, -1, 0, 0, 0, 0], 192: [-1, 1, 0, NAN, 47.3977, 8.5456, 520.0],
    400: [1, 0, 0, 0, 0, 0, 0], 511: [0, 1e6, 0, 0, 0, 0, 0], 512: [148, 0, 0, 0, 0, 0, 0], 520: [1, 0, 0, 0, 0, 0, 0],
}
KNOWN = sorted(TEMPLATES)
WILD = st.one_of(st.sampled_from([NAN, math.inf, -math.inf]), st.sampled_from([0.0, 1.0, -1.0, -2.0, 1e30, 21196.0]),
                 st.floats(width=32), st.integers(-1000, 100_000).map(float))
FLOATS = WILD
PARAM_NAMES = st.one_of(st.sampled_from(["NAV_DLL_ACT", "COM_DL_LOSS_T", "COM_FAIL_ACT_T", "MIS_TAKEOFF_ALT",
                                         "GF_MAX_HOR_DIST", "GF_MAX_VER_DIST", "GF_ACTION", "MPC_XY_CRUISE",
                                         "COM_DISARM_PRFLT", "MAV_SYS_ID", "NOPE"]),
                        st.text(st.characters(codec="ascii"), max_size=16))


def _command(peer, draw):
    cmd = draw(st.one_of(st.sampled_from(KNOWN), st.sampled_from(KNOWN), st.integers(0, 65535)))
    target = draw(st.sampled_from([(1, 1), (1, 1), (0, 0), (1, 0), (2, 1), (1, 190)]))
    p = list(TEMPLATES.get(cmd, [0.0] * 7))
    for i in range(7):
        if draw(st.integers(0, 3)) == 0:          # each entry kept valid three times in four
            p[i] = draw(WILD)
    if draw(st.booleans()):
        return cmd, target, peer.mav.command_long_encode(*target, cmd, draw(st.integers(0, 255)), *p)
    frame = draw(st.sampled_from([0, 3, 5, 6, 11, 200]))
    x, y = (draw(st.integers(-2**31, 2**31 - 1)) for _ in range(2))
    return cmd, target, peer.mav.command_int_encode(*target, frame, cmd, 0, 0, *p[:4], x, y, p[6])


@st.composite
def batches(draw, peer):
    out = []
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["command"] * 5 + ["param", "mission", "bytes", "mutated"]))
        if kind == "command":
            out.append(("command",) + _command(peer, draw))
        elif kind == "param":
            name = draw(PARAM_NAMES).encode("ascii")[:16]
            ptype = draw(st.integers(0, 12))
            if draw(st.booleans()):
                msg = peer.mav.param_set_encode(1, 1, name, draw(FLOATS), ptype)
            else:
                msg = peer.mav.param_request_read_encode(1, 1, name, draw(st.integers(-1, 300)))
            out.append(("msg", msg))
        elif kind == "mission":
            mtype = draw(st.integers(0, 255))
            msg = draw(st.sampled_from([
                peer.mav.mission_request_list_encode(1, 1, mtype),
                peer.mav.mission_count_encode(1, 1, draw(st.integers(0, 65535)), mtype),
                peer.mav.mission_clear_all_encode(1, 1, mtype),
                peer.mav.mission_request_int_encode(1, 1, draw(st.integers(0, 65535)), mtype),
                peer.mav.mission_ack_encode(1, 1, draw(st.integers(0, 255)), mtype)]))
            out.append(("msg", msg))
        elif kind == "bytes":
            out.append(("raw", draw(st.binary(max_size=300))))
        else:
            _, _, msg = _command(peer, draw)
            data = bytearray(msg.pack(peer.mav))
            for _ in range(draw(st.integers(1, 4))):
                i = draw(st.integers(0, len(data) - 1))
                op = draw(st.sampled_from(["flip", "cut", "insert"]))
                if op == "flip":
                    data[i] ^= draw(st.integers(1, 255))
                elif op == "cut":
                    del data[i:]
                    if not data:
                        data = bytearray(b"\xfd")
                else:
                    data.insert(i, draw(st.integers(0, 255)))
            out.append(("raw", bytes(data)))
    return out


def _drain(sock) -> list:
    got = []
    while True:
        try:
            got.append(sock.recvfrom(65535)[0])
        except (BlockingIOError, socket.timeout):
            return got


def test_random_and_mutated_mavlink_never_breaks_the_vehicle():
    v = make_vehicle()                          # stepped by hand, as fast as it goes
    peer = RawPeer(v.endpoint.local_port)
    peer.sock.setblocking(False)
    peer.send(peer.mav.heartbeat_encode(6, 8, 0, 0, 0))
    v.poll()
    count = Count()
    bugs: list[str] = []
    seen = [0, 0]                               # commands handled: unknown, supported
    original = v._command

    def watched(msg, src):                      # the command path as it is, with its ACK checked
        seen[msg.command in TEMPLATES] += 1
        before = v.acks_sent
        original(msg, src)
        if v.acks_sent != before + 1:
            bugs.append(f"command {msg.command}: no ACK")

    v._command = watched
    texts = []
    status_text = v.status_text
    v.status_text = lambda text, *a, **kw: (texts.append(text), status_text(text, *a, **kw))
    try:
        @FUZZ
        @given(st.data())
        def case(data):
            batch = data.draw(batches(peer))
            texts.clear()
            for item in batch:
                if item[0] == "raw":
                    peer.send_raw(item[1])
                else:
                    peer.send(item[-1])
            time.sleep(0)
            v.poll()
            for _ in range(3):
                v.step()
            _drain(peer.sock)
            s = v.state
            assert all(math.isfinite(x) for x in (s.north_m, s.east_m, s.up_m)), (batch, s)
            count.cases += 1
            failed = [t for t in texts if " failed: " in t]
            assert not failed, (failed, batch)

        case()
    finally:
        v._command = original
    assert not bugs, bugs[:5]
    print(f"fuzz sitl: {count.cases} cases, commands handled: {seen[1]} supported, {seen[0]} unknown, "
          f"{v.endpoint.bad_packets} bad packets")
    # the commands reached their handlers: about one supported command per two cases is typical,
    # but the draws are random (146 of 300 failed a bar of half once), so the bar is a quarter
    assert seen[1] >= count.cases // 4 and seen[0] > 0, seen
    assert count.cases >= 100, count.summary()
    assert v.endpoint.bad_packets > 0                  # the mutated frames did reach the parser
    # afterwards: heartbeats come back at the default rate and a command is obeyed (read as they
    # come: the fuzz may have set streams to thousands per second, more than a socket buffers)
    # A command unanswered is sent again, as a ground station does (MAVLink's command protocol):
    # on a loaded machine one datagram among the fuzzed streams' can be dropped by a full buffer.
    peer.send(peer.mav.command_long_encode(1, 1, 511, 0, 0, 0, 0, 0, 0, 0, 0))   # HEARTBEAT at its default
    got = []
    t0, asked_at = v.t_s, -1.0
    while v.t_s - t0 < 3.0:
        if "AUTOPILOT_VERSION" not in (m.get_type() for m in got) and v.t_s - asked_at >= 0.5:
            peer.send(peer.mav.command_long_encode(1, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0))  # AUTOPILOT_VERSION
            asked_at = v.t_s
        v.step()
        v.poll()
        for data in _drain(peer.sock):
            got.extend(m for m in (peer.rx.parse_buffer(data) or []) if m.get_type() != "BAD_DATA")
    kinds = [m.get_type() for m in got]
    assert kinds.count("HEARTBEAT") >= 2 and "AUTOPILOT_VERSION" in kinds, sorted(set(kinds))
    acks = [m for m in got if m.get_type() == "COMMAND_ACK" and m.command == 512]
    assert acks and acks[-1].result == int(Result.ACCEPTED)
    peer.close()
    v.endpoint.close()
