"""The trainee's detector: a compact single-class, anchor-free detector in plain torch.

It plays the part of the paper's SSD (§Trainee): a network pre-trained elsewhere that is then
fine-tuned in flight, one minibatch gradient step per training round. It is split in two so that
the online part is cheap and its inputs can be cached (see :mod:`perception.trainee`):

* **backbone** (frozen in flight): two stride-2 convolutions, then two depthwise-separable
  residual blocks (dilation 1, 2): 84 px RGB → a ``feat_channels``-deep map at stride 4
  (21 × 21 cells), receptive field 31 px; at ``out_stride`` 8 (not shipped) a 2 × 2 average pool
  then gives 11 × 11 cells.
* **head** (trained in flight): a third depthwise-separable residual block (16 px between taps:
  dilation 4 at stride 4, 2 at stride 8; receptive field about 63 px: subjects span 15-84 px in
  the disk views), then per cell a linear layer to
  ``head_hidden`` channels, ReLU, and a linear layer to five outputs: the objectness logit, the offset of the object's
  centre from the cell centre (cells), and the log of its width and height (in cells). This is
  CenterNet's formulation ("Objects as Points", Zhou et al., 2019) on one class.

Decoding keeps the cells that are the maximum of their 3 × 3 neighbourhood (CenterNet's
max-pool NMS) and returns the ``top_k`` best as x1, y1, x2, y2 pixel boxes with their sigmoid
scores. Training targets: a Gaussian bump per object on the objectness map (penalty-reduced focal
loss, CenterNet's α = 2, β = 4) and an L1 loss on offset and log-size at each object's centre cell.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from perception import kernels


@dataclass(frozen=True)
class DetectorConfig:
    """Architecture of the detector. Changing any field makes shipped weights incompatible."""

    image_size: int = 84
    """Input side in pixels: the paper's 84 × 84 state resolution (perception.world.TRAINEE_SIZE)."""
    stem_channels: int = 16
    """Channels of the first (stride 2) convolution. Chosen small for the ≤ 100 ms eval180 budget."""
    mid_channels: int = 32
    """Channels of the second (stride 4) convolution."""
    feat_channels: int = 48
    """Channels of the backbone's output, the features the head sees (and the cache stores)."""
    head_hidden: int = 48
    """Hidden channels of the head (trained online)."""
    out_stride: int = 4
    """Pixels per head cell, 4 (the shipped base model) or 8. At 8 the backbone ends with a 2 × 2
    average pool (ceil mode: 21 × 21 → 11 × 11 cells), so the cached features and every head
    operation shrink 3.6×; a stride-8 base model was tried for issue #4 and missed P_0 (see
    docs/BENCHMARKS.md), so it is not shipped."""
    top_k: int = 10
    """Detections kept per view after peak extraction (COCOeval counts up to 100)."""
    nms_iou: float = 0.5
    """Duplicate suppression: IoU above which a weaker peak's box is dropped (the usual 0.5)."""
    nms_containment: float = 0.8
    """Duplicate suppression: share of a weaker box's area inside a kept box above which it is dropped."""

    def __post_init__(self) -> None:
        if self.image_size < 16 or self.image_size % 4:
            raise ValueError(f"DetectorConfig.image_size must be a multiple of 4 and ≥ 16, got {self.image_size}")
        if not (0.0 < self.nms_iou <= 1.0 and 0.0 < self.nms_containment <= 1.0):
            raise ValueError(f"DetectorConfig.nms_iou and nms_containment must be in (0, 1], got "
                             f"{self.nms_iou} and {self.nms_containment}")
        if self.out_stride not in (4, 8):
            raise ValueError(f"DetectorConfig.out_stride must be 4 or 8, got {self.out_stride}")
        for name in ("stem_channels", "mid_channels", "feat_channels", "head_hidden", "top_k"):
            if getattr(self, name) < 1:
                raise ValueError(f"DetectorConfig.{name} must be at least 1, got {getattr(self, name)}")

    @property
    def stride(self) -> int:
        """Pixels per head cell (two stride-2 convolutions, then the optional 2 × 2 pool)."""
        return self.out_stride

    @property
    def grid(self) -> int:
        """Head cells per side: 21 for 84 px at stride 4, 11 at stride 8 (the last cell is cut)."""
        return -(-self.image_size // self.stride)

    @property
    def context_dilation(self) -> int:
        """Dilation of the head's depthwise context block: 16 px between taps at either stride."""
        return 16 // self.stride

    def arch(self) -> dict:
        """The fields a weights file must match (decoding settings may differ)."""
        d = asdict(self)
        for key in ("top_k", "nms_iou", "nms_containment"):
            d.pop(key)
        if d["out_stride"] == 4:  # files written before the field existed are stride 4
            d.pop("out_stride")
        return d


class Backbone(nn.Module):
    """RGB uint8-range image → stride-4 features. Frozen during online training."""

    def __init__(self, cfg: DetectorConfig):
        super().__init__()
        c1, c2, c3 = cfg.stem_channels, cfg.mid_channels, cfg.feat_channels
        self.conv1 = nn.Conv2d(3, c1, 3, stride=2, padding=1)
        self.conv2 = nn.Conv2d(c1, c2, 3, stride=2, padding=1)
        self.dw3 = nn.Conv2d(c2, c2, 3, padding=1, groups=c2)
        self.pw3 = nn.Conv2d(c2, c3, 1)
        self.dw4 = nn.Conv2d(c3, c3, 3, padding=2, dilation=2, groups=c3)
        self.pw4 = nn.Conv2d(c3, c3, 1)
        self.pool = cfg.out_stride // 4

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x * (1.0 / 255.0) - 0.5
        x = F.relu(self.conv1(x))
        x = F.relu(self.conv2(x))
        x = F.relu(self.pw3(self.dw3(x)))
        x = F.relu(self.pw4(self.dw4(x)) + x)
        return F.avg_pool2d(x, self.pool, ceil_mode=True) if self.pool > 1 else x


class Head(nn.Module):
    """Backbone features ``[B, C, G, G]`` → ``[B, L, 5]`` (L = G·G cells): objectness logit, centre
    offset x, y (cells), log width, log height (cells). Trained online.

    A depthwise-separable residual block (dilation 4: it widens the receptive field to 63 px and
    sees the object's surroundings), then per cell a linear layer, ReLU and a linear layer (1×1
    convolutions, run as matrix products on channels-last cells)."""

    def __init__(self, cfg: DetectorConfig):
        super().__init__()
        c = cfg.feat_channels
        dil = cfg.context_dilation
        self.ctx_dw = nn.Conv2d(c, c, 3, padding=dil, dilation=dil, groups=c)
        self.ctx_pw = nn.Conv2d(c, c, 1)
        self.hidden = nn.Linear(c, cfg.head_hidden)
        self.out = nn.Linear(cfg.head_hidden, 5)
        with torch.no_grad():
            self.out.bias[0] = -2.19  # CenterNet's prior: sigmoid ≈ 0.1

    def forward(self, feats: torch.Tensor) -> torch.Tensor:
        return self.cells(self.context(feats))

    def context(self, feats: torch.Tensor) -> torch.Tensor:
        """The context block: features ``[B, C, G, G]`` → per-cell ``x = relu(ctx_pw(ctx_dw(f)) + f)``
        ``[B, L, C]``. It is what ``TraineeConfig.online_layers = "cells"`` freezes and caches."""
        # channels-last throughout: the depthwise convolution is ~8x faster on CPU that way, and
        # the per-cell view [B, L, C] of a channels-last map needs no copy
        feats = feats.contiguous(memory_format=torch.channels_last)
        ctx = to_cells(self.ctx_dw(feats).contiguous(memory_format=torch.channels_last))
        c = self.ctx_pw.weight.shape[0]
        return F.relu(F.linear(ctx, self.ctx_pw.weight.view(c, c), self.ctx_pw.bias) + to_cells(feats))

    def cells(self, x: torch.Tensor) -> torch.Tensor:
        """The per-cell layers: ``[B, L, C]`` → ``[B, L, 5]`` (hidden, ReLU, out)."""
        return self.out(F.relu(self.hidden(x)))


def to_cells(feature_map: torch.Tensor) -> torch.Tensor:
    """A feature map ``[B, C, G, G]`` → per-cell features ``[B, G·G, C]`` (a view when the map is
    channels-last, else a copy)."""
    b, c = feature_map.shape[:2]
    return feature_map.permute(0, 2, 3, 1).reshape(b, -1, c)


def frames_to_tensor(frames: np.ndarray) -> torch.Tensor:
    """uint8 ``[B, N, N, 3]`` → float32 ``[B, 3, N, N]`` (values still 0..255)."""
    return torch.from_numpy(np.ascontiguousarray(frames)).permute(0, 3, 1, 2).float()


def decode_numpy(o: np.ndarray, cfg: DetectorConfig) -> tuple[np.ndarray, np.ndarray]:
    """Head output float32 ``[B, L, 5]`` → boxes ``[B, K, 4]`` (pixels, clipped) and scores ``[B, K]``.

    Only cells that are the maximum of their 3 × 3 neighbourhood are candidates; the others get
    score 0 and sort last (a view always yields ``top_k`` rows; callers drop zero scores).
    It runs in numpy (small arrays: torch's per-call overhead and its padded max-pool would
    dominate); it matches the torch formulation to float rounding. In two halves, so that a
    caller can compute the regression outputs at the ``K`` peaks only: :func:`peak_cells`, then
    :func:`peak_boxes`.
    """
    idx, scores = peak_cells(o[:, :, 0], cfg)
    return peak_boxes(idx, scores, np.take_along_axis(o[:, :, 1:], idx[:, :, None], axis=1), cfg)


def peak_cells(logits: np.ndarray, cfg: DetectorConfig) -> tuple[np.ndarray, np.ndarray]:
    """Objectness logits ``[B, L]`` → the ``K`` best local peaks per view: flat cell indices
    ``[B, K]`` (int64) and their sigmoid scores ``[B, K]`` (0 where a view has fewer peaks).
    A peak is a cell no 3 × 3 neighbour exceeds (on logits: the sigmoid is monotone, and it is
    then needed only for the K kept); ties keep the lower cell index first. Compiled
    (:func:`perception.kernels.peak_topk`)."""
    k = min(cfg.top_k, cfg.grid * cfg.grid)
    idx, top = kernels.peak_topk(np.ascontiguousarray(logits, dtype=np.float32), cfg.grid, k)
    with np.errstate(over="ignore"):
        scores = np.where(np.isfinite(top), 1.0 / (1.0 + np.exp(-top)), 0.0).astype(np.float32)
    return idx, scores


def peak_boxes(idx: np.ndarray, scores: np.ndarray, reg: np.ndarray,
               cfg: DetectorConfig) -> tuple[np.ndarray, np.ndarray]:
    """The peaks of :func:`peak_cells` and the regression outputs at them ``[B, K, 4]`` (offset
    x, y; log w, log h) → boxes ``[B, K, 4]`` (pixels, clipped) and the scores after duplicate
    suppression."""
    g = cfg.grid
    cy = (idx // g).astype(np.float32) + np.float32(0.5) + reg[..., 1]
    cx = (idx % g).astype(np.float32) + np.float32(0.5) + reg[..., 0]
    half = np.float32(0.5) * np.exp(np.clip(reg[..., 2:4], -4.0, 4.0))
    s = np.float32(cfg.stride)
    boxes = np.stack([(cx - half[..., 0]) * s, (cy - half[..., 1]) * s,
                      (cx + half[..., 0]) * s, (cy + half[..., 1]) * s], axis=2)
    np.clip(boxes, 0.0, float(cfg.image_size), out=boxes)
    return boxes, suppress_duplicates(boxes, scores, cfg.nms_iou, cfg.nms_containment)


def suppress_duplicates(boxes: np.ndarray, scores: np.ndarray, max_iou: float, max_containment: float) -> np.ndarray:
    """Greedy NMS over each view's peaks (``boxes`` ``[B, K, 4]``, ``scores`` ``[B, K]``, sorted
    best first): a box whose IoU with a better kept box exceeds ``max_iou``, or that lies inside
    one by more than ``max_containment`` of its own area, gets score 0. A big subject often yields
    several heatmap peaks (a train's cars, a plane's wings); without this they are confident false
    positives. Returns the new scores. Compiled (:func:`perception.kernels.suppress_duplicates`)."""
    return kernels.suppress_duplicates(np.ascontiguousarray(boxes, dtype=np.float32),
                                       np.ascontiguousarray(scores, dtype=np.float32), max_iou, max_containment)


REG_RADIUS = 1
"""Box regression is trained on every cell within this many cells (Chebyshev) of an object's
centre cell, not on the centre alone as in CenterNet: nine samples per labelled view instead of
one, so that a single online round teaches size and offset much faster (and a peak one cell off
still decodes a good box)."""


def make_targets(boxes_per_image: list[np.ndarray], cfg: DetectorConfig,
                 ignore_per_image: list[np.ndarray] | None = None,
                 reg_radius: int = REG_RADIUS) -> tuple[torch.Tensor | None, ...]:
    """Training targets for a batch: Gaussian heatmaps ``[B, L]``; per regression cell (see
    ``REG_RADIUS``), the batch index, flat cell index and target ``[n, 4]`` (offset of the centre
    from that cell x, y; log w, log h; in cells); the number of objects; and a
    negative-loss weight ``[B, L]`` that is 0 on cells whose centre lies inside an ``ignore`` box
    (None without ignore boxes): objects that are neither positives nor background.
    (:func:`make_targets_numpy` as torch tensors.)
    """
    heat, batch_idx, cell_idx, reg, n_obj, weight = make_targets_numpy(boxes_per_image, cfg, ignore_per_image,
                                                                       reg_radius)
    return (torch.from_numpy(heat), torch.from_numpy(batch_idx), torch.from_numpy(cell_idx), torch.from_numpy(reg),
            n_obj, None if weight is None else torch.from_numpy(weight))


def make_targets_numpy(boxes_per_image: list[np.ndarray], cfg: DetectorConfig,
                       ignore_per_image: list[np.ndarray] | None = None,
                       reg_radius: int = REG_RADIUS) -> tuple:
    """:func:`make_targets` in numpy: heat float32 ``[B, L]``, batch and cell indices int64
    ``[n]``, regression targets float32 ``[n, 4]``, the number of objects, the weight or None."""
    g, s = cfg.grid, float(cfg.stride)
    heat = np.zeros((len(boxes_per_image), g, g), np.float32)
    ys, xs = np.mgrid[0:g, 0:g].astype(np.float32) + 0.5
    span = np.arange(-reg_radius, reg_radius + 1)
    batch_idx, cell_idx, reg = [], [], []
    n_obj = 0
    for i, boxes in enumerate(boxes_per_image):
        for x1, y1, x2, y2 in np.asarray(boxes, np.float64).reshape(-1, 4):
            w, h = (x2 - x1) / s, (y2 - y1) / s
            cx, cy = (x1 + x2) / (2 * s), (y1 + y2) / (2 * s)
            sigma = max(0.5, min(w, h) / 3.0)
            bump = np.exp(-((xs - cx) ** 2 + (ys - cy) ** 2) / (2 * sigma * sigma))
            ci, cj = min(int(cy), g - 1), min(int(cx), g - 1)
            bump[ci, cj] = 1.0
            np.maximum(heat[i], bump, out=heat[i])
            n_obj += 1
            lw, lh = math.log(max(w, 1e-3)), math.log(max(h, 1e-3))
            ri, rj = ci + span, cj + span                        # the neighbourhood, row-major
            ri, rj = ri[(ri >= 0) & (ri < g)], rj[(rj >= 0) & (rj < g)]
            rr, cc = np.repeat(ri, len(rj)), np.tile(rj, len(ri))
            batch_idx.append(np.full(len(rr), i, np.int64))
            cell_idx.append(rr * g + cc)
            reg.append(np.stack([cx - (cc + 0.5), cy - (rr + 0.5), np.full(len(rr), lw), np.full(len(rr), lh)], 1))
    weight = None
    if ignore_per_image is not None:
        weight = np.ones_like(heat)
        for i, boxes in enumerate(ignore_per_image):
            for x1, y1, x2, y2 in np.asarray(boxes, np.float64).reshape(-1, 4) / s:
                weight[i][(ys > y1) & (ys < y2) & (xs > x1) & (xs < x2)] = 0.0
        weight = weight.reshape(len(weight), -1)
    cat = (lambda parts, dtype, shape: np.concatenate(parts).astype(dtype) if parts else np.zeros(shape, dtype))
    return (heat.reshape(len(heat), -1), cat(batch_idx, np.int64, (0,)), cat(cell_idx, np.int64, (0,)),
            cat(reg, np.float32, (0, 4)), n_obj, weight)


def detection_loss(out: torch.Tensor, targets: tuple[torch.Tensor, ...], reg_weight: float = 1.0,
                   neg_weight: float = 1.0) -> torch.Tensor:
    """CenterNet's penalty-reduced focal loss on objectness, summed and divided by the number of
    objects, plus the L1 loss on offset/log-size summed over the four terms and averaged over the
    regression cells. ``out`` is the head's ``[B, L, 5]``; ``neg_weight`` multiplies the negative
    cells' focal terms (1 in pre-training; the trainee's online loss, ``TraineeConfig.neg_weight``)."""
    heat_t, batch_idx, cell_idx, reg_t, n_obj, ignore_w = targets
    logit = out[:, :, 0]
    p = torch.sigmoid(logit)
    pos = (heat_t >= 1.0).float()
    weight_pos = pos * (1 - p) ** 2
    weight_neg = (1 - pos) * (1 - heat_t) ** 4 * p ** 2
    if ignore_w is not None:
        weight_neg = weight_neg * ignore_w
    if neg_weight != 1.0:
        weight_neg = weight_neg * neg_weight
    loss = -(weight_pos * F.logsigmoid(logit) + weight_neg * F.logsigmoid(-logit)).sum()
    loss = loss / max(n_obj, 1)
    if len(cell_idx):
        reg = out[batch_idx, cell_idx, 1:]
        loss = loss + reg_weight * F.l1_loss(reg, reg_t, reduction="sum") / len(cell_idx)
    return loss
