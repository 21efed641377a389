"""The fast paths of the detector and trainee give what the plain formulations give: numpy
decoding against CenterNet's torch max-pool decoding, per-view cached targets against
``make_targets`` on the whole batch; and the stride-8 head's geometry."""
from __future__ import annotations

import numpy as np
import pytest
import torch
from torch.nn import functional as F

from perception.detector import Backbone, DetectorConfig, Head, decode_numpy, make_targets
from perception.trainee import stack_targets


def _torch_decode(out: torch.Tensor, cfg: DetectorConfig):
    """The reference: peaks by ``max_pool2d``, ``topk``, boxes in torch, greedy NMS box by box."""
    b, g = out.shape[0], cfg.grid
    heat = torch.sigmoid(out[:, :, 0]).reshape(b, 1, g, g)
    peaks = (heat * (F.max_pool2d(heat, 3, stride=1, padding=1) == heat)).reshape(b, -1)
    scores, idx = peaks.topk(cfg.top_k, dim=1)
    reg = out[:, :, 1:].gather(1, idx[:, :, None].expand(b, cfg.top_k, 4))
    cy = torch.div(idx, g, rounding_mode="floor").float() + 0.5 + reg[..., 1]
    cx = (idx % g).float() + 0.5 + reg[..., 0]
    hw, hh = 0.5 * torch.exp(reg[..., 2].clamp(-4, 4)), 0.5 * torch.exp(reg[..., 3].clamp(-4, 4))
    s = float(cfg.stride)
    boxes = torch.stack([(cx - hw) * s, (cy - hh) * s, (cx + hw) * s, (cy + hh) * s], 2).clamp(0, cfg.image_size)
    out_scores = scores.clone()
    for v in range(b):
        kept = []
        for i in range(cfg.top_k):
            if scores[v, i] <= 0:
                out_scores[v, i] = 0
                continue
            bi = boxes[v, i]
            dup = False
            for j in kept:
                bj = boxes[v, j]
                iw = (torch.minimum(bi[2], bj[2]) - torch.maximum(bi[0], bj[0])).clamp(min=0)
                ih = (torch.minimum(bi[3], bj[3]) - torch.maximum(bi[1], bj[1])).clamp(min=0)
                inter = iw * ih
                ai, aj = (bi[2] - bi[0]) * (bi[3] - bi[1]), (bj[2] - bj[0]) * (bj[3] - bj[1])
                if inter / (ai + aj - inter).clamp(min=1e-9) > cfg.nms_iou or inter / ai.clamp(min=1e-9) > cfg.nms_containment:
                    dup = True
                    break
            if dup:
                out_scores[v, i] = 0
            else:
                kept.append(i)
    return boxes, out_scores


@pytest.mark.parametrize("out_stride", [4, 8])
def test_numpy_decode_matches_the_torch_reference(out_stride):
    cfg = DetectorConfig(out_stride=out_stride)
    torch.manual_seed(3)
    # smooth logit maps with several peaks each, and sizes that make overlapping boxes
    out = torch.randn(12, cfg.grid ** 2, 5)
    out[:, :, 0] = F.avg_pool2d(torch.randn(12, 1, cfg.grid, cfg.grid) * 6, 3, 1, 1).reshape(12, -1)
    out[:, :, 3:] += 1.5
    boxes, scores = (torch.from_numpy(a) for a in decode_numpy(out.numpy(), cfg))
    ref_boxes, ref_scores = _torch_decode(out, cfg)
    assert boxes.shape == (12, cfg.top_k, 4) and scores.shape == (12, cfg.top_k)
    kept = ref_scores > 0  # rows past a view's last peak have score 0 in any order: not compared
    np.testing.assert_allclose(boxes.numpy()[kept], ref_boxes.numpy()[kept], atol=1e-4)
    np.testing.assert_allclose(scores.numpy(), ref_scores.numpy(), atol=1e-6)
    kept = kept.sum(1)
    assert (kept >= 1).all() and (kept < cfg.top_k).any()


def test_cached_per_view_targets_stack_to_make_targets_on_the_batch():
    cfg = DetectorConfig()
    boxes = [np.array([[10.0, 12.0, 40.0, 30.0]]), np.array([[0.0, 0.0, 84.0, 84.0]]),
             np.array([[70.5, 3.0, 83.0, 20.0]]), np.array([[30.0, 60.0, 45.0, 84.0]])]
    joint = make_targets(boxes, cfg)
    stacked = stack_targets([make_targets([b], cfg) for b in boxes])
    for a, b in zip(joint[:4], stacked[:4]):
        assert torch.equal(a, b)
    assert joint[4] == stacked[4] == 4 and stacked[5] is None


def test_stride_8_head_has_11_by_11_cells_covering_the_image():
    cfg = DetectorConfig(out_stride=8)
    assert cfg.grid == 11 and cfg.context_dilation == 2 and "out_stride" in cfg.arch()
    assert "out_stride" not in DetectorConfig().arch()  # stride-4 files predate the field
    feats = Backbone(cfg)(torch.zeros(2, 3, 84, 84))
    assert feats.shape == (2, cfg.feat_channels, 11, 11)
    assert Head(cfg)(feats).shape == (2, 121, 5)
    heat, _, cells, reg, n_obj, _ = make_targets([np.array([[76.0, 76.0, 84.0, 84.0]])], cfg)
    assert heat.shape == (1, 121) and heat[0].argmax() == 120 and n_obj == 1


def test_bad_out_stride_is_refused():
    with pytest.raises(ValueError, match="out_stride"):
        DetectorConfig(out_stride=16)
