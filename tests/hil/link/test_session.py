"""Sessions: peer mode, multicast scouting off, explicit endpoints, closed on exit."""
import json

import pytest

from hil.link.session import (
    MESH_ENDPOINT, check_endpoint, free_endpoint, make_config, open_listening_session, open_session,
)


def test_config_is_peer_mode_with_multicast_scouting_off():
    conf = make_config(listen=["tcp/127.0.0.1:7000"], connect=["tcp/127.0.0.1:7001"])
    assert json.loads(conf.get_json("mode")) == "peer"
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False
    assert json.loads(conf.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7000"]
    assert json.loads(conf.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7001"]
    assert json.loads(make_config(connect=["tcp/127.0.0.1:7001"]).get_json("listen/endpoints")) == [MESH_ENDPOINT]


@pytest.mark.parametrize("endpoint", ["127.0.0.1:7447", "tcp/127.0.0.1", "tcp/127.0.0.1:70000", "http/x:1",
                                      "tcp/a b:1", "", None])
def test_bad_endpoints_are_refused(endpoint):
    with pytest.raises(ValueError, match="endpoint"):
        check_endpoint(endpoint)


def test_free_endpoint_never_hands_out_one_port_twice(monkeypatch):
    """The OS may give a just-closed port back on the next bind; which port it picks cannot be
    forced, so the OS's answers are replaced here by a fixed sequence that repeats one."""
    import hil.link.session as session
    answers = iter([41001, 41001, 41002, 41001, 41003])
    monkeypatch.setattr(session, "_os_free_port", lambda host: next(answers))
    monkeypatch.setattr(session, "_HANDED_OUT", set())
    assert [free_endpoint() for _ in range(3)] == ["tcp/127.0.0.1:41001", "tcp/127.0.0.1:41002",
                                                   "tcp/127.0.0.1:41003"]


def test_sessions_close_on_exit_and_need_an_endpoint():
    with open_listening_session() as (listener, endpoint):
        assert endpoint.startswith("tcp/127.0.0.1:")
        with open_session(connect=[endpoint]) as peer:
            assert not peer.is_closed()
        assert peer.is_closed() and not listener.is_closed()
    assert listener.is_closed()
    with pytest.raises(ValueError, match="at least one"):
        with open_session():
            pass


_STAYING_PEER = """
import sys, time
from hil.link.session import open_session
with open_session(listen=[sys.argv[1]]) as s:
    sub = s.declare_subscriber("curiosity/test/big", lambda sample: bytes(sample.payload.to_bytes()))
    print("up", flush=True)
    time.sleep(120)
"""


def test_peers_that_come_and_go_leave_no_memory_behind_in_the_peer_that_stays():
    """Zenoh 1.10's shared-memory transport (on by default) left each departed peer's 16 MiB pool
    mapped in the peer that stayed: the soak's operator grew ~19 MB per daemon run. Sessions here
    have it off. The staying peer runs in its own process (its resident memory is measured); peers
    come, send 30 messages of 21 kB (over the 3 kB threshold) over real loopback TCP, and go."""
    import os
    import subprocess
    import sys
    import time

    endpoint = free_endpoint()
    proc = subprocess.Popen([sys.executable, "-c", _STAYING_PEER, endpoint], stdout=subprocess.PIPE, text=True)

    def rss_mb():
        with open(f"/proc/{proc.pid}/status") as f:
            return next(int(line.split()[1]) / 1024 for line in f if line.startswith("VmRSS:"))

    try:
        assert proc.stdout.readline().strip() == "up"
        after = []
        for _ in range(4):
            with open_session(connect=[endpoint]) as peer:
                time.sleep(0.5)
                pub = peer.declare_publisher("curiosity/test/big")
                for _ in range(30):
                    pub.put(os.urandom(21_000))
                    time.sleep(0.02)
                time.sleep(0.3)
            time.sleep(0.5)
            after.append(rss_mb())
    finally:
        proc.kill()
        proc.wait()
    assert after[-1] - after[0] < 6.0, after        # with the pools kept: ≈ 19 MB more per peer
