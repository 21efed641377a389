"""The locked-down operator link over real Zenoh sessions on loopback (TLS, mTLS, access control; no mock).

One fleet CA signs vehicle ``sitl`` (operator alice) and vehicle ``other`` (operator mallory); a
second, stranger CA signs a certificate with alice's very name. The daemon's session listens with
``LinkSecurity(dir, "sitl")``, so it enforces the access rules of hil.link.acl.
"""
import asyncio
import contextlib
import json
import time

import pytest
import zenoh

from hil.link.keys import VehicleKeys
from hil.link.operator_link import OperatorLink, Outcome
from hil.link.pki import KeysPlan, init_keys
from hil.link.session import LinkSecurity, make_config, open_listening_session, open_session
from tests.hil.link.peers import H, W, ScriptedOperator, jpeg, wait_until

JPEG = jpeg()
KEYS = VehicleKeys("sitl")
pytestmark = pytest.mark.timeout(90)


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    root = tmp_path_factory.mktemp("fleet")
    init_keys(root, KeysPlan(vehicle="sitl", operators=("alice", "bob")))
    init_keys(root, KeysPlan(vehicle="other", operators=("mallory",)))
    stranger = tmp_path_factory.mktemp("stranger")
    init_keys(stranger, KeysPlan(vehicle="sitl", operators=("alice",)))
    return root, stranger


def reply(rid: str, operator: str) -> bytes:
    return json.dumps({"version": 1, "request_id": rid, "operator": operator, "box": [2, 3, 20, 30]}).encode()


@contextlib.contextmanager
def vehicle(root):
    with open_listening_session(security=LinkSecurity(root, "sitl")) as (session, endpoint):
        assert endpoint.startswith("tls/127.0.0.1:")
        yield session, endpoint


def frames_seen(daemon: zenoh.Session, *watchers: zenoh.Session, n: int = 5) -> list[int]:
    """Publish ``n`` camera frames from ``daemon``; how many each watcher's subscriber got."""
    counts = [[] for _ in watchers]
    subs = [w.declare_subscriber(KEYS.camera_frame, c.append) for w, c in zip(watchers, counts)]
    time.sleep(0.5)  # the declarations reach the daemon (or are refused)
    pub = daemon.declare_publisher(KEYS.camera_frame)
    for _ in range(n):
        pub.put(b"frame")
        time.sleep(0.05)
    time.sleep(0.3)
    for s in subs:
        s.undeclare()
    pub.undeclare()
    return [len(c) for c in counts]


def test_the_rightful_operator_answers_and_sees_the_frames(fleet):
    root, _ = fleet

    async def main(daemon, op_session):
        with OperatorLink(daemon, "sitl") as link:
            op = ScriptedOperator(op_session, "alice", lambda r: [(0.0, reply(r.request_id, "alice"))])
            assert await link.wait_for_operator(5.0) and link.operators_online() == {"alice"}
            result = await link.request(JPEG, W, H, 2.0, frame_stamp_s=1.0)
            op.join()
        assert result.outcome is Outcome.BOX and result.operator == "alice"
        assert len(op.requests) == 1

    with vehicle(root) as (daemon, endpoint):
        with open_session(connect=[endpoint], security=LinkSecurity(root, "sitl", "alice")) as alice:
            asyncio.run(main(daemon, alice))
            assert frames_seen(daemon, alice) == [5]


def test_another_vehicles_operator_connects_but_can_neither_answer_nor_watch(fleet):
    root, _ = fleet

    async def main(daemon, alice, mallory):
        with OperatorLink(daemon, "sitl") as link:
            # mallory's token for this vehicle is refused: the daemon never sees it online
            ScriptedOperator(mallory, "mallory", lambda r: [], vehicle="sitl")
            assert not await link.wait_for_operator(1.0)
            ScriptedOperator(alice, "alice", lambda r: [])  # online, but never answers
            assert await link.wait_for_operator(5.0) and link.operators_online() == {"alice"}
            task = asyncio.ensure_future(link.request(JPEG, W, H, 1.5, frame_stamp_s=1.0))
            await asyncio.sleep(0.2)
            (rid,) = link._pending  # told to mallory out of band: the strongest stranger
            mallory.put(KEYS.annotation_reply, reply(rid, "alice"))
            mallory.put(KEYS.annotation_reply, reply(rid, "mallory"))
            result = await task
        assert result.outcome is Outcome.TIMEOUT
        assert link.rejections == []  # dropped by Zenoh's rules, not even seen by the reply parser

    with vehicle(root) as (daemon, endpoint):
        with open_session(connect=[endpoint], security=LinkSecurity(root, "sitl", "alice")) as alice, \
                open_session(connect=[endpoint], security=LinkSecurity(root, "other", "mallory")) as mallory:
            assert wait_until(lambda: len(list(daemon.info.peers_zid())) == 2)  # both authenticated by TLS
            asyncio.run(main(daemon, alice, mallory))
            assert frames_seen(daemon, alice, mallory) == [5, 0]


def test_an_operator_may_declare_only_its_own_token(fleet):
    root, _ = fleet

    async def main(daemon, alice):
        with OperatorLink(daemon, "sitl") as link:
            ScriptedOperator(alice, "bob", lambda r: [])  # alice's certificate, bob's token
            assert not await link.wait_for_operator(1.0)
            ScriptedOperator(alice, "alice", lambda r: [])
            assert await link.wait_for_operator(5.0) and link.operators_online() == {"alice"}

    with vehicle(root) as (daemon, endpoint):
        with open_session(connect=[endpoint], security=LinkSecurity(root, "sitl", "alice")) as alice:
            asyncio.run(main(daemon, alice))


def _replies_at(daemon: zenoh.Session, intruder: zenoh.Session) -> list:
    got = []
    sub = daemon.declare_subscriber(KEYS.annotation_reply, got.append)
    time.sleep(0.5)
    intruder.put(KEYS.annotation_reply, reply("0" * 32, "alice"))
    time.sleep(0.5)
    sub.undeclare()
    return got


def test_a_peer_without_a_valid_certificate_is_not_connected(fleet):
    root, stranger = fleet
    with vehicle(root) as (daemon, endpoint):
        port = endpoint.rsplit(":", 1)[1]
        forged = LinkSecurity(stranger, "sitl", "alice")  # alice's name, signed by another CA
        with open_session(connect=[f"tcp/127.0.0.1:{port}"]) as plain, \
                open_session(connect=[endpoint], security=forged) as fake:
            time.sleep(1.5)  # both keep retrying in the background
            assert list(daemon.info.peers_zid()) == []
            assert list(plain.info.peers_zid()) == [] and list(fake.info.peers_zid()) == []
            assert frames_seen(daemon, plain, fake) == [0, 0]
            assert _replies_at(daemon, plain) == [] and _replies_at(daemon, fake) == []
        # the control: the same checks let the rightful operator through
        with open_session(connect=[endpoint], security=LinkSecurity(root, "sitl", "alice")) as alice:
            assert wait_until(lambda: len(list(daemon.info.peers_zid())) == 1)
            assert len(_replies_at(daemon, alice)) == 1


def test_a_tls_peer_that_presents_no_certificate_is_refused(fleet):
    root, _ = fleet
    with vehicle(root) as (daemon, endpoint):
        conf = make_config(connect=[endpoint])  # listens on plain tcp: no key to listen with
        conf.insert_json5("transport/link/tls", json.dumps({"root_ca_certificate": str(root / "ca.pem")}))
        with contextlib.closing(zenoh.open(conf)) as anonymous:
            time.sleep(1.5)
            assert list(daemon.info.peers_zid()) == [] and list(anonymous.info.peers_zid()) == []
            assert frames_seen(daemon, anonymous) == [0]


def test_an_operator_whose_certificate_left_the_vehicle_is_locked_out(fleet, tmp_path):
    root, _ = fleet
    import shutil
    copy = tmp_path / "keys"
    shutil.copytree(root, copy)
    (copy / "sitl" / "operators" / "alice.pem").unlink()  # the vehicle's copy no longer lists alice

    async def main(daemon, alice):
        with OperatorLink(daemon, "sitl") as link:
            ScriptedOperator(alice, "alice", lambda r: [])
            assert not await link.wait_for_operator(1.0)

    with open_listening_session(security=LinkSecurity(copy, "sitl")) as (daemon, endpoint):
        with open_session(connect=[endpoint], security=LinkSecurity(root, "sitl", "alice")) as alice:
            assert wait_until(lambda: len(list(daemon.info.peers_zid())) == 1)  # still a valid certificate
            asyncio.run(main(daemon, alice))
            assert frames_seen(daemon, alice) == [0]
