"""The steady trainee (issue #21): the fast weights train exactly as without averaging, what
detects is their moving average, a mission's detector file holds that average, and the per-round
figures of the bench mean what they say."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from perception import study
from perception.cellhead import CellHead, CellTargets, with_ones
from perception.detector import DetectorConfig, Head, make_targets
from perception.trainee import Trainee, TraineeConfig
from tests.perception.test_trainee import _frames, _random_trainee as _trainee

CFG = DetectorConfig()
L = CFG.grid * CFG.grid


def _batch(rng):
    """Two views of random cells with one box each, as the learner takes them."""
    x1, y1 = rng.uniform(0, 50, 2)
    x = torch.relu(torch.randn(2, L, CFG.feat_channels, generator=torch.Generator().manual_seed(int(rng.integers(1e9)))))
    targets = make_targets([np.array([[x1, y1, x1 + 20, y1 + 16]])] * 2, CFG)
    return with_ones(x.reshape(-1, x.shape[-1]).numpy()), CellTargets.from_detector(targets, L)


def test_cellhead_average_follows_the_fast_weights_which_train_as_without_it():
    torch.manual_seed(0)
    plain_head, avg_head = Head(CFG), Head(CFG)
    avg_head.load_state_dict(plain_head.state_dict())
    plain = CellHead(plain_head.hidden, plain_head.out, lr=1e-2, warmup_steps=3)
    avg = CellHead(avg_head.hidden, avg_head.out, lr=1e-2, warmup_steps=3, ema_decay=0.8)
    expect = [p.copy() for p in avg.scored]
    rng = np.random.default_rng(2)
    for _ in range(8):
        x, t = _batch(rng)
        assert plain.train_step(x, t) == avg.train_step(x, t)       # same loss: the fast weights are the same
        for a, b in zip(plain.params, avg.params):
            np.testing.assert_array_equal(a, b)
        expect = [e + np.float32(0.2) * (p - e) for e, p in zip(expect, avg.params)]
        for s, e in zip(avg.scored, expect):
            np.testing.assert_allclose(s, e, rtol=0, atol=1e-7)
    # the module and the detection path hold the average, not the fast weights
    np.testing.assert_array_equal(avg_head.out.weight.detach().numpy(), avg.scored[1])
    np.testing.assert_array_equal(avg_head.hidden.weight.detach().numpy(), avg.scored[0][:, :-1])
    x, _ = _batch(rng)
    h = x @ avg.scored[0].T
    np.testing.assert_allclose(avg.objectness(avg.hidden(x)), np.maximum(h, 0) @ avg.scored[1][0] + avg.scored[2][0],
                               rtol=1e-5, atol=1e-5)
    assert not np.allclose(avg.scored[1], avg.params[1])
    avg.reset()                                     # reset: the fast weights take the module's (scored) weights
    for p, s in zip(avg.params, avg.scored):
        np.testing.assert_array_equal(p, s)
    with pytest.raises(ValueError, match="ema_decay"):
        CellHead(avg_head.hidden, avg_head.out, lr=1e-2, ema_decay=1.0)


@pytest.mark.parametrize("online_layers", ["cells", "all", "all_synced"])
def test_the_trainee_detects_with_the_average_of_the_plain_trainees_weights(online_layers):
    # the same rounds with and without averaging: the averaged trainee's head is, after each round,
    # the moving average of the plain trainee's head, and its detections are that head's
    # ("all_synced" with a sync every round is the "all" average; tests/perception/test_contexthead.py
    # has the syncs every k rounds)
    decay = 0.75
    plain = _trainee(online_layers=online_layers, ema_decay=0.0, context_sync_rounds=1)
    avg = _trainee(online_layers=online_layers, ema_decay=decay, context_sync_rounds=1)
    frames, boxes = _frames(6)
    cp, ca = plain.prepare_views(frames), avg.prepare_views(frames)
    expect = [p.detach().clone() for p in avg.head_state()]
    for i in range(6):
        assert plain.train_round_cached(cp, i, boxes[i]) == pytest.approx(avg.train_round_cached(ca, i, boxes[i]),
                                                                         rel=1e-6)
        expect = [e + (1 - decay) * (p - e) for e, p in zip(expect, plain.head_state())]
        for got, e in zip(avg.head_state(), expect):
            torch.testing.assert_close(got, e, rtol=0, atol=2e-6)
    ref = _trainee(online_layers=online_layers, ema_decay=0.0)     # a plain trainee holding the average
    with torch.no_grad():
        for p, e in zip(ref.head.parameters(), avg.head_state()):
            p.copy_(e)
    if ref._cell_head is not None:
        ref._cell_head.reset()
    if ref._context is not None:
        ref._context.reset()
    b_avg, s_avg = avg.detect_dense_cached(ca, range(6))
    b_ref, s_ref = ref.detect_dense_cached(ref.prepare_views(frames), range(6))
    np.testing.assert_allclose(s_avg, s_ref, atol=1e-5)
    b_fast, s_fast = plain.detect_dense_cached(cp, range(6))
    assert not np.allclose(s_avg, s_fast, atol=1e-4)                  # the fast weights detect otherwise
    assert avg.scored_weights == "ema(0.75)" and plain.scored_weights == "fast"
    avg.reset()
    assert all(torch.equal(a, b) for a, b in zip(avg.head_state(), _trainee(online_layers=online_layers).head_state()))
    _, s_reset = avg.detect_dense_cached(ca, range(6))               # the cache's rows from before are stale
    base = _trainee(online_layers=online_layers)
    np.testing.assert_array_equal(s_reset, base.detect_dense_cached(base.prepare_views(frames), range(6))[1])


@pytest.mark.parametrize("online_layers", ["cells", "all", "all_synced"])
def test_a_saved_detector_loads_and_detects_as_the_averaged_trainee(tmp_path, online_layers):
    t = _trainee(online_layers=online_layers, ema_decay=0.8, context_sync_rounds=3)
    frames, boxes = _frames(4)
    for i in range(4):
        t.train_round(frames[i], boxes[i])
    path = t.save(tmp_path / "mission.detector.pt", {"scene_seed": 7})
    loaded = Trainee(TraineeConfig(weights_path=str(path), ema_decay=0.8, online_layers=online_layers))
    for a, b in zip(t.head_state(), loaded.head_state()):
        assert torch.equal(a, b)
    if t._fast_head is not t.head:                  # "all": the file holds the average, not the fast copy
        assert not all(torch.equal(a, b) for a, b in zip(t._fast_head.parameters(), loaded.head.parameters()))
    if t._context is not None:                      # "all_synced": the scored context block of the last sync
        np.testing.assert_array_equal(loaded.head.ctx_pw.bias.detach().numpy(), t._context.scored[2][:, -1])
        assert not np.array_equal(t._context.scored[2], t._context.params[2])
    assert loaded.meta["scored_weights"] == "ema(0.8)" and loaded.meta["rounds"] == 4
    assert loaded.meta["scene_seed"] == 7
    b1, s1 = t.detect(frames[0])
    b2, s2 = loaded.detect(frames[0])
    np.testing.assert_array_equal(s1, s2)


@pytest.mark.parametrize("value", [-0.1, 1.0, float("nan"), "0.9"])
def test_a_bad_decay_is_refused(value):
    with pytest.raises(ValueError, match="ema_decay"):
        TraineeConfig(ema_decay=value)


def test_round_figures_by_hand():
    # two episodes: P_0 then AP after each round
    a = np.array([0.1, 0.2, 0.05, 0.3])       # deltas +0.1, -0.15, +0.25; final 0.3 = peak
    b = np.array([0.5, 0.6, 0.55])            # deltas +0.1, -0.05; final 0.55, peak 0.6
    f = study.round_figures([a, b])
    deltas = np.array([0.1, -0.15, 0.25, 0.1, -0.05])
    assert f["rounds"] == 5
    assert f["round_delta_mean"] == pytest.approx(deltas.mean())
    assert f["round_delta_p5"] == pytest.approx(np.percentile(deltas, 5))
    assert f["round_drop_share"] == pytest.approx(1 / 5)      # one round lost more than 0.1
    assert f["final_vs_peak_median"] == pytest.approx(np.median([0.0, -0.05]))
    none = study.round_figures([np.array([0.3])])             # an episode without a round
    assert none["rounds"] == 0 and none["final_vs_peak_median"] == 0.0
    with pytest.raises(ValueError):
        study.round_figures([])


@pytest.mark.parametrize("online_layers,decay", [("cells", 0.8), ("cells", 0.0), ("all", 0.8), ("all_synced", 0.8)])
def test_a_restored_snapshot_trains_and_detects_bit_for_bit_as_the_original(online_layers, decay):
    t = _trainee(online_layers=online_layers, ema_decay=decay, replay_size=2, context_sync_rounds=3)
    frames, boxes = _frames(8)
    cache = t.prepare_views(frames)
    for i in range(4):
        t.train_round_cached(cache, i, boxes[i])
    snap = t.snapshot()
    at_snap = t.detect_dense_cached(cache, range(8))
    after = []
    for i in range(4, 8):                      # the original goes on
        after.append(t.train_round_cached(cache, i, boxes[i]))
    final, dets = t.head_state(), t.detect_dense_cached(cache, range(8))
    t.restore(snap)                            # back: it detects as then (no row of the cache kept from after)
    for a, b in zip(at_snap, t.detect_dense_cached(cache, range(8))):
        np.testing.assert_array_equal(a, b)
    # and the same rounds again
    again = [t.train_round_cached(cache, i, boxes[i]) for i in range(4, 8)]
    assert again == after and t.rounds == 8
    assert all(torch.equal(a, b) for a, b in zip(final, t.head_state()))
    for a, b in zip(dets, t.detect_dense_cached(cache, range(8))):
        np.testing.assert_array_equal(a, b)
    other = _trainee(online_layers=online_layers, ema_decay=decay, replay_size=2, context_sync_rounds=3)   # a second trainee takes it too
    other.restore(snap)
    oc = other.prepare_views(frames)
    assert [other.train_round_cached(oc, i, boxes[i]) for i in range(4, 8)] == after
