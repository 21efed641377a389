"""The prefetch worker's hand-over: bad arrays are refused, a mismatch with this process is an error."""
import numpy as np
import pytest

from perception.trainee import Trainee
from policy.prefetch import ScenePrefetcher, check_same_inputs


def test_adopt_views_checks_what_it_is_given():
    t = Trainee()
    frames = np.random.default_rng(0).integers(0, 256, (2, 84, 84, 3), dtype=np.uint8)
    own = t.prepare_views(frames)
    adopted = t.adopt_views(own.frozen.copy())
    assert np.array_equal(t.detect_dense_cached(adopted, [0, 1])[1], t.detect_dense_cached(own, [0, 1])[1])
    for bad in (own.frozen.astype(np.float64), own.frozen[:, :5], own.frozen[:0]):
        with pytest.raises(ValueError, match="inputs must be float32"):
            t.adopt_views(bad)
    with pytest.raises(RuntimeError, match="differ from this process"):
        check_same_inputs(own.frozen[:1], own.frozen[:1] + 1e-7, 42)


def test_take_without_a_request_and_a_worker_error():
    pf = ScenePrefetcher(84, None, None, Trainee().cfg, timeout_s=60)
    try:
        assert pf.take(1_000_000) is None                 # never asked for
        pf.request(-1)                                    # generate_scene refuses a negative seed
        assert pf.take(-1) is None and len(pf.errors) == 1 and "scene -1" in pf.errors[0]
    finally:
        pf.close()
