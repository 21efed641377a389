"""Actors in worker processes, so that they act while the learner learns (both cores busy).

:class:`ProcessActorPool` has :class:`policy.train.actors.ActorPool`'s interface and gives the
same results: actor ``i`` lives in worker ``i % actor_procs``; :meth:`start` sends each worker the
phase's parameters and returns at once, :meth:`finish` waits for their sequences and episodes and
orders them by actor, as the in-process pool does. A worker is a plain child process
(``python -m policy.train.workers``, pickles over its pipes, as :mod:`policy.prefetch`), with one
torch thread; it ignores SIGINT, so that a Ctrl-C reaches only the training loop, which ends at
the next phase boundary. An exception in a worker is raised here with the worker's traceback.
"""
from __future__ import annotations

import os
import pickle
import signal
import subprocess
import sys
import traceback

from policy.train.config import TrainConfig


def _send(stream, obj) -> None:
    pickle.dump(obj, stream, protocol=pickle.HIGHEST_PROTOCOL)
    stream.flush()


def worker_main() -> None:
    """The worker's loop: a config and actor indices, then one command at a time."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    out = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)                    # anything printed goes to stderr; the pipe is ours
    stdin = sys.stdin.buffer
    cfg_dict, indices = pickle.load(stdin)
    import torch

    from policy.train.actors import Actor
    torch.set_num_threads(1)
    try:
        actors = [Actor(TrainConfig.from_dict(cfg_dict), i) for i in indices]
        _send(out, ("ready", None))
    except Exception:
        _send(out, ("error", traceback.format_exc()))
        return
    while True:
        try:
            cmd, payload = pickle.load(stdin)
        except EOFError:
            break
        if cmd == "close":
            break
        try:
            if cmd == "run":
                params, n_steps, eps, demo_prob = payload
                result = [a.run(params, n_steps, eps[a.index], demo_prob) for a in actors]
            elif cmd == "state":
                result = [a.state_dict() for a in actors]
            elif cmd == "load":
                for a, state in zip(actors, payload):
                    a.load_state_dict(state)
                result = None
            else:
                raise ValueError(f"unknown command {cmd!r}")
            reply = ("ok", result)
        except Exception:
            reply = ("error", traceback.format_exc())
        try:
            _send(out, reply)
        except BrokenPipeError:          # the learner is gone (killed): nobody to answer
            for a in actors:
                a.close()
            os._exit(0)                  # without flushing the half-written reply into the dead pipe
    for a in actors:
        a.close()


class ProcessActorPool:
    def __init__(self, cfg: TrainConfig):
        self.cfg = cfg
        n = cfg.actor_procs
        self.groups = [[i for i in range(cfg.n_actors) if i % n == w] for w in range(n)]
        env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
        self.procs = []
        for group in self.groups:
            proc = subprocess.Popen([sys.executable, "-m", "policy.train.workers"], stdin=subprocess.PIPE,
                                    stdout=subprocess.PIPE, env=env)
            _send(proc.stdin, (cfg.to_dict(), group))
            self.procs.append(proc)
        self._running = False
        try:
            for w in range(n):
                self._receive(w)
        except BaseException:
            self._running = True            # kill them: they may be stuck
            self.close()
            raise

    def _receive(self, w: int):
        try:
            status, payload = pickle.load(self.procs[w].stdout)
        except (EOFError, pickle.UnpicklingError, OSError) as exc:
            raise RuntimeError(f"actor worker {w} stopped ({type(exc).__name__}); see its messages above") from exc
        if status == "error":
            raise RuntimeError(f"actor worker {w} failed:\n{payload}")
        return payload

    def _ask(self, cmd: str, payloads: list) -> list:
        for proc, payload in zip(self.procs, payloads):
            _send(proc.stdin, (cmd, payload))
        return [self._receive(w) for w in range(len(self.procs))]

    def start(self, params: dict, n_steps: int, eps: list[float], demo_prob: float) -> None:
        for proc in self.procs:
            _send(proc.stdin, ("run", (params, n_steps, eps, demo_prob)))
        self._running = True

    def finish(self) -> tuple[list[dict], list[dict]]:
        results = {}
        for w, group in enumerate(self.groups):
            for i, r in zip(group, self._receive(w)):
                results[i] = r
        self._running = False
        seqs, episodes = [], []
        for i in range(self.cfg.n_actors):
            seqs += results[i][0]
            episodes += results[i][1]
        return seqs, episodes

    def state_dicts(self) -> list[dict]:
        got = self._ask("state", [None] * len(self.procs))
        states = {}
        for group, group_states in zip(self.groups, got):
            states.update(zip(group, group_states))
        return [states[i] for i in range(self.cfg.n_actors)]

    def load_state_dicts(self, states: list[dict]) -> None:
        self._ask("load", [[states[i] for i in group] for group in self.groups])

    def close(self) -> None:
        if self._running:          # a phase's results were never read: the workers may block on them
            for proc in self.procs:
                proc.kill()
        for proc in self.procs:
            try:
                _send(proc.stdin, ("close", None))
                proc.stdin.close()
            except (OSError, ValueError):
                pass
        for proc in self.procs:
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            proc.stdout.close()
        self.procs = []


if __name__ == "__main__":
    worker_main()
