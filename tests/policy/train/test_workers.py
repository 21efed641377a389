"""The actor worker process (policy.train.workers) on its own pipes: a worker whose learner is gone
(killed, so nobody reads its replies) ends quietly and at once, without a traceback."""
from __future__ import annotations

import os
import pickle
import subprocess
import sys

from policy.train.config import TrainConfig
from policy.train.workers import _send


def test_a_worker_whose_learner_is_gone_exits_quietly():
    cfg = TrainConfig(env="debug", network="tiny", n_actors=1, actor_procs=1, phase_steps=4, burn_in=2,
                      train_len=4, n_step=2, batch_size=2, learn_start=2, replay_capacity=4)
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "policy.train.workers"], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    _send(proc.stdin, (cfg.to_dict(), [0]))
    assert pickle.load(proc.stdout) == ("ready", None)
    _send(proc.stdin, ("state", None))                      # an answer works while someone reads
    status, states = pickle.load(proc.stdout)
    assert status == "ok" and len(states) == 1
    proc.stdout.close()                                    # the learner is gone: its end of the pipe closes
    _send(proc.stdin, ("state", None))
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err.decode()
    assert b"Traceback" not in err and b"Fatal Python error" not in err, err.decode()
