"""The trainee: a training round changes the head, reset restores it bit-exactly, the cached path
is identical to the plain one, and bad input raises ValueError leaving everything unchanged."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from perception.detector import Backbone, DetectorConfig, Head
from perception.trainee import Trainee, TraineeConfig


def _random_trainee(seed: int = 0, **cfg) -> Trainee:
    torch.manual_seed(seed)
    tcfg = TraineeConfig(**cfg)
    return Trainee(tcfg, backbone=Backbone(tcfg.detector), head=Head(tcfg.detector))


def _frames(n: int, seed: int = 1):
    """Noise frames with one bright square per frame, and the squares' boxes."""
    rng = np.random.default_rng(seed)
    frames = rng.integers(40, 140, (n, 84, 84, 3)).astype(np.uint8)
    boxes = np.zeros((n, 4), np.float32)
    for i in range(n):
        x, y = rng.integers(4, 60, 2)
        s = int(rng.integers(8, 20))
        frames[i, y:y + s, x:x + s] = (230, 40, 40)
        boxes[i] = [x, y, x + s, y + s]
    return frames, boxes


def _same(a: list[torch.Tensor], b: list[torch.Tensor]) -> bool:
    return len(a) == len(b) and all(torch.equal(x, y) for x, y in zip(a, b))


SYNCED = {"context_sync_rounds": 3}
"""Settings of an "all_synced" trainee in these tests: the scored context block follows every 3rd round."""


def _layers(online_layers: str) -> dict:
    return {"online_layers": online_layers, **(SYNCED if online_layers == "all_synced" else {})}


@pytest.mark.parametrize("online_layers", ["all", "all_synced", "cells"])
def test_training_round_changes_the_head_and_reset_restores_it_bit_exactly(online_layers):
    t = _random_trainee(**_layers(online_layers))
    frames, boxes = _frames(6)
    base = t.head_state()
    backbone_before = [p.detach().clone() for p in t.backbone.parameters()]
    losses = [t.train_round(frames[i], boxes[i]) for i in range(6)]
    trained = t.head_state()
    assert all(np.isfinite(losses))
    assert not _same(base, trained)
    online = slice(4, None) if online_layers == "cells" else slice(None)   # "cells": hidden and out only
    assert all(not torch.equal(a, b) for a, b in zip(base[online], trained[online]))
    assert all(torch.equal(a, b) for a, b in zip(base[:4], trained[:4])) == (online_layers == "cells")
    assert _same(backbone_before, [p.detach() for p in t.backbone.parameters()])  # frozen
    t.reset()
    assert _same(base, t.head_state())
    assert t.rounds == 0
    # after reset the same rounds give the same losses and weights: optimiser state and replay are fresh
    again = [t.train_round(frames[i], boxes[i]) for i in range(6)]
    assert again == losses
    assert _same(trained, t.head_state())


def test_reset_with_another_seed_changes_the_replay_draws():
    t = _random_trainee(replay_size=2)
    frames, boxes = _frames(8)
    runs = []
    for seed in (0, 1):
        t.reset(seed=seed)
        for i in range(8):
            t.train_round(frames[i], boxes[i])
        runs.append(t.head_state())
    assert not _same(runs[0], runs[1])


@pytest.mark.parametrize("online_layers", ["all", "all_synced", "cells"])
def test_cached_path_is_identical_to_the_plain_path(online_layers):
    frames, boxes = _frames(12)
    gt = boxes.copy()
    gt[3] = np.nan
    plain, cached = _random_trainee(**_layers(online_layers)), _random_trainee(**_layers(online_layers))
    cache = cached.prepare_views(frames)
    order = [0, 5, 5, 2, 11, 7, 0, 9]
    for i in order:
        assert plain.train_round(frames[i], boxes[i]) == cached.train_round_cached(cache, i, boxes[i])
        assert _same(plain.head_state(), cached.head_state())
    for i in (0, 3, 11):
        b1, s1 = plain.detect(frames[i])
        (b2, s2), = cached.detect_cached(cache, [i])
        np.testing.assert_array_equal(b1, b2)
        np.testing.assert_array_equal(s1, s2)
    views = np.array([1, 3, 4, 8, 10])
    assert plain.average_precision(frames, gt) == cached.average_precision_cached(cache, np.arange(12), gt)
    assert plain.average_precision(frames[views], gt[views]) == cached.average_precision_cached(cache, views, gt[views])
    # a cache serves any number of episodes: it does not depend on training
    cached.reset()
    plain.reset()
    assert plain.average_precision(frames, gt) == cached.average_precision_cached(cache, np.arange(12), gt)


def test_detect_returns_boxes_inside_the_image_best_first():
    t = _random_trainee()
    frames, _ = _frames(2)
    boxes, scores = t.detect(frames[0])
    assert boxes.dtype == np.float32 and scores.dtype == np.float32
    assert boxes.shape == (len(scores), 4) and 0 < len(scores) <= t.cfg.detector.top_k
    assert np.all(np.diff(scores) <= 0) and np.all((scores > 0) & (scores <= 1))
    assert np.all(boxes >= 0) and np.all(boxes <= 84) and np.all(boxes[:, 2:] >= boxes[:, :2])


BAD_BOXES = [
    ([10, 10, 10, 30], "zero or negative area"),
    ([30, 10, 20, 30], "zero or negative area"),
    ([np.nan, 10, 20, 30], "not finite"),
    ([-5, 10, 20, 30], "outside"),
    ([10, 10, 20, 90], "outside"),
    ([10, 10, 20], "4 numbers"),
    (None, "4 numbers"),
]
BAD_FRAMES = [
    (np.zeros((84, 84, 3), np.float32), "uint8"),
    (np.zeros((84, 84), np.uint8), "shape"),
    (np.zeros((96, 96, 3), np.uint8), "shape"),
    (np.zeros((2, 84, 84, 3), np.uint8), "shape"),
    ([[0, 0, 0]], "numpy array"),
]


@pytest.mark.parametrize("box,message", BAD_BOXES)
def test_bad_box_raises_and_leaves_the_trainee_unchanged(box, message):
    t = _random_trainee()
    frames, boxes = _frames(3)
    cache = t.prepare_views(frames)
    t.train_round(frames[0], boxes[0])
    before, rounds, replay = t.head_state(), t.rounds, len(t._replay)
    with pytest.raises(ValueError, match=message):
        t.train_round(frames[1], box)
    with pytest.raises(ValueError, match=message):
        t.train_round_cached(cache, 1, box)
    assert _same(before, t.head_state()) and t.rounds == rounds and len(t._replay) == replay
    # and the next good round is what it would have been without the bad calls
    t2 = _random_trainee()
    t2.train_round(frames[0], boxes[0])
    assert t.train_round(frames[2], boxes[2]) == t2.train_round(frames[2], boxes[2])
    assert _same(t.head_state(), t2.head_state())


@pytest.mark.parametrize("frame,message", BAD_FRAMES)
def test_bad_frame_raises_and_leaves_the_trainee_unchanged(frame, message):
    t = _random_trainee()
    before = t.head_state()
    with pytest.raises(ValueError, match=message):
        t.train_round(frame, [10, 10, 20, 20])
    with pytest.raises(ValueError, match=message):
        t.detect(frame)
    assert _same(before, t.head_state()) and t.rounds == 0


def test_bad_cache_use_raises():
    t, other = _random_trainee(), _random_trainee()
    frames, boxes = _frames(4)
    cache = t.prepare_views(frames)
    with pytest.raises(ValueError, match="view_index"):
        t.train_round_cached(cache, 4, boxes[0])
    with pytest.raises(ValueError, match="view_index"):
        t.train_round_cached(cache, 1.0, boxes[0])
    with pytest.raises(ValueError, match="view indices"):
        t.detect_cached(cache, [0, 7])
    with pytest.raises(ValueError, match="not made by this trainee"):
        other.train_round_cached(cache, 0, boxes[0])
    with pytest.raises(ValueError, match="gt_boxes must have shape"):
        t.average_precision_cached(cache, [0, 1], boxes[:3])
    with pytest.raises(ValueError, match="no view has a ground-truth box"):
        t.average_precision_cached(cache, [0, 1], np.full((2, 4), np.nan))
    assert t.rounds == 0


@pytest.mark.parametrize("field,value", [("lr", 0.0), ("lr", float("nan")), ("replay_size", -1),
                                         ("score_threshold", 1.5), ("torch_threads", 0)])
def test_bad_config_values_raise(field, value):
    with pytest.raises(ValueError, match=field):
        TraineeConfig(**{field: value})


def test_bad_detector_config_raises():
    with pytest.raises(ValueError, match="image_size"):
        DetectorConfig(image_size=30)
    with pytest.raises(ValueError, match="top_k"):
        DetectorConfig(top_k=0)


@pytest.mark.parametrize("online_layers", ["all", "all_synced", "cells"])
def test_a_subset_cache_detects_and_trains_like_the_views_it_holds(online_layers):
    frames, boxes = _frames(9)
    t = _random_trainee(online_layers=online_layers, context_sync_rounds=1)     # "all_synced": a sync each round
    cache = t.prepare_views(frames)
    assert t.subset(cache, np.arange(9)) is cache
    views = np.array([7, 2, 4])
    sub = t.subset(cache, views)
    assert sub.n_views == 3
    t.train_round_cached(cache, 4, boxes[4])
    b_sub, s_sub = t.detect_dense_cached(sub, np.arange(3))
    b_all, s_all = t.detect_dense_cached(cache, views)
    np.testing.assert_array_equal(b_sub, b_all)
    np.testing.assert_array_equal(s_sub, s_all)
    gt = boxes[views]
    assert t.average_precision_cached(sub, np.arange(3), gt) == t.average_precision_cached(cache, views, gt)
    with pytest.raises(ValueError, match="view indices"):
        t.subset(cache, [9])
    # a spare slot takes any view of the scene; the first m views are scored in place
    spare = t.subset(cache, views, spare=1)
    assert spare.n_views == 4
    t.copy_view(spare, 3, cache, 8)
    b_sp, s_sp = t.detect_dense_cached(spare, np.arange(4))
    b_ref, s_ref = t.detect_dense_cached(cache, [7, 2, 4, 8])
    np.testing.assert_array_equal(b_sp, b_ref)
    np.testing.assert_array_equal(s_sp, s_ref)
    with pytest.raises(ValueError, match="slot"):
        t.copy_view(spare, 4, cache, 0)


def test_the_whole_head_setting_warms_up_and_weights_negatives_as_torch_adam_with_lambda_lr():
    # online_layers="all" trains through torch: the reference is a copy of the head stepped by
    # Adam under LambdaLR with the same linear factor, on detection_loss with the same negative weight
    import copy

    from perception.detector import detection_loss, make_targets
    t = _random_trainee(online_layers="all", replay_size=0, warmup_rounds=4, neg_weight=0.1, lr=3e-3, ema_decay=0.0)
    ref = copy.deepcopy(t.head)
    opt = torch.optim.Adam(ref.parameters(), lr=3e-3)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda e: min(1.0, (e + 1) / 4))
    frames, boxes = _frames(6)
    cache = t.prepare_views(frames)
    for i in range(6):
        loss = t.train_round_cached(cache, i, boxes[i])
        opt.zero_grad()
        loss_ref = detection_loss(ref(cache.features[i:i + 1]), make_targets([boxes[i][None]], t.cfg.detector),
                                  neg_weight=0.1)
        loss_ref.backward()
        opt.step()
        sched.step()
        assert loss == pytest.approx(float(loss_ref.detach()), rel=1e-5)
        for a, b in zip(t.head.parameters(), ref.parameters()):
            np.testing.assert_allclose(a.detach().numpy(), b.detach().numpy(), atol=1e-6)


@pytest.mark.parametrize("field,value", [("warmup_rounds", -1), ("warmup_rounds", 2.5), ("neg_weight", 0.0),
                                         ("neg_weight", float("inf"))])
def test_bad_first_round_settings_raise(field, value):
    with pytest.raises(ValueError, match=field):
        TraineeConfig(**{field: value})
