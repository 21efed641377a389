"""The web operator, in Debian's headless Chromium driven by Playwright, against the daemon's real
OperatorLink; every Zenoh session is real, on loopback, multicast scouting off.

The link and the web operators share one asyncio loop on a background thread (as in the daemon);
the test drives the page from the main thread with Playwright's sync API. The last test flies a
short SITL mission with the real processes (``curiosity sitl``, ``curiosity fly`` and ``curiosity
operator --web``) and answers a request from the page. Set ``CURIOSITY_OPERATOR_SCREENSHOT`` to a
path to keep that test's screenshot of the page there (docs/images/operator_web.png was made so).
"""
from __future__ import annotations

import asyncio
import contextlib
import http.client
import json
import os
import re
import shutil
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
import websockets
from websockets.sync.client import connect as ws_connect

from flight.geometry import DEFAULT_DISK, grid_to_enu
from hil.link.keys import VehicleKeys
from hil.link.operator_link import OperatorLink, Outcome, RejectReason
from hil.link.payloads import Box, CameraFrame, Detection, decode_reply, encode_frame
from hil.link.session import free_endpoint, open_listening_session, open_session
from hil.operator import page as proto
from hil.operator.web import WebOperator, WebOperatorConfig
from tests.hil.link.peers import wait_until

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync"]
W, H = 748, 420                      # the SITL camera's frame size
SUBJECT = (300, 150, 420, 260)       # where the synthetic frame's red block is
KEYS = VehicleKeys("sitl")
pytestmark = pytest.mark.timeout(120)


def frame_jpeg() -> bytes:
    img = np.full((H, W, 3), (70, 120, 70), np.uint8)
    cv2.rectangle(img, SUBJECT[:2], SUBJECT[2:], (40, 40, 220), -1)
    ok, buf = cv2.imencode(".jpg", img)
    assert ok
    return buf.tobytes()


JPEG = frame_jpeg()


class Loop:
    """An asyncio loop on its own thread, where the link and the web operators live."""

    def __init__(self) -> None:
        self.loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self.loop.run_forever, daemon=True)
        self._thread.start()

    def submit(self, coro):
        return asyncio.run_coroutine_threadsafe(coro, self.loop)

    def call(self, coro, timeout_s: float = 15.0):
        return self.submit(coro).result(timeout_s)

    def close(self) -> None:
        self.loop.call_soon_threadsafe(self.loop.stop)
        self._thread.join(5)
        self.loop.close()


@contextlib.contextmanager
def rig(*names: str):
    """The daemon's link on one session, one web operator per name on sessions of their own."""
    loop = Loop()
    with open_listening_session() as (daemon, endpoint), contextlib.ExitStack() as stack:
        sessions = [stack.enter_context(open_session(connect=[endpoint])) for _ in names]

        async def start():
            link = OperatorLink(daemon)
            ops = [await WebOperator(s, WebOperatorConfig(name=n, port=0)).start() for s, n in zip(sessions, names)]
            return link, ops

        link, ops = loop.call(start())
        try:
            yield loop, daemon, link, ops
        finally:
            async def stop():
                for op in ops:
                    await op.close()
                link.close()
            loop.call(stop())
            loop.close()


@pytest.fixture(scope="module")
def browser():
    if not CHROMIUM.exists():
        pytest.skip("Debian's chromium is not installed (scripts/system-deps.sh installs it)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        yield b
        b.close()


def open_page(browser, url: str, width: int, height: int):
    page = browser.new_page(viewport={"width": width, "height": height})
    errors: list[str] = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    page.errors = errors
    page.goto(url)
    page.wait_for_selector("body[data-state=live]")
    return page


def ask(loop: Loop, link: OperatorLink, deadline_s: float = 8.0, **kw):
    assert loop.call(link.wait_for_operator(10.0))
    return loop.submit(link.request(JPEG, W, H, deadline_s, frame_stamp_s=5.0, **kw))


def wait_for_request(page, timeout_ms: float = 10_000) -> dict:
    page.wait_for_function("() => { const r = curiosityOperator.request; return r && r.shown && r.status === 'pending'; }",
                           timeout=timeout_ms)
    return page.evaluate("curiosityOperator.request")


def wait_answered(page, request_id: str) -> dict:
    """What the page holds about a request once it has seen it answered (the banner shows it briefly)."""
    page.wait_for_function("(id) => { const r = curiosityOperator.request; return r && r.id === id && r.status === 'answered'; }",
                           arg=request_id)
    return page.evaluate("curiosityOperator.request")


def wait_text(page, element_id: str, text: str, timeout_ms: float = 30_000) -> None:
    """Wait until the element's text (whitespace collapsed) contains ``text``."""
    page.wait_for_function("([id, text]) => document.getElementById(id).textContent.replace(/\\s+/g, ' ').includes(text)",
                           arg=[element_id, text], timeout=timeout_ms)


def page_state(page) -> dict:
    """What a failing test should print: the request, the box, and the banner and message lines."""
    return page.evaluate("({request: curiosityOperator.request, box: curiosityOperator.box, "
                         "banner: document.getElementById('banner').textContent, "
                         "message: document.getElementById('message').textContent})")


def drag(page, start_px, end_px) -> None:
    """A mouse drag between two points given in the frame's pixels, wherever the page shows it."""
    bb = page.locator("#frame").bounding_box()
    sx, sy = bb["width"] / W, bb["height"] / H
    page.mouse.move(bb["x"] + start_px[0] * sx, bb["y"] + start_px[1] * sy)
    page.mouse.down()
    page.mouse.move(bb["x"] + end_px[0] * sx, bb["y"] + end_px[1] * sy, steps=6)
    page.mouse.up()


def draw_box(page, box) -> None:
    drag(page, box[:2], box[2:])


def test_a_box_drawn_on_a_page_at_1_5x_reaches_the_link_in_frame_pixels(browser):
    with rig("alice") as (loop, daemon, link, (op,)):
        page = open_page(browser, op.url, 1400, 900)
        # between requests: the live camera and the drone's cell on the disk
        frame = encode_frame(CameraFrame(1, 1.0, grid_to_enu(DEFAULT_DISK, 3, 7), (1, 0, 0, 0), W, H, JPEG))
        assert wait_until(lambda: daemon.put(KEYS.camera_frame, frame) or page.evaluate(
            "document.getElementById('pose').textContent.startsWith('orbit 4 · angle 7 ')"), 10.0)
        wait_text(page, "online", "online: alice")

        future = ask(loop, link, detections=[Detection(Box(290, 140, 430, 270), 0.7), Detection(Box(10, 10, 60, 60), 0.2)])
        req = wait_for_request(page)
        assert (req["w"], req["h"], req["detections"]) == (W, H, 2)
        scale = page.evaluate("curiosityOperator.scale")
        assert 1.3 < scale < 1.7, scale
        page.wait_for_function(r"() => /^\d\.\d s$/.test(document.getElementById('clock').textContent)")
        draw_box(page, (280, 130, 400, 240))            # a rough box, then its corners adjusted
        drag(page, (400, 240), (421.5, 262.25))
        drag(page, (280, 130), (299.5, 149.75))
        page.keyboard.press("Enter")
        result = future.result(10)
        assert (result.outcome, result.operator) == (Outcome.BOX, "alice")
        assert result.box == pytest.approx((299.5, 149.75, 421.5, 262.25), abs=1.0), result.box
        wait_text(page, "banner", "answered by alice (you)")
        assert link.rejections == [] and page.errors == []


@contextlib.contextmanager
def socket_cut(loop: Loop, op: WebOperator, monkeypatch):
    """The page's socket dropped by the server, and no new one let in until the block ends: what a
    flaky network or a page closed for being too slow looks like from the page."""
    from hil.operator import site

    real = site.Site.__call__

    def refuse_socket(self, connection, request):
        if request.path.partition("?")[0] == site.SOCKET_PATH:
            return site.response(503, b"test: the network is down\n")
        return real(self, connection, request)

    monkeypatch.setattr(site.Site, "__call__", refuse_socket)

    async def drop():
        for client in list(op._clients.values()):     # the server side of each page's socket
            await client.ws.close(1012, "test: dropped")

    loop.call(drop())
    assert wait_until(lambda: op.pages == 0)
    try:
        yield
    finally:
        monkeypatch.setattr(site.Site, "__call__", real)
    assert wait_until(lambda: op.pages == 1, 10.0)


def wait_connected(page) -> None:
    """The page's socket is open again. The label reads "connected" from the socket's open and
    "connected · online as ..." once the server's first state arrives, which may come before a poll
    sees the first (CI failed once on an exact match): either counts."""
    page.wait_for_function("() => document.getElementById('conn').textContent.startsWith('connected')")


def test_a_page_key_is_read_only_when_well_formed():
    assert proto.page_key("/ws?page=0123abcdEF_-") == "0123abcdEF_-"
    for path in ("/ws", "/ws?page=short", "/ws?page=" + "a" * 65, "/ws?page=abcdefgh%20", "/ws?page=abc/defgh",
                 "/ws?page=abcdefgh&page=abcdefgh"):
        assert proto.page_key(path) is None, path


def test_a_page_whose_socket_drops_keeps_its_box_and_learns_what_it_missed(browser, monkeypatch):
    from hil.link.payloads import AnnotationReply, encode_reply

    with rig("alice") as (loop, daemon, link, (op,)):
        page = open_page(browser, op.url, 1400, 900)
        future = ask(loop, link, deadline_s=30.0)
        shown = wait_for_request(page)
        draw_box(page, SUBJECT)
        drawn = page.evaluate("curiosityOperator.box")
        with socket_cut(loop, op, monkeypatch):
            pass
        wait_connected(page)
        # the same request came again on the new socket: the box the operator drew is still there
        assert page.evaluate("curiosityOperator.request")["id"] == shown["id"]
        assert page.evaluate("curiosityOperator.box") == drawn
        page.keyboard.press("Enter")
        result = future.result(10)
        assert (result.outcome, result.operator) == (Outcome.BOX, "alice")
        wait_text(page, "banner", "answered by alice (you)")
        with socket_cut(loop, op, monkeypatch):       # back again: still the page that answered
            pass
        wait_connected(page)
        wait_text(page, "banner", "answered by alice (you)")

        # a request that another operator answers while the page is away: it shows how it ended,
        # not a countdown that no longer runs
        second = ask(loop, link, deadline_s=30.0)
        shown = wait_for_request(page)
        with socket_cut(loop, op, monkeypatch):
            daemon.put(KEYS.annotation_reply, encode_reply(AnnotationReply(shown["id"], "bob", Box(1, 2, 30, 40))))
            assert wait_until(lambda: op.stats.answered_elsewhere == 1)
        wait_answered(page, shown["id"])
        assert page.evaluate("curiosityOperator.request")["by"] == "bob"
        second.cancel()
        assert page.errors == []


def test_no_target_escape_and_a_missed_deadline_on_a_page_at_0_7x(browser):
    with rig("alice") as (loop, daemon, link, (op,)):
        page = open_page(browser, op.url, 780, 560)
        future = ask(loop, link)
        wait_for_request(page)
        assert 0.6 < page.evaluate("curiosityOperator.scale") < 0.8
        draw_box(page, (100, 100, 200, 200))
        assert page.evaluate("curiosityOperator.box") is not None
        page.keyboard.press("Escape")                    # clears the box: Enter now sends nothing
        assert page.evaluate("curiosityOperator.box") is None
        page.keyboard.press("Enter")
        assert "draw a box first" in page.inner_text("#message")
        page.keyboard.press("n")
        result = future.result(10)
        assert (result.outcome, result.box, result.operator) == (Outcome.NO_TARGET, None, "alice")

        # a missed deadline: the page shows it expired; a late box is sent marked late and the link refuses it
        future = ask(loop, link, deadline_s=1.0)
        wait_for_request(page)
        page.wait_for_selector("body[data-state=expired]", timeout=5000)
        assert "expired" in page.inner_text("#banner") and page.inner_text("#clock") == "expired"
        missed = future.result(5)
        assert missed.outcome is Outcome.TIMEOUT
        draw_box(page, SUBJECT)
        page.keyboard.press("Enter")
        wait_text(page, "message", "sent late")
        assert wait_until(lambda: [r.reason for r in link.rejections] == [RejectReason.EXPIRED])
        assert (link.rejections[0].request_id, link.rejections[0].operator) == (missed.request_id, "alice")
        assert op.stats.late_sent == 1 and op.stats.expired == 1

        # and nothing broke: the next request is answered as usual
        future = ask(loop, link)
        wait_for_request(page)
        page.click("#none")
        assert future.result(10).outcome is Outcome.NO_TARGET
        assert page.errors == []


def test_two_operators_and_two_tabs_see_one_answer_win(browser):
    with rig("alice", "bob") as (loop, daemon, link, (alice, bob)):
        tab1, tab2 = (open_page(browser, alice.url, 1000, 700) for _ in range(2))
        bobs = open_page(browser, bob.url, 900, 600)
        assert wait_until(lambda: link.operators_online() == {"alice", "bob"})

        future = ask(loop, link)
        for p in (tab1, tab2, bobs):
            wait_for_request(p)
        draw_box(bobs, SUBJECT)
        bobs.keyboard.press("Enter")
        result = future.result(10)
        assert (result.operator, result.box) == ("bob", pytest.approx(SUBJECT, abs=1.0))
        seen = {name: wait_answered(p, result.request_id) for name, p in (("tab1", tab1), ("tab2", tab2), ("bob", bobs))}
        assert {name: (r["by"], r["here"], r["mine"]) for name, r in seen.items()} == {
            "tab1": ("bob", False, False), "tab2": ("bob", False, False), "bob": ("bob", True, True)}
        wait_text(tab1, "recent", "answered by bob: box")

        future = ask(loop, link)
        for p in (tab1, tab2, bobs):
            wait_for_request(p)
        tab2.keyboard.press("N")
        result = future.result(10)
        assert (result.outcome, result.operator) == (Outcome.NO_TARGET, "alice")
        seen = {name: wait_answered(p, result.request_id) for name, p in (("tab1", tab1), ("tab2", tab2), ("bob", bobs))}
        assert {name: (r["by"], r["here"], r["mine"]) for name, r in seen.items()} == {
            "tab1": ("alice", True, False), "tab2": ("alice", True, True), "bob": ("alice", False, False)}
        wait_text(bobs, "recent", "answered by alice: no target")
        time.sleep(0.3)
        assert link.rejections == []                      # no second reply was ever published
        assert (alice.stats.answered_here, alice.stats.answered_elsewhere) == (1, 1)
        assert all(p.errors == [] for p in (tab1, tab2, bobs))


def test_malformed_socket_input_is_refused_with_an_error_and_never_published():
    published = []
    with rig("alice") as (loop, daemon, link, (op,)):
        sub = daemon.declare_subscriber(KEYS.annotation_reply, lambda s: published.append(s.payload.to_bytes()))
        ws_url = op.url.replace("http://", "ws://") + "ws"
        with ws_connect(ws_url) as ws, ws_connect(ws_url) as other_tab:
            for sock in (ws, other_tab):
                assert json.loads(sock.recv(5))["type"] == "hello"
            future = ask(loop, link)

            def next_request(sock):
                while True:
                    msg = sock.recv(5)
                    if isinstance(msg, bytes):
                        return proto.unpack(msg)[0]

            def answer_to(sock) -> dict:
                """The server's answer to what the page sent ("state" and frames may come first)."""
                while True:
                    msg = sock.recv(5)
                    if isinstance(msg, str) and (obj := json.loads(msg))["type"] in ("error", "sent"):
                        return obj

            rid = next_request(ws)["request_id"]
            next_request(other_tab)

            def reply(**fields):
                return json.dumps({"type": "reply", "request_id": rid, "box": [10, 10, 50, 50]} | fields)

            bad = {
                b"\x01binary": "message", "not json": "message", "[1, 2]": "message",
                reply(type="hello"): "type", reply(box=[float("nan"), 0, 10, 10]): "box[0]",
                reply(box=[0, 0, W + 1, 10]): "box", reply(box=[5, 5, 5, 9]): "box",
                reply(box=[True, 0, 5, 5]): "box[0]", reply(box="0,0,5,5"): "box",
                reply(request_id="0" * 32): "request_id", reply(request_id="../x"): "request_id",
                reply(operator="mallory"): "operator",
                '{"type": "reply", "request_id": "%s"}' % rid: "box",
                '{"type": "reply", "type": "reply", "request_id": "%s", "box": null}' % rid: "type",
                reply(pad="x" * 5000): "message",
            }
            for message, field in bad.items():
                ws.send(message)
                answer = answer_to(ws)
                assert (answer["type"], answer["field"]) == ("error", field), (message[:60], answer)
            ws.send(reply(box=[12.5, 20, 300.25, 400]))
            assert answer_to(ws)["type"] == "sent"
            result = future.result(10)
            assert (result.outcome, result.box, result.operator) == (Outcome.BOX, Box(12.5, 20, 300.25, 400), "alice")
            other_tab.send(reply(box=None))              # the same operator's second page: refused here
            answer = answer_to(other_tab)
            assert answer["type"] == "error" and "already" in answer["message"], answer
        time.sleep(0.3)
        sub.undeclare()
        assert [decode_reply(p).operator for p in published] == ["alice"]
        assert link.rejections == [] and op.stats.page_errors == len(bad) + 1

        # HTTP: the page with a strict CSP; no socket for another origin; no foreign Host on loopback
        with pytest.raises(websockets.InvalidStatus, match="403"):
            ws_connect(ws_url, origin="http://evil.example").close()
        for path, host, status in (("/", None, 200), ("/app.js", None, 200), ("/nothing", None, 404),
                                   ("/", "evil.example", 421)):
            conn = http.client.HTTPConnection("127.0.0.1", op.port, timeout=5)
            conn.request("GET", path, headers={"Host": host} if host else {})
            resp = conn.getresponse()
            body = resp.read()
            assert resp.status == status, (path, host, resp.status, body)
            if status == 200:
                assert "script-src 'self'" in resp.getheader("Content-Security-Policy")
            conn.close()


def test_the_daemons_status_reaches_the_page_and_a_bad_one_does_not(browser):
    from hil.link.status import VehicleStatus, encode_status

    with rig("alice") as (loop, daemon, link, (op,)):
        pub = daemon.declare_publisher(KEYS.status)
        page = open_page(browser, op.url, 1100, 800)
        good = VehicleStatus("sitl", "flying", "step 7 move", "OFFBOARD", True, 7, "left", 4, 29, ap=0.412,
                             p0=0.05, clicks=3, t_elapsed_s=75.0, mission_s=300.0, operators=("alice",))
        pub.put(encode_status(good))
        wait_text(page, "phase", "flying")
        wait_text(page, "status-text", "step 7 move")
        text = page.locator("#vehicle").inner_text().replace("\n", " ").replace("\t", " ")
        for part in ("OFFBOARD · armed", "7 (last: left)", "0.412 (start 0.050)", "1:15 of 5:00",
                     "orbit 5 · angle 29", "alice"):
            assert part in text, (part, text)
        bad_before = op.stats.bad_zenoh
        pub.put(json.dumps(json.loads(encode_status(good)) | {"ap": 7.0, "step": 8}).encode())   # AP out of range
        pub.put(encode_status(VehicleStatus("other", "landed")))                                   # another vehicle
        assert wait_until(lambda: op.stats.bad_zenoh == bad_before + 2)
        assert page.evaluate("curiosityOperator.status.step") == 7
        second = open_page(browser, op.url, 900, 700)   # a page opened later gets the latest status at once
        wait_text(second, "phase", "flying")
        assert second.evaluate("curiosityOperator.status.ap") == pytest.approx(0.412)
        assert page.errors == [] and second.errors == []
        pub.undeclare()


@pytest.mark.slow
@pytest.mark.timeout(480)       # the module's 120 s is less than this mission's own waits on a loaded machine
def test_the_page_answers_a_request_during_a_sitl_mission(browser, tmp_path):
    from hil.demo import ManagedProcess, _free_udp_port, start_daemon, start_sitl
    from hil.link.payloads import decode_request, decode_truth
    from hil.link.status import decode_status
    from logs.reader import read_log
    from perception.world.seeds import DEMO_SEED

    speed, log_path = 3.0, tmp_path / "mission.mcap"
    # The deadline is in vehicle seconds (200 wall s at 3x): a page on a loaded machine answers inside it, so
    # the daemon never times the request out first. The 12-s mission then ends after the answered step.
    (tmp_path / "daemon.toml").write_text("[mission]\nseconds = 12\noperator_wait_s = 60\nrequest_deadline_s = 600\n")
    udp, sitl_ep, daemon_ep = _free_udp_port(), free_endpoint(), free_endpoint()
    procs: list[ManagedProcess] = []
    requests, truths, statuses = [], {}, []
    try:
        procs.append(start_sitl(tmp_path, speed, DEMO_SEED, udp, sitl_ep))
        web = ManagedProcess("operator-web", ["operator", "--web", "--listen", "127.0.0.1:0", "--connect", daemon_ep,
                                              "--connect", sitl_ep, "--status-every", "0"], tmp_path, ready="serving")
        procs.append(web)
        url = re.search(r"serving (http://\S+)", web.lines[-1]).group(1)
        with open_session(connect=[daemon_ep, sitl_ep]) as session:
            session.declare_subscriber(KEYS.annotation_request, lambda s: requests.append(decode_request(s.payload.to_bytes())))
            session.declare_subscriber(KEYS.sim_truth, lambda s: truths.__setitem__(
                (t := decode_truth(s.payload.to_bytes())).frame_stamp_s, t))
            session.declare_subscriber(KEYS.status, lambda s: statuses.append(decode_status(s.payload.to_bytes())))
            page = open_page(browser, url, 1400, 900)
            daemon = start_daemon(tmp_path, ["--config", str(tmp_path / "daemon.toml"), "--url", f"udpin://0.0.0.0:{udp}",
                                             "--listen", daemon_ep, "--connect", sitl_ep, "--log", str(log_path)])
            procs.append(daemon)
            threading.Thread(target=daemon.pump, args=(False,), daemon=True).start()
            page.wait_for_function("() => document.getElementById('pose').textContent.startsWith('orbit')", timeout=90_000)
            shown = wait_for_request(page, timeout_ms=90_000)
            # the first step on the disk: the page shows the vehicle's mode now, not take-off's
            assert page.evaluate("curiosityOperator.status.flight_mode") == "HOLD", page.evaluate(
                "curiosityOperator.status")
            assert wait_until(lambda: any(r.request_id == shown["id"] for r in requests))
            req = next(r for r in requests if r.request_id == shown["id"])
            truth = truths.get(req.frame_stamp_s)
            box = truth.box if truth is not None and truth.box is not None else Box(300, 150, 420, 260)
            draw_box(page, tuple(box))
            shot = tmp_path / "operator_web.png"
            page.screenshot(path=str(shot))
            if os.environ.get("CURIOSITY_OPERATOR_SCREENSHOT"):
                shutil.copyfile(shot, os.environ["CURIOSITY_OPERATOR_SCREENSHOT"])
            try:
                page.locator("#send").click(timeout=30_000)   # enabled once the box is there
                # the web server's own copy of its reply on Zenoh makes it "answered" there and here
                wait_text(page, "banner", "answered by web (you)", timeout_ms=90_000)
            except Exception:
                raise AssertionError((box, page_state(page), web.log_path.read_text()[-3000:],
                                      daemon.log_path.read_text()[-3000:])) from None
            # the answered step's click and AP reach the page; by then the mission may already be returning
            # (its 12 s were spent waiting for the box), so any phase will do
            try:
                page.wait_for_function("() => { const s = curiosityOperator.status; return s && s.step >= 1 "
                                       "&& s.clicks >= 1 && s.ap !== null && s.flight_mode; }", timeout=120_000)
            except Exception:
                raise AssertionError((page.evaluate("curiosityOperator.status"),
                                      daemon.log_path.read_text()[-3000:])) from None
            status = page.evaluate("curiosityOperator.status")
            assert status["vehicle"] == "sitl" and status["orbit"] is not None and "web" in status["operators"]
            page.close()                                 # offline: the daemon asks no more
            assert daemon.proc.wait(timeout=240) == 0, (tmp_path / "daemon.log").read_text()[-3000:]
    finally:
        for p in reversed(procs):
            p.stop()
    replies = [m for _, m in read_log(log_path, topics=("/annotation/reply",)).messages["/annotation/reply"]]
    accepted = [r for r in replies if r["request_id"] == req.request_id and r["status"] == "accepted"]
    assert len(accepted) == 1 and accepted[0]["operator"] == "web", replies
    assert accepted[0]["box_px"] == pytest.approx(list(box), abs=1.0)
    # on the disk the status carries the vehicle's mode, never take-off's left over from the climb
    flying = [st.flight_mode for st in statuses if st.phase == "flying"]
    assert flying and set(flying) == {"HOLD"}, flying
