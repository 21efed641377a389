"""``curiosity operator --auto`` as its own process: online line, answers, clean stop on SIGTERM."""
import asyncio
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from hil.cli import main
from hil.link.keys import VehicleKeys
from hil.link.operator_link import OperatorLink, Outcome
from hil.link.payloads import Box, SimTruth, encode_truth
from hil.link.session import free_endpoint, open_session
from tests.hil.link.peers import H, W, jpeg

pytestmark = pytest.mark.timeout(60)


@pytest.mark.parametrize("argv,message", [
    (["operator"], "choose an operator: --web"),
    (["operator", "--web", "--listen", "tcp/127.0.0.1:7447"], "--zenoh-listen"),
    (["operator", "--web", "--listen", "localhost"], "HOST:PORT"),
    (["operator", "--web", "--listen", "127.0.0.1:1", "--listen", "127.0.0.1:2"], "at most once"),
    (["operator", "--web", "--fps", "0"], "frame_rate_hz"),
    (["operator", "--web", "--name", "a b"], "operator name"),
    (["operator", "--auto", "--zenoh-listen", "tcp/127.0.0.1:7447"], "--zenoh-listen is for --web"),
    (["operator", "--auto", "--connect", "tcp/localhost"], "endpoint must look like"),
    (["operator", "--auto", "--noise-px", "-2"], "noise_px"),
    (["operator", "--auto", "--vehicle", "a/b"], "vehicle"),
])
def test_bad_arguments_exit_2(argv, message, capsys):
    assert main(argv) == 2
    assert message in capsys.readouterr().err


def test_the_auto_operator_process_answers_and_stops_on_sigterm():
    endpoint = free_endpoint()
    exe = Path(sys.executable).with_name("curiosity")
    proc = subprocess.Popen([str(exe), "operator", "--auto", "--vehicle", "v9", "--name", "robot",
                             "--listen", endpoint, "--click-s", "0.05", "--status-every", "0"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert "online as curiosity/v9/operator/robot" in proc.stdout.readline()

        async def ask(session):
            with OperatorLink(session, "v9") as link:
                assert await link.wait_for_operator(10.0)
                session.put(VehicleKeys("v9").sim_truth, encode_truth(SimTruth(3.0, W, H, Box(1, 2, 3, 4))))
                await asyncio.sleep(0.2)
                return await link.request(jpeg(), W, H, 3.0, frame_stamp_s=3.0)

        with open_session(connect=[endpoint]) as session:
            result = asyncio.run(ask(session))
        assert (result.outcome, result.box, result.operator) == (Outcome.BOX, Box(1, 2, 3, 4), "robot")
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=20)
    finally:
        proc.kill() if proc.poll() is None else None
    assert proc.returncode == 0, err
    assert "done, 1 requests, 1 boxes" in out
