"""``TraineeConfig.online_layers = "cells"`` (the default before issue #21): the context block stays at the base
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
    assert TraineeConfig().online_layers == "all_synced" and TraineeConfig().online_lr == 6e-3
    assert TraineeConfig(online_layers="cells").online_lr == 1e-2
    assert TraineeConfig(online_layers="all").online_lr == 3e-3
    assert TraineeConfig(online_layers="all", lr=5e-4).online_lr == 5e-4
    t = _random_trainee(online_layers="cells")
    assert t._cell_head.lr == 1e-2


def test_thread_limits_hold_while_the_trainee_computes_and_are_restored_after():
    import threadpoolctl
    with pytest.raises(ValueError, match="blas_threads"):
        TraineeConfig(blas_threads=0)
    controller = threadpoolctl.ThreadpoolController()
    blas = [lib for lib in controller.lib_controllers if lib.user_api == "blas"]
    torch_before, blas_before = torch.get_num_threads(), [lib.get_num_threads() for lib in blas]
    outside = (3 if torch_before != 3 else 2)           # a process setting the trainee must not keep
    torch.set_num_threads(outside)
    for lib in blas:
        lib.set_num_threads(2)
    try:
        t = _random_trainee(torch_threads=1, blas_threads=1)
        assert torch.get_num_threads() == outside              # construction changes nothing
        assert all(lib.get_num_threads() == 2 for lib in blas)
        seen = []
        hidden = t._cell_head.hidden

        def spy(x):
            seen.append((torch.get_num_threads(), [lib.get_num_threads() for lib in blas]))
            return hidden(x)
        t._cell_head.hidden = spy
        frames, boxes = _frames(3)
        t.detect(frames[0])                                    # nested: detect → prepare_views, detect_cached
        cache = t.prepare_views(frames)
        t.average_precision_cached(cache, np.arange(3), boxes)
        assert seen and all(s == (1, [1] * len(blas)) for s in seen)
        assert torch.get_num_threads() == outside               # restored after each call
        assert all(lib.get_num_threads() == 2 for lib in blas)
    finally:
        torch.set_num_threads(torch_before)
        for lib, n in zip(blas, blas_before):
            lib.set_num_threads(n)


def test_owner_keys_are_never_reused():
    # the address (id) of a collected trainee is soon reused by a new one, so an id-keyed stale
    # cache would pass its check; the owner key is a process-wide counter
    frame = _frames(1)[0]
    keys, ids = [], set()
    for _ in range(60):
        t = _random_trainee()
        keys.append(t.prepare_views(frame).owner_key)
        ids.add(id(t))
        del t
    assert len(set(keys)) == len(keys)
    assert len(ids) < len(keys)          # the premise: addresses were reused meanwhile
