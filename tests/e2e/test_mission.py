"""A whole SITL mission, every part real and in its own process: ``curiosity sitl`` (vehicle and
camera), ``curiosity fly`` (the daemon) and ``curiosity operator --auto``, over MAVLink/UDP and
Zenoh on loopback (peer mode, multicast scouting off). The test itself joins Zenoh as a fourth
peer, first as a silent listener, then as a misbehaving operator.

The mission runs in three phases, told apart by what the daemon has logged so far:

1. no operator online: the daemon must send no request (its requests become stays);
2. a bad operator ("chaos") comes online, sends a malformed reply and a reply to an unknown
   request, lets the first real request time out, answers it late, and leaves;
3. the automatic operator comes online and answers every request from then on.

During phase 1 a WebSocket client speaking Foxglove's protocol reads the daemon's live view
(``curiosity fly --foxglove-port``): every channel advertised, messages on /camera/image and
/policy/step.
"""
import json
import math
import threading
import time

import pytest
import zenoh

from hil.demo import ManagedProcess, _free_udp_port, start_daemon, start_operator, start_sitl
from hil.link.keys import VehicleKeys
from hil.link.payloads import AnnotationReply, decode_request, encode_reply
from hil.link.session import free_endpoint, open_session
from logs.reader import read_log
from logs.schemas import ACTION_NAMES, CHANNELS
from logs.summary import summarize_file
from perception.world.seeds import DEMO_SEED
from tests.logs.foxglove_client import watch

SPEED = 3.0
SECONDS = 75.0
DEADLINE_S = 2.0
KEYS = VehicleKeys("sitl")


class Chaos:
    """The test's Zenoh peer: records requests; as operator "chaos", misbehaves once."""

    def __init__(self, session):
        self.session = session
        self.requests = []          # (wall time, AnnotationRequest)
        self.token = None
        self.replier = session.declare_publisher(KEYS.annotation_reply)
        self.late_sent = threading.Event()
        self._sub = session.declare_subscriber(KEYS.annotation_request, self._on_request)

    def _on_request(self, sample):
        req = decode_request(bytes(sample.payload.to_bytes()))
        self.requests.append((time.monotonic(), req))
        if self.token is not None and not self.late_sent.is_set() and len(self.requests) == 1 + self.silent_count:
            threading.Thread(target=self._misbehave, args=(req,), daemon=True).start()

    def go_online(self):
        self.silent_count = len(self.requests)
        self.token = self.session.liveliness().declare_token(KEYS.operator("chaos"))

    def _misbehave(self, req):
        self.replier.put(b"{not json")
        self.replier.put(encode_reply(AnnotationReply("f" * 32, "chaos", None)))
        time.sleep(req.budget_s + 1.0)           # past the deadline
        self.replier.put(encode_reply(AnnotationReply(req.request_id, "chaos", None)))
        self.late_sent.set()

    def go_offline(self):
        self.token.undeclare()
        self.token = None


def steps_logged(path):
    try:
        return read_log(path).messages.get("/policy/step", [])
    except Exception:
        return []


def wait_for(predicate, timeout_s, what, procs=()):
    """Until ``predicate()``; fails at once, with its log, if one of ``procs`` has exited."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():
            return
        for p in procs:
            if p.proc.poll() is not None:
                raise AssertionError(f"{p.name} exited while waiting for {what}:\n{p.log_path.read_text()[-3000:]}")
        time.sleep(0.25)
    raise AssertionError(f"timed out waiting for {what}")


@pytest.mark.slow
def test_a_whole_mission(tmp_path):
    log_path, stats_path = tmp_path / "mission.mcap", tmp_path / "stats.json"
    (tmp_path / "daemon.toml").write_text(
        f"[mission]\nseconds = {SECONDS}\noperator_wait_s = 0\nrequest_deadline_s = {DEADLINE_S}\n")
    port, sitl_ep, daemon_ep = _free_udp_port(), free_endpoint(), free_endpoint()
    live_port = int(free_endpoint().rsplit(":", 1)[1])
    procs: list[ManagedProcess] = []
    try:
        procs.append(start_sitl(tmp_path, SPEED, DEMO_SEED, port, sitl_ep))
        with open_session(connect=[daemon_ep, sitl_ep]) as session:
            chaos = Chaos(session)
            daemon = start_daemon(tmp_path, ["--config", str(tmp_path / "daemon.toml"), "--url",
                                             f"udpin://0.0.0.0:{port}", "--listen", daemon_ep, "--connect", sitl_ep,
                                             "--log", str(log_path), "--stats", str(stats_path),
                                             "--foxglove-port", str(live_port)])
            procs.append(daemon)
            pump = threading.Thread(target=daemon.pump, args=(False,), daemon=True)
            pump.start()
            # phase 1: no operator
            wait_for(lambda: len(steps_logged(log_path)) >= 6, 120, "six steps without an operator", procs)
            assert chaos.requests == [], "a request was sent with no operator online"
            skipped = [m for _, m in read_log(log_path, topics=("/log",)).messages["/log"]
                       if "no operator online" in m["message"]]
            assert skipped, "the policy never asked while nobody was online"
            # the live view (Foxglove WebSocket) serves the same channels during the mission
            advertised, live = watch(f"ws://127.0.0.1:{live_port}", ["/camera/image", "/policy/step"], 60.0,
                                     until=lambda r: all(r.values()))
            assert set(advertised) == set(CHANNELS) and all(live.values()), {t: len(m) for t, m in live.items()}
            assert json.loads(live["/policy/step"][0])["action_name"] in ACTION_NAMES
            # phase 2: a bad operator
            chaos.go_online()
            assert chaos.late_sent.wait(60), "no request reached the chaos operator"
            chaos.go_offline()
            # phase 3: the automatic operator
            procs.append(start_operator(tmp_path, SPEED, 0.9, [daemon_ep, sitl_ep]))
            auto_from = time.monotonic()       # it has printed that it is online
            pump.join(timeout=300)
            assert daemon.proc.wait(timeout=30) == 0, (tmp_path / "daemon.log").read_text()[-3000:]
    finally:
        for p in reversed(procs):
            p.stop()
    assert not [p.name for p in procs if p.alive()], "a process outlived the mission"

    stats = json.loads(stats_path.read_text())
    log = read_log(log_path, topics=("/policy/step", "/annotation/request", "/annotation/reply"))
    steps = [m for _, m in log.messages["/policy/step"]]
    summary = summarize_file(log_path)
    # the log and the daemon agree
    assert summary.complete and summary.steps == stats["steps"] == len(steps)
    assert summary.clicks == stats["clicks"] and summary.ap_end == pytest.approx(stats["ap"])
    assert summary.duration_s >= SECONDS or stats["won"]
    # every step says where its t_i went (vehicle seconds), and the parts add up to it
    for s in steps:
        assert sum(s["t_parts_s"].values()) == pytest.approx(s["t_i_s"], abs=1e-6), s
    flown = [s for s in steps if s["action_name"] in ("left", "right", "forward", "backward") and s["t_model_s"] > 0.6]
    assert flown and all(s["t_parts_s"]["act"] > 0.5 for s in flown)    # a move's time is its flight (a blocked one: a stay)
    # it flew over the disk and learnt
    assert len({(s["grid"]["orbit"], s["grid"]["angle"]) for s in steps}) >= 4
    assert summary.ap_end > summary.ap_start, (summary.ap_start, summary.ap_end)
    # every channel of DESIGN §5 holds messages
    assert all(n > 0 for n in summary.channels.values()), summary.channels
    # the bad replies were rejected, the mission went on, and the auto operator answered the rest
    replies = [m for _, m in log.messages["/annotation/reply"]]
    reasons = " | ".join(r["reason"] or "" for r in replies if r["status"] == "rejected")
    for what in ("malformed", "unknown request", "expired"):
        assert what in reasons, reasons
    requests = [m for _, m in log.messages["/annotation/request"]]
    late = [t for t, r in chaos.requests if t >= auto_from + 1.0]
    assert late, "no request after the automatic operator came online"
    answered = {r["request_id"] for r in replies if r["status"] == "accepted"}
    for t, req in chaos.requests:
        if t >= auto_from + 1.0:
            assert req.request_id in answered, "a request after the operator came online went unanswered"
    assert len(requests) == len(chaos.requests)
    # requests carry the trainee's detections (in the frame's pixels) for the operator's page
    assert any(req.detections for _, req in chaos.requests)
    for _, req in chaos.requests:
        assert all(0 <= d.box.x1 < d.box.x2 <= req.width_px and 0.3 <= d.confidence <= 1 for d in req.detections)
    # the log names the weights it scored, and the mission leaves that detector beside the log
    from perception.trainee import Trainee, TraineeConfig
    meta = read_log(log_path, topics=()).metadata["trainee"]
    expect = Trainee(TraineeConfig()).scored_weights
    assert meta["scored_weights"] == expect, meta
    detector = log_path.with_suffix(".detector.pt")
    left = Trainee(TraineeConfig(weights_path=str(detector)))
    assert left.meta["scored_weights"] == expect and left.meta["steps"] == stats["steps"]
    assert left.meta["ap"] == pytest.approx(stats["ap"])
