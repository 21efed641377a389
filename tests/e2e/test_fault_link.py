"""Faults on the Zenoh side of one whole SITL mission, every part real and in its own process
(``curiosity sitl``, ``curiosity fly``, ``curiosity operator --auto``; MAVLink over real UDP through
the test's relay, which here only watches; Zenoh on loopback, multicast scouting off): the operator
killed with SIGKILL while a request waits for it, the same operator (a Zenoh peer the daemon
connects to) started again on its endpoint, then the log's file filling up.

The full disk is a file-size limit (``RLIMIT_FSIZE``, set on the running daemon with
``prlimit``) a little above the log's size at that moment: the next chunk's write fails with
EFBIG as a full disk's fails with ENOSPC, portably and without root. (A small tmpfs would need
root or a user namespace, which CI may not have.) The test joins Zenoh as a fourth peer that only
listens: the requests the daemon sends and its status.
"""
import json
import os
import resource
import signal
import threading
import time

import pytest

from hil.demo import ManagedProcess, _free_udp_port
from hil.link.keys import VehicleKeys
from hil.link.payloads import decode_request
from hil.link.session import free_endpoint, open_session
from hil.link.status import decode_status
from logs.reader import read_log
from tests.e2e.fault_rig import MavlinkRelay, logged, start_fly, start_sitl, steps_in, wait_wall

SPEED = 3.0
KEYS = VehicleKeys("sitl")


class Listener:
    """The test's Zenoh peer: requests (wall time, request) and statuses (wall time, status); it can
    have a process killed the moment a request arrives."""

    def __init__(self, session):
        self.requests, self.statuses = [], []
        self.kill_on_request = None
        self.killed = threading.Event()
        self.killed_request = None
        self._subs = [session.declare_subscriber(KEYS.annotation_request, self._on_request),
                      session.declare_subscriber(KEYS.status, self._on_status)]

    def _on_request(self, sample):
        req = decode_request(bytes(sample.payload.to_bytes()))
        self.requests.append((time.monotonic(), req))
        proc, self.kill_on_request = self.kill_on_request, None
        if proc is not None:
            os.killpg(proc.pid, signal.SIGKILL)          # mid-request: the operator has it, no answer yet
            self.killed_request = req
            self.killed.set()

    def _on_status(self, sample):
        self.statuses.append((time.monotonic(), decode_status(bytes(sample.payload.to_bytes()))))

    def last(self):
        return self.statuses[-1][1] if self.statuses else None


def start_operator(out, listen, sitl_ep, name):
    return ManagedProcess(name, ["operator", "--auto", "--name", "auto", "--speed", f"{SPEED:g}", "--click-s", "3",
                                 "--status-every", "0", "--listen", listen, "--connect", sitl_ep], out, ready="online")


def replies(path, status="accepted"):
    try:
        return [m for _, m in read_log(path, topics=("/annotation/reply",)).messages["/annotation/reply"]
                if m["status"] == status]
    except Exception:        # noqa: BLE001 - not there yet
        return []


@pytest.mark.slow
def test_operator_killed_mid_request_restarted_and_then_a_full_disk(tmp_path):
    port, sitl_ep, daemon_ep, op_ep = _free_udp_port(), free_endpoint(), free_endpoint(), free_endpoint()
    relay = MavlinkRelay(port)
    log_path, stats_path = tmp_path / "mission.mcap", tmp_path / "stats.json"
    config = tmp_path / "daemon.toml"
    config.write_text("[mission]\nseconds = 600\noperator_wait_s = 60\nrequest_deadline_s = 5\non_stop = 'land'\n")
    procs = []
    try:
        procs.append(start_sitl(tmp_path, SPEED, relay, sitl_ep))
        operator = start_operator(tmp_path, op_ep, sitl_ep, "operator")
        procs.append(operator)
        with open_session(connect=[daemon_ep]) as session:
            peer = Listener(session)
            daemon = start_fly(tmp_path, "daemon", config, port, daemon_ep, [sitl_ep, op_ep],
                               ("--log", str(log_path), "--stats", str(stats_path)))
            procs.append(daemon)
            wait_wall(lambda: replies(log_path), 180, "a first answered request")

            # the operator killed while a request waits for its answer
            peer.kill_on_request = operator.proc
            assert peer.killed.wait(120), "no request after the first answer"
            killed_at, rid = time.monotonic(), peer.killed_request.request_id
            wait_wall(lambda: logged(log_path, f"request {rid}: timeout"), 60, "the request to expire")
            n = steps_in(log_path)
            wait_wall(lambda: steps_in(log_path) >= n + 3, 120, "three steps with nobody online")
            assert [r for t, r in peer.requests if t > killed_at + 1.0] == [], "asked while nobody was online"
            assert peer.last().operators == ()

            # the same Zenoh peer back on its endpoint: the daemon reconnects and asks again
            again = start_operator(tmp_path, op_ep, sitl_ep, "operator-again")
            procs.append(again)
            back_at = time.monotonic()
            wait_wall(lambda: peer.last().operators == ("auto",), 30, "the daemon to see the operator again")
            reconnect_s = time.monotonic() - back_at
            wait_wall(lambda: any(t > back_at for t, _ in peer.requests), 120, "a request after the restart")
            asked = [r.request_id for t, r in peer.requests if t > back_at]
            wait_wall(lambda: {m["request_id"] for m in replies(log_path)} & set(asked), 60, "an answer")
            outage = [t for t, _ in peer.statuses if killed_at <= t <= time.monotonic()]
            gaps = [b - a for a, b in zip(outage, outage[1:])]

            # the disk fills: a file-size limit a little above the log's size now
            size = log_path.stat().st_size
            resource.prlimit(daemon.proc.pid, resource.RLIMIT_FSIZE, (size + (256 << 10),) * 2)
            wait_wall(lambda: "MISSION LOG FAILED" in (peer.last().text or ""), 60, "the status to say so")
            step_at_fail = peer.last().step
            wait_wall(lambda: peer.last().step >= step_at_fail + 3, 120, "three steps with a full disk")
            assert "MISSION LOG FAILED" in peer.last().text
            os.kill(daemon.proc.pid, signal.SIGTERM)
            assert daemon.proc.wait(timeout=300) == 0, (tmp_path / "daemon.log").read_text()[-3000:]
            relay.wait_for(lambda: not relay.armed, 120, "disarm", SPEED)
    finally:
        for p in reversed(procs):
            p.stop()
        relay.close()
    print(f"reconnect {reconnect_s:.2f} s wall; status gaps max {max(gaps):.2f} s")
    # the decision loop never stalled: statuses (once a wall second, from the loop) kept coming
    assert reconnect_s < 15.0 and max(gaps) < 3.0, (reconnect_s, max(gaps))
    stderr = (tmp_path / "daemon.log").read_text()
    assert stderr.count("THE MISSION LOG FAILED") == 1, stderr[-2000:]
    stats = json.loads(stats_path.read_text())
    assert stats["log_failure"] and stats["log_errors"] > 0 and stats["steps"] >= step_at_fail + 3
    # what was flushed before the disk filled still reads, from its first message to the failure
    log = read_log(log_path, topics=("/log", "/annotation/reply"))
    assert not log.complete and log.counts["/policy/step"] <= step_at_fail + 1
    assert any(f"request {rid}: timeout" in m["message"] for _, m in log.messages["/log"])
    assert rid not in {m["request_id"] for _, m in log.messages["/annotation/reply"] if m["status"] == "accepted"}
