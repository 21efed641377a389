"""``TraineeConfig.online_layers = "cells"``: the context block stays at the base weights and is
cached per scene; the cached path stays bit-identical to the plain path, and the cached context
is the head's own context block (so "cells" detects exactly like "all" before any training).
The cached path's bit-identity with the plain path, for both settings: test_trainee.py."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from perception.trainee import TraineeConfig
from tests.perception.test_trainee import _frames, _random_trainee, _same


def _ctx_state(t) -> list[torch.Tensor]:
    return [p.detach().clone() for m in (t.head.ctx_dw, t.head.ctx_pw) for p in m.parameters()]


def _cell_state(t) -> list[torch.Tensor]:
    return [p.detach().clone() for m in (t.head.hidden, t.head.out) for p in m.parameters()]


def test_cells_trains_only_the_per_cell_layers_and_reset_restores_them():
    t = _random_trainee(online_layers="cells")
    frames, boxes = _frames(6)
    ctx0, cells0 = _ctx_state(t), _cell_state(t)
    losses = [t.train_round(frames[i], boxes[i]) for i in range(6)]
    assert all(np.isfinite(losses))
    assert _same(ctx0, _ctx_state(t))                                   # frozen
    assert all(not torch.equal(a, b) for a, b in zip(cells0, _cell_state(t)))
    trained = t.head_state()
    t.reset()
    assert _same(ctx0 + cells0, _ctx_state(t) + _cell_state(t)) and t.rounds == 0
    assert [t.train_round(frames[i], boxes[i]) for i in range(6)] == losses
    assert _same(trained, t.head_state())


def test_cells_cache_holds_the_context_of_every_view():
    # (the bit-identity of the cached and plain paths is tested for both settings in test_trainee.py)
    frames, _ = _frames(5)
    cache = _random_trainee(online_layers="cells").prepare_views(frames)
    assert cache.context is not None and cache.context.shape == (5, 21 * 21, 48)
    assert _random_trainee().prepare_views(frames).context is None


def test_cached_context_is_the_heads_context_block():
    frames, gt = _frames(8)
    cells, full = _random_trainee(online_layers="cells"), _random_trainee()
    cache = cells.prepare_views(frames)
    with torch.no_grad():
        direct = full.head(cache.features)
    np.testing.assert_allclose(cells.head.cells(cache.context).detach().numpy(), direct.numpy(), atol=1e-5)
    # same base weights: the same AP before training (P_0 unchanged by construction)
    ap_cells = cells.average_precision_cached(cache, np.arange(8), gt)
    ap_full = full.average_precision_cached(full.prepare_views(frames), np.arange(8), gt)
    assert ap_cells == pytest.approx(ap_full, abs=1e-9)


def test_a_cache_of_the_other_setting_is_refused():
    frames, boxes = _frames(3)
    cells = _random_trainee(online_layers="cells")
    all_cache = _random_trainee().prepare_views(frames)
    with pytest.raises(ValueError, match="not made by this trainee"):
        cells.train_round_cached(all_cache, 0, boxes[0])
    assert cells.rounds == 0


def test_bad_online_layers_value_raises():
    with pytest.raises(ValueError, match="online_layers"):
        TraineeConfig(online_layers="head")
