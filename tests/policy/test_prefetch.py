"""The prefetch worker's hand-over: bad arrays are refused, a mismatch with this process is an error."""
import numpy as np
import pytest

from perception.trainee import Trainee
from policy.prefetch import ScenePrefetcher, _Worker, check_same_inputs


def test_adopt_views_checks_what_it_is_given():
    t = Trainee()
    frames = np.random.default_rng(0).integers(0, 256, (2, 84, 84, 3), dtype=np.uint8)
    own = t.prepare_views(frames)
    adopted = t.adopt_views(own.inputs.copy())
    assert np.array_equal(t.detect_dense_cached(adopted, [0, 1])[1], t.detect_dense_cached(own, [0, 1])[1])
    for bad in (own.inputs.astype(np.float64), own.inputs[:, :5], own.inputs[:0]):
        with pytest.raises(ValueError, match="inputs must be float32"):
            t.adopt_views(bad)
    with pytest.raises(RuntimeError, match="differ from this process"):
        check_same_inputs(own.inputs[:1], own.inputs[:1] + 1e-7, 42)


def test_take_without_a_request_and_a_worker_error():
    pf = ScenePrefetcher(84, None, None, Trainee().cfg, timeout_s=60)
    try:
        assert pf.take(1_000_000) is None                 # never asked for
        pf.request(-1)                                    # generate_scene refuses a negative seed
        assert pf.take(-1) is None and len(pf.errors) == 1 and "scene -1" in pf.errors[0]
    finally:
        pf.close()


def test_close_ends_the_reader_before_closing_its_stream():
    """The reader thread is gone once close() returns, and a stream closed under it counts as a
    lost worker rather than an exception in the thread (it was, in a full suite run)."""
    import io
    import queue
    import threading
    pf = ScenePrefetcher(84, None, None, Trainee().cfg, timeout_s=60)
    pf.request(-1)                                        # starts the worker (which refuses the seed)
    assert pf.wait_ready(60)
    reader = pf._reader
    pf.close()
    assert not reader.is_alive()
    closed = io.BytesIO(b"")
    closed.close()
    results, ready = queue.Queue(), threading.Event()
    _Worker.read(closed, results, ready)          # ValueError: I/O operation on closed file
    assert results.get_nowait() is None and ready.is_set()


def test_a_reseed_drops_what_was_asked_for_and_a_lost_worker_stays_lost(tmp_path):
    from perception.world import seeds
    a, b, c = (int(s) for s in seeds.TRAIN_SEEDS[:3])
    pf = ScenePrefetcher(84, tmp_path, None, Trainee().cfg, timeout_s=120)
    try:
        pf.request(a)
        pf.request(b)
        pf.drop_all()                                     # the env was reseeded: a and b are stale
        pf.request(c)
        got = pf.take(c)
        assert got is not None and got["rgb"].shape == (180, 84, 84, 3) and got["inputs"].dtype == np.float32
        assert pf.take(a) is None and pf.take(b) is None and not pf._ready and not pf.errors
        pf._proc.kill()                                   # the worker dies
        pf._proc.wait()
        pf.request(a)
        assert pf.take(a) is None and pf.errors and pf._proc is None
        pf.request(b)                                     # no new worker is started
        assert pf._proc is None and pf.take(b) is None
    finally:
        pf.close()
