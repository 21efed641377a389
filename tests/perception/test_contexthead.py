"""``online_layers = "all_synced"``: the whole head trains in numpy, and the scored context block
follows the fast one every k rounds (perception.contexthead). The references are torch's: the
head's own context block, autograd and Adam through the "all" trainee."""
from __future__ import annotations

import copy

import numpy as np
import pytest
import torch

from perception import kernels
from perception.cellhead import CellTargets
from perception.contexthead import ContextBlock
from perception.detector import DetectorConfig, Head, detection_loss, make_targets
from perception.trainee import TraineeConfig
from tests.perception.test_trainee import _frames, _random_trainee

CFG = DetectorConfig()
G, C = CFG.grid, CFG.feat_channels


def _head(seed=0) -> Head:
    torch.manual_seed(seed)
    head = Head(CFG)
    with torch.no_grad():                           # non-trivial taps and biases everywhere
        for p in head.parameters():
            p.add_(0.05 * torch.randn_like(p))
    return head.requires_grad_(False)


def _cells(n, seed=1) -> np.ndarray:
    return np.maximum(np.random.default_rng(seed).normal(size=(n, G * G, C)), 0).astype(np.float32)


def _maps(cells: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(cells).view(len(cells), G, G, C).permute(0, 3, 1, 2)


def test_the_depthwise_kernel_is_torchs_convolution():
    f = _cells(3)
    taps = np.random.default_rng(2).normal(size=(C, 9)).astype(np.float32)
    bias = np.random.default_rng(3).normal(size=C).astype(np.float32)
    out = np.empty((3, G, G, C), np.float32)
    kernels.depthwise_conv(f.reshape(3, G, G, C), taps, bias, CFG.context_dilation, out)
    d = CFG.context_dilation
    ref = torch.nn.functional.conv2d(_maps(f), torch.from_numpy(taps).view(C, 1, 3, 3), torch.from_numpy(bias),
                                     padding=d, dilation=d, groups=C).permute(0, 2, 3, 1).numpy()
    np.testing.assert_allclose(out, ref, rtol=1e-5, atol=1e-5)
    one = np.empty((1, G, G, C), np.float32)        # a view's output does not depend on the batch
    kernels.depthwise_conv(f[1:2].reshape(1, G, G, C), taps, bias, d, one)
    np.testing.assert_array_equal(one[0], out[1])


def test_the_block_forward_is_the_heads_context_block_for_scored_and_fast_weights():
    head = _head()
    block = ContextBlock(head.ctx_dw, head.ctx_pw, lr=1e-2)
    f = _cells(2)
    with torch.no_grad():
        ref = head.context(_maps(f)).reshape(-1, C).numpy()
    x = block.forward(f)
    assert x.shape == (2 * G * G, C + 1) and (x[:, -1] == 1).all()
    np.testing.assert_allclose(x[:, :C], ref, rtol=1e-5, atol=1e-5)
    block.params[2][:, -1] += 0.5                   # the fast weights only: the scored forward is unchanged
    block.params[0][:, 4] -= 0.3
    np.testing.assert_array_equal(block.forward(f), x)
    fast = copy.deepcopy(head)
    with torch.no_grad():
        fast.ctx_pw.bias.add_(0.5)
        fast.ctx_dw.weight[:, 0, 1, 1] -= 0.3
        ref_fast = fast.context(_maps(f)).reshape(-1, C).numpy()
    np.testing.assert_allclose(block.forward(f, fast=True)[:, :C], ref_fast, rtol=1e-5, atol=1e-5)
    assert not np.allclose(ref_fast, ref, atol=1e-2)


def test_the_gradient_of_every_head_parameter_is_autograds():
    t = _random_trainee(online_layers="all_synced", neg_weight=0.1)
    f = _cells(2, seed=4)
    boxes = np.array([[10., 12., 30., 40.], [40., 20., 70., 50.]])
    ref = copy.deepcopy(t.head).requires_grad_(True)
    targets = make_targets([b[None] for b in boxes], CFG)
    loss_ref = detection_loss(ref(_maps(f).contiguous()), targets, t.cfg.reg_weight, t.cfg.neg_weight)
    loss_ref.backward()
    x, saved = t._context.forward(f, fast=True, keep=True)
    loss, grads, d_x = t._cell_head.loss_and_grads(x, CellTargets.from_detector(targets, G * G), input_grad=True)
    taps, dw_bias, pw = t._context.backward(saved, d_x)
    assert loss == pytest.approx(float(loss_ref.detach()), rel=1e-5)
    got = {"ctx_dw.weight": taps.reshape(C, 1, 3, 3), "ctx_dw.bias": dw_bias,
           "ctx_pw.weight": pw[:, :C].reshape(C, C, 1, 1), "ctx_pw.bias": pw[:, C],
           "hidden.weight": grads[0][:, :C], "hidden.bias": grads[0][:, C]}
    for name, p in ref.named_parameters():
        if name in got:
            g = p.grad.numpy()
            np.testing.assert_allclose(got[name], g, rtol=1e-4, atol=1e-5 * max(1.0, float(np.abs(g).max())),
                                       err_msg=name)


def test_with_a_sync_every_round_and_no_average_it_trains_as_torch_does_the_whole_head():
    # "all" steps the whole head with torch's autograd and Adam; "all_synced" with k = 1 and no
    # average must take the same steps (to float rounding), the warm-up and the replay included
    settings = dict(replay_size=2, warmup_rounds=3, neg_weight=0.1, lr=3e-3, ema_decay=0.0)
    ref = _random_trainee(online_layers="all", **settings)
    t = _random_trainee(online_layers="all_synced", context_sync_rounds=1, **settings)
    frames, boxes = _frames(8)
    cr, ct = ref.prepare_views(frames), t.prepare_views(frames)
    for i in range(8):
        assert t.train_round_cached(ct, i, boxes[i]) == pytest.approx(ref.train_round_cached(cr, i, boxes[i]), rel=1e-4)
        for (name, a), b in zip(ref.head.named_parameters(), t.head.parameters()):
            np.testing.assert_allclose(b.numpy(), a.detach().numpy(), atol=2e-5, err_msg=f"round {i}: {name}")
    np.testing.assert_allclose(t.detect_dense_cached(ct, range(8))[1], ref.detect_dense_cached(cr, range(8))[1],
                               atol=1e-4)


def test_the_scored_context_block_moves_only_every_kth_round_by_the_k_round_average():
    decay, k = 0.8, 3
    t = _random_trainee(online_layers="all_synced", ema_decay=decay, context_sync_rounds=k)
    frames, boxes = _frames(7)
    cache = t.prepare_views(frames)
    block = t._context
    scored = [s.copy() for s in block.scored]
    cells = [s.copy() for s in t._cell_head.scored]
    for i in range(7):
        t.train_round_cached(cache, i, boxes[i])
        assert not any(np.array_equal(a, b) for a, b in zip(cells, t._cell_head.scored))   # the cells: every round
        cells = [s.copy() for s in t._cell_head.scored]
        if (i + 1) % k:
            for a, b in zip(scored, block.scored):
                np.testing.assert_array_equal(a, b)
        else:
            expect = [s + np.float32(1 - decay ** k) * (p - s) for s, p in zip(scored, block.params)]
            for a, b in zip(expect, block.scored):
                np.testing.assert_allclose(b, a, rtol=0, atol=1e-7)
            assert not any(np.array_equal(a, b) for a, b in zip(scored, block.params))  # the fast ones differ
            scored = [s.copy() for s in block.scored]
    # the module (what a saved detector holds) has the scored block, not the fast one
    np.testing.assert_array_equal(t.head.ctx_pw.weight.numpy().reshape(C, C), block.scored[2][:, :C])
    np.testing.assert_array_equal(t.head.ctx_dw.weight.numpy().reshape(C, 9), block.scored[0])


def test_a_views_scored_row_is_recomputed_after_a_sync_and_only_then():
    t = _random_trainee(online_layers="all_synced", context_sync_rounds=2)
    frames, boxes = _frames(6)
    cache = t.prepare_views(frames)
    t.detect_dense_cached(cache, range(6))          # every row computed under the base block
    rows = cache.frozen.copy()
    t.train_round_cached(cache, 0, boxes[0])        # round 1: no sync, the rows stay valid
    t.detect_dense_cached(cache, range(6))
    np.testing.assert_array_equal(cache.frozen, rows)
    t.train_round_cached(cache, 1, boxes[1])        # round 2: a sync
    _, scores = t.detect_dense_cached(cache, [0, 2, 4])
    assert not np.array_equal(cache.frozen[[0, 2, 4]], rows[[0, 2, 4]])
    np.testing.assert_array_equal(cache.frozen[[1, 3, 5]], rows[[1, 3, 5]])   # not read yet: not recomputed
    fresh = t.prepare_views(frames)                 # a new cache computes every row under the same block
    np.testing.assert_array_equal(t.detect_dense_cached(fresh, [0, 2, 4])[1], scores)
    with torch.no_grad():
        ref = t.head.context(_maps(cache.cells[[0, 2, 4]])).numpy()
    np.testing.assert_allclose(cache.frozen[[0, 2, 4], :, :C], ref, rtol=1e-5, atol=1e-5)
    # a copied view is stale in its new slot even if the slot's old row was current
    spare = t.subset(cache, [0, 1], spare=1)
    t.detect_dense_cached(spare, range(3))
    t.copy_view(spare, 2, cache, 5)
    np.testing.assert_array_equal(t.detect_dense_cached(spare, [2])[1], t.detect_dense_cached(cache, [5])[1])


def test_the_setting_is_named_in_the_description_and_checked():
    cfg = TraineeConfig(online_layers="all_synced")
    assert cfg.online_lr == 6e-3 and cfg.describe()["context_sync_rounds"] == 10
    assert "context_sync_rounds" not in TraineeConfig(online_layers="cells").describe()
    for bad in (0, -1, 2.5, True, "10"):
        with pytest.raises(ValueError, match="context_sync_rounds"):
            TraineeConfig(online_layers="all_synced", context_sync_rounds=bad)
    t = _random_trainee(online_layers="all_synced")
    own = t.prepare_views(_frames(2)[0])
    adopted = t.adopt_views(own.inputs.copy())      # another process's cache: the backbone's cells
    assert own.inputs.shape == (2, G * G, C)
    np.testing.assert_array_equal(t.detect_dense_cached(adopted, [0, 1])[1], t.detect_dense_cached(own, [0, 1])[1])
    with pytest.raises(ValueError, match="inputs"):
        t.adopt_views(own.inputs[:, :, :5])
