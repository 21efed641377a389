"""``TraineeConfig.online_layers = "cells"`` (the default): the context block stays at the base
weights and is cached per scene, and the cached context is the head's own context block (so
"cells" detects exactly like "all" before any training). Which layers train, and the cached path's
bit-identity with the plain path, for both settings: test_trainee.py."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from perception.trainee import TraineeConfig
from tests.perception.test_trainee import _frames, _random_trainee


def test_cells_cache_holds_the_context_of_every_view():
    # (the bit-identity of the cached and plain paths is tested for both settings in test_trainee.py)
    frames, _ = _frames(5)
    cache = _random_trainee(online_layers="cells").prepare_views(frames)
    assert cache.frozen.shape == (5, 21 * 21, 49) and (cache.frozen[..., -1] == 1).all() and cache.frozen.dtype == np.float32 and cache.features is None
    full = _random_trainee(online_layers="all").prepare_views(frames)
    assert full.frozen is None and full.features.shape == (5, 48, 21, 21)


def test_cached_context_is_the_heads_context_block():
    frames, gt = _frames(8)
    cells, full = _random_trainee(online_layers="cells"), _random_trainee(online_layers="all")
    cache = cells.prepare_views(frames)
    with torch.no_grad():
        direct = full.head(full.prepare_views(frames).features)
        from_cache = cells.head.cells(torch.from_numpy(cache.frozen[..., :-1].copy()))
    np.testing.assert_allclose(from_cache.numpy(), direct.numpy(), atol=1e-5)
    # same base weights: the same AP before training (P_0 unchanged by construction)
    ap_cells = cells.average_precision_cached(cache, np.arange(8), gt)
    ap_full = full.average_precision_cached(full.prepare_views(frames), np.arange(8), gt)
    assert ap_cells == pytest.approx(ap_full, abs=1e-9)


def test_a_cache_of_the_other_setting_is_refused():
    frames, boxes = _frames(3)
    cells = _random_trainee(online_layers="cells")
    all_cache = _random_trainee(online_layers="all").prepare_views(frames)
    with pytest.raises(ValueError, match="not made by this trainee"):
        cells.train_round_cached(all_cache, 0, boxes[0])
    assert cells.rounds == 0


def test_bad_online_layers_value_raises():
    with pytest.raises(ValueError, match="online_layers"):
        TraineeConfig(online_layers="head")
    with pytest.raises(ValueError, match="lr"):
        TraineeConfig(lr=0.0)


def test_the_learning_rate_defaults_per_setting():
    assert TraineeConfig().online_layers == "cells" and TraineeConfig().online_lr == 1e-2
    assert TraineeConfig(online_layers="all").online_lr == 3e-3
    assert TraineeConfig(online_layers="all", lr=5e-4).online_lr == 5e-4
    t = _random_trainee()
    assert t._cell_head.lr == 1e-2


def test_blas_threads_is_applied_and_checked():
    import threadpoolctl
    with pytest.raises(ValueError, match="blas_threads"):
        TraineeConfig(blas_threads=0)
    before = threadpoolctl.threadpool_info()
    try:
        _random_trainee(blas_threads=1)
        assert all(p["num_threads"] == 1 for p in threadpoolctl.threadpool_info() if p["user_api"] == "blas")
    finally:
        for p in before:
            if p["user_api"] == "blas":
                threadpoolctl.threadpool_limits(p["num_threads"], user_api="blas")
