"""A writer killed with SIGKILL mid-mission: its log reads back up to the last chunk closed, and at
most the last second is lost."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from hil.cli import main
from logs.reader import read_log
from tests.logs.synthetic import readable_messages

ROOT = Path(__file__).parents[2]
CHILD = r"""
import sys, time
from logs.writer import MissionLog
from tests.logs.synthetic import REWARD, jpeg
log = MissionLog(sys.argv[1], metadata={"seeds": {"scene": 7}}, flush_period_s=0.5)
frame = jpeg(3)
for i in range(100000):
    t = 10**9 + i * 10**8
    log.camera_image(t, jpeg=frame)
    log.policy_step(t, index=i, action=i % 6, t_i_s=0.1, t_model_s=0.1, t_elapsed_s=0.1 * (i + 1),
                    ap=0.5, p0=0.1, reward=REWARD, clicks=0, orbit=5, angle=0)
    print(i, flush=True)
    time.sleep(0.02)
"""
RUN_S = 2.5
MAX_LOSS_S = 1.0


def test_sigkill_loses_at_most_a_second(tmp_path, capsys):
    path = tmp_path / "killed.mcap"
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(path)], cwd=ROOT, stdout=subprocess.PIPE,
                             text=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
    written_at = []                                          # when each step was reported written
    try:
        for line in child.stdout:
            written_at.append((int(line), time.monotonic()))
            if time.monotonic() - written_at[0][1] > RUN_S:
                break
        killed_at = time.monotonic()
        child.send_signal(signal.SIGKILL)
    finally:
        child.kill()
        child.wait(timeout=10)
    assert child.returncode == -signal.SIGKILL and len(written_at) > 20

    steps = [t for topic, t, _ in readable_messages(path) if topic == "/policy/step"]
    indices = [(t - 10**9) // 10**8 for t in steps]
    assert indices == list(range(len(indices))), "the readable steps are not a prefix of those written"
    must_have = max((i for i, at in written_at if at <= killed_at - MAX_LOSS_S), default=-1)
    assert len(indices) - 1 >= must_have, (
        f"steps up to {must_have} were written over {MAX_LOSS_S} s before the kill; only "
        f"{len(indices)} are readable")

    contents = read_log(path)                                # our reader: same steps, metadata kept
    assert not contents.complete
    assert len(contents.messages["/policy/step"]) == len(indices)
    assert contents.metadata["seeds"] == {"scene": "7"}

    assert main(["log", "summary", str(path)]) == 0          # the CLI summarises what is readable
    out = capsys.readouterr()
    assert "truncated" in out.err and f"steps {len(indices)}" in out.out
