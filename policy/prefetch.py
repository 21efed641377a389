"""Scenes prepared ahead, in a worker process, so that an environment's reset does not wait for them.

A new scene costs far more than an episode's steps: rendering its 180 views (MuJoCo on Mesa's
software renderer) and computing what the trainee's online layers take for them
(:meth:`perception.trainee.Trainee.prepare_views`) take most of a second, while a training episode
under a good policy lasts about half a second. The environment draws each next scene one episode
ahead and hands it to a :class:`ScenePrefetcher`; its worker (a spawned process with its own
renderer and its own copy of the trainee's frozen layers) loads the scene from the disk cache or
renders it (and writes it to the cache), prepares the trainee's inputs, and sends both back. The
results are the same arrays the environment would compute itself (the same code on the same
frames, one thread); the environment checks one view of each against its own trainee.

If the worker fails on a scene, dies or hangs, the environment prepares that scene itself and
says why in :attr:`ScenePrefetcher.errors`; a lost worker is not restarted.
"""
from __future__ import annotations

import os
import pickle
import queue
import signal
import subprocess
import sys
import threading
import time
import traceback
import weakref
from pathlib import Path

import numpy as np

from perception.trainee import TraineeConfig

READY = ("ready",)
"""The worker's first message: imports done, renderer and trainee built."""
MAX_AHEAD = 3
"""Scenes asked for or prepared but not yet taken, at most (each holds ≈ 20 MB)."""
STOP_WAIT_S = 1.0
"""How long closing waits for the worker to end before killing it. An idle worker ends at once; one
busy on scenes nobody will take is killed (the scene cache is written atomically)."""


def _send(stream, obj) -> None:
    pickle.dump(obj, stream, protocol=pickle.HIGHEST_PROTOCOL)
    stream.flush()


def worker_main(stdin=None, stdout=None) -> None:
    """The worker's loop (``python -m policy.prefetch``): its settings, then one scene seed at a
    time in on stdin, ``(seed, arrays, error)`` out on stdout; ends on ``None`` or end of input
    (the env, or the process that owns it, is gone), and quietly on a broken pipe (its owner
    exited before reading the last answer). Ctrl-C is the owner's to handle: the worker ends when
    its owner closes it or exits."""
    if stdout is None:               # the pipe is ours alone: anything else printed goes to stderr
        stdout = os.fdopen(os.dup(1), "wb")
        os.dup2(2, 1)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    stdin = stdin or sys.stdin.buffer
    try:
        _serve(stdin, stdout)
    except BrokenPipeError:
        try:
            stdout.close()
        except OSError:              # its buffer still holds what could not be written
            pass


def _serve(stdin, stdout) -> None:
    try:
        size, cache_dir, n_obs, trainee_cfg = pickle.load(stdin)
    except EOFError:
        return
    from perception.trainee import Trainee
    from policy.scenes import SceneSupply

    supply = SceneSupply(size, memory_scenes=1, cache_dir=cache_dir, n_obs=n_obs)
    trainee = Trainee(trainee_cfg)
    _send(stdout, READY)
    while True:
        try:
            seed = pickle.load(stdin)
        except EOFError:
            return
        if seed is None:
            return
        try:
            views = supply.get(seed)
            cache = trainee.prepare_views(views.rgb)
            inputs = cache.inputs
            answer = (seed, {"rgb": views.rgb, "box": views.box, "visible": views.visible,
                             "visible_frac": views.visible_frac, "inputs": inputs}, None)
        except Exception:                                   # reported to the env, which prepares it itself
            answer = (seed, None, traceback.format_exc())
        _send(stdout, answer)


class ScenePrefetcher:
    """One worker process preparing scenes by seed, in the order asked, up to ``MAX_AHEAD`` ahead.

    The worker is a plain child process (``python -m policy.prefetch``, pickles over its pipes),
    not a multiprocessing one: it starts from any script, with or without a ``__main__`` guard,
    and from inside a vector env's daemonic workers."""

    def __init__(self, size: int, cache_dir: Path | None, n_obs: int | None, trainee_cfg: TraineeConfig,
                 *, timeout_s: float = 120.0):
        self._args = (int(size), None if cache_dir is None else str(cache_dir), n_obs, trainee_cfg)
        self.timeout_s = float(timeout_s)
        self._proc: subprocess.Popen | None = None
        self._pending: list[int] = []
        self._ready: dict[int, dict] = {}
        self._unwanted: set[int] = set()       # asked for before a reseed: dropped when they arrive
        self._lost = False                     # the worker failed: no new one is started
        self.errors: list[str] = []
        self.stats = {"requested": 0, "taken": 0, "waited_s": 0.0}

    def _start(self) -> None:
        self._worker = _Worker()
        # Runs at close(), when the prefetcher is collected, or at interpreter exit (atexit, before
        # daemon threads are frozen), whichever comes first; it holds the worker, never ``self``.
        self._finalizer = weakref.finalize(self, self._worker.shutdown)
        self._proc, self._results, self._ready_event = self._worker.proc, self._worker.results, self._worker.ready
        self._reader = self._worker.reader
        _send(self._proc.stdin, self._args)

    def wait_ready(self, timeout_s: float | None = None) -> bool:
        """Block until the worker has started (True), if one was started; False on a time-out."""
        if self._proc is None:
            return False
        return self._ready_event.wait(self.timeout_s if timeout_s is None else timeout_s)

    def _accept(self, got) -> None:
        """File one answer of the worker: arrays into ``_ready``, an error into ``errors``."""
        got_seed, arrays, error = got
        self._pending.remove(got_seed)
        if got_seed in self._unwanted:
            self._unwanted.discard(got_seed)
        elif error is not None:
            self.errors.append(f"scene {got_seed}: {error}")
        else:
            self._ready[got_seed] = arrays

    def _drain(self) -> None:
        """File the answers that have arrived, without waiting."""
        while self._proc is not None:
            try:
                got = self._results.get_nowait()
            except queue.Empty:
                return
            if got is None:
                self._fail("the prefetch worker stopped")
                return
            self._accept(got)

    def _fail(self, why: str) -> None:
        self.errors.append(f"{why}; preparing scenes in this process from now on")
        self._lost = True
        self.close()

    def request(self, seed: int) -> None:
        """Start preparing ``seed`` (no-op if it is already asked for or ready, if ``MAX_AHEAD``
        scenes are in hand, or if the worker was lost)."""
        seed = int(seed)
        self._drain()
        if self._lost:
            return
        self._unwanted.discard(seed)           # asked for again after a reseed: wanted after all
        if seed in self._pending or seed in self._ready or len(self._pending) + len(self._ready) >= MAX_AHEAD:
            return
        try:
            if self._proc is None:
                self._start()
            _send(self._proc.stdin, seed)
        except OSError as e:                               # the worker could not start or has died
            self._fail(f"scene {seed}: the prefetch worker is gone ({e})")
            return
        self._pending.append(seed)
        self.stats["requested"] += 1

    def take(self, seed: int) -> dict | None:
        """The prepared arrays of ``seed`` if it was asked for (waiting for it if needed), else None.
        A worker that failed or died yields None and the caller prepares the scene itself."""
        seed = int(seed)
        if seed not in self._pending and seed not in self._ready:
            return None
        t0 = time.perf_counter()
        while seed not in self._ready:
            try:
                got = self._results.get(timeout=self.timeout_s)
            except queue.Empty:
                got = None
            if got is None:
                self._fail(f"scene {seed}: no answer from the prefetch worker in {self.timeout_s} s "
                           f"(it stopped or hangs)")
                return None
            self._accept(got)
            if seed not in self._pending and seed not in self._ready:    # the worker failed on it
                return None
        self.stats["waited_s"] += time.perf_counter() - t0
        self.stats["taken"] += 1
        return self._ready.pop(seed)

    def drop_all(self) -> None:
        """Forget every scene asked for so far (a reseeded env drew a new sequence): prepared ones
        now, pending ones when they arrive."""
        self._ready.clear()
        self._unwanted.update(self._pending)

    def close(self) -> None:
        """End the worker and its reader thread (idempotent; also run at exit for a prefetcher never closed)."""
        if self._proc is not None:
            self._finalizer()
            self._proc = None
        self._pending.clear()
        self._ready.clear()
        self._unwanted.clear()


class _Worker:
    """The worker process and the thread that reads its answers: what must be shut down, kept apart
    from :class:`ScenePrefetcher` so that ``weakref.finalize`` can end it without keeping the
    prefetcher alive.

    Shutting down in the wrong order is what crashed an interpreter whose env was never closed: a
    ``__del__`` run at finalization, with the reader (a daemon thread) frozen inside a read of the
    worker's stdout, closed that stream and died on its buffer's lock (``_enter_buffered_busy``).
    So :meth:`shutdown` runs from atexit at the latest (daemon threads still run then), ends the
    worker first, closes its stdout only once the reader has returned, and never closes a stream
    the reader may still hold."""

    def __init__(self) -> None:
        env = {**os.environ, "LP_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
        self.proc = subprocess.Popen([sys.executable, "-m", "policy.prefetch"], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, env=env)
        self.results: queue.Queue = queue.Queue()
        self.ready = threading.Event()
        self.reader = threading.Thread(target=self.read, args=(self.proc.stdout, self.results, self.ready),
                                       name="curiosity-prefetch-reader", daemon=True)
        self.reader.start()

    @staticmethod
    def read(stream, results: queue.Queue, ready: threading.Event) -> None:
        while True:
            try:
                got = pickle.load(stream)
            except (EOFError, OSError, ValueError, pickle.UnpicklingError):
                results.put(None)                          # the worker is gone (ValueError: the stream was closed)
                ready.set()
                return
            if got == READY:
                ready.set()
            else:
                results.put(got)

    def shutdown(self) -> None:
        proc = self.proc
        try:
            _send(proc.stdin, None)                        # an idle worker ends at once
            proc.stdin.close()
            proc.wait(timeout=STOP_WAIT_S)
        except (OSError, ValueError, subprocess.TimeoutExpired):
            proc.kill()
            proc.wait()
        self.reader.join(timeout=STOP_WAIT_S)              # the worker has exited: its stdout ends, the reader returns
        if not self.reader.is_alive():                     # (a stream closed under the reader is never closed here)
            proc.stdout.close()


def check_same_inputs(mine: np.ndarray, theirs: np.ndarray, seed: int) -> None:
    """The worker's trainee inputs for view 0 must equal this process's (same weights, same code)."""
    if mine.shape != theirs.shape or not np.array_equal(mine, theirs):
        raise RuntimeError(f"scene {seed}: the prefetch worker's trainee inputs differ from this process's "
                           f"(different weights or settings?); build the env with prefetch=False")


if __name__ == "__main__":
    worker_main()
