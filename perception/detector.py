"""The trainee's detector: a compact single-class, anchor-free detector in plain torch.

It plays the part of the paper's SSD (§Trainee): a network pre-trained elsewhere that is then
fine-tuned in flight, one minibatch gradient step per training round. It is split in two so that
the online part is cheap and its inputs can be cached (see :mod:`perception.trainee`):

* **backbone** (frozen in flight): four convolutions, 84 px RGB → a ``feat_channels``-deep feature
  map at stride 4 (21 × 21 cells); receptive field 47 px, wider than the biggest subject.
* **head** (trained in flight): per cell, a linear layer (a 1×1 convolution) to ``head_hidden``
  channels, ReLU, then a linear layer to five outputs: the objectness logit, the offset of the object's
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
    top_k: int = 10
    """Detections kept per view after peak extraction (COCOeval counts up to 100)."""

    def __post_init__(self) -> None:
        if self.image_size < 16 or self.image_size % 4:
            raise ValueError(f"DetectorConfig.image_size must be a multiple of 4 and ≥ 16, got {self.image_size}")
        for name in ("stem_channels", "mid_channels", "feat_channels", "head_hidden", "top_k"):
            if getattr(self, name) < 1:
                raise ValueError(f"DetectorConfig.{name} must be at least 1, got {getattr(self, name)}")

    @property
    def stride(self) -> int:
        """Pixels per feature cell (two stride-2 convolutions)."""
        return 4

    @property
    def grid(self) -> int:
        """Feature cells per side: 21 for 84 px."""
        return self.image_size // self.stride

    def arch(self) -> dict:
        """The fields a weights file must match."""
        return asdict(self)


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

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x * (1.0 / 255.0) - 0.5
        x = F.relu(self.conv1(x))
        x = F.relu(self.conv2(x))
        x = F.relu(self.pw3(self.dw3(x)))
        return F.relu(self.pw4(self.dw4(x)) + x)


class Head(nn.Module):
    """Per-cell features ``[B, L, C]`` (L = G·G cells, channels last) → ``[B, L, 5]``: objectness
    logit, centre offset x, y (cells), log width, log height (cells). A 1×1 convolution is a linear
    layer per cell; written as one, it runs as a plain matrix product (faster on CPU)."""

    def __init__(self, cfg: DetectorConfig):
        super().__init__()
        self.hidden = nn.Linear(cfg.feat_channels, cfg.head_hidden)
        self.out = nn.Linear(cfg.head_hidden, 5)
        with torch.no_grad():
            self.out.bias[0] = -2.19  # CenterNet's prior: sigmoid ≈ 0.1

    def forward(self, feats: torch.Tensor) -> torch.Tensor:
        return self.out(F.relu(self.hidden(feats)))


def to_cells(feature_map: torch.Tensor) -> torch.Tensor:
    """Backbone output ``[B, C, G, G]`` → per-cell features ``[B, G·G, C]`` (contiguous)."""
    b, c = feature_map.shape[:2]
    return feature_map.permute(0, 2, 3, 1).reshape(b, -1, c).contiguous()


def frames_to_tensor(frames: np.ndarray) -> torch.Tensor:
    """uint8 ``[B, N, N, 3]`` → float32 ``[B, 3, N, N]`` (values still 0..255)."""
    return torch.from_numpy(np.ascontiguousarray(frames)).permute(0, 3, 1, 2).float()


def decode(out: torch.Tensor, cfg: DetectorConfig) -> tuple[torch.Tensor, torch.Tensor]:
    """Head output ``[B, L, 5]`` → boxes ``[B, K, 4]`` (pixels, clipped) and scores ``[B, K]``.

    Only cells that are the maximum of their 3 × 3 neighbourhood are candidates; the others get
    score 0 and sort last (a view always yields ``top_k`` rows; callers drop zero scores).
    """
    b, g = out.shape[0], cfg.grid
    heat = torch.sigmoid(out[:, :, 0]).reshape(b, 1, g, g)
    peaks = (heat * (F.max_pool2d(heat, 3, stride=1, padding=1) == heat)).reshape(b, -1)
    k = min(cfg.top_k, g * g)
    scores, idx = peaks.topk(k, dim=1)
    reg = out[:, :, 1:].gather(1, idx[:, :, None].expand(b, k, 4))
    cy = torch.div(idx, g, rounding_mode="floor").float() + 0.5 + reg[..., 1]
    cx = (idx % g).float() + 0.5 + reg[..., 0]
    half_w = 0.5 * torch.exp(reg[..., 2].clamp(-4.0, 4.0))
    half_h = 0.5 * torch.exp(reg[..., 3].clamp(-4.0, 4.0))
    s = float(cfg.stride)
    boxes = torch.stack([(cx - half_w) * s, (cy - half_h) * s, (cx + half_w) * s, (cy + half_h) * s], dim=2)
    return boxes.clamp(0.0, float(cfg.image_size)), scores


def make_targets(boxes_per_image: list[np.ndarray], cfg: DetectorConfig) -> tuple[torch.Tensor, ...]:
    """Training targets for a batch: Gaussian heatmaps ``[B, L]`` and, per object, the batch
    index, flat cell index and regression target ``[n, 4]`` (offset x, y; log w, log h in cells).
    """
    g, s = cfg.grid, float(cfg.stride)
    heat = np.zeros((len(boxes_per_image), g, g), np.float32)
    ys, xs = np.mgrid[0:g, 0:g].astype(np.float32) + 0.5
    batch_idx, cell_idx, reg = [], [], []
    for i, boxes in enumerate(boxes_per_image):
        for x1, y1, x2, y2 in np.asarray(boxes, np.float64).reshape(-1, 4):
            w, h = (x2 - x1) / s, (y2 - y1) / s
            cx, cy = (x1 + x2) / (2 * s), (y1 + y2) / (2 * s)
            sigma = max(0.5, min(w, h) / 3.0)
            bump = np.exp(-((xs - cx) ** 2 + (ys - cy) ** 2) / (2 * sigma * sigma))
            ci, cj = min(int(cy), g - 1), min(int(cx), g - 1)
            bump[ci, cj] = 1.0
            np.maximum(heat[i], bump, out=heat[i])
            batch_idx.append(i)
            cell_idx.append(ci * g + cj)
            reg.append([cx - (cj + 0.5), cy - (ci + 0.5), math.log(max(w, 1e-3)), math.log(max(h, 1e-3))])
    return (torch.from_numpy(heat.reshape(len(heat), -1)), torch.tensor(batch_idx, dtype=torch.long),
            torch.tensor(cell_idx, dtype=torch.long), torch.tensor(reg, dtype=torch.float32).reshape(-1, 4))


def detection_loss(out: torch.Tensor, targets: tuple[torch.Tensor, ...], reg_weight: float = 1.0) -> torch.Tensor:
    """CenterNet's penalty-reduced focal loss on objectness plus L1 on offset/log-size at centres,
    normalised by the number of objects (at least 1). ``out`` is the head's ``[B, L, 5]``."""
    heat_t, batch_idx, cell_idx, reg_t = targets
    logit = out[:, :, 0]
    p = torch.sigmoid(logit)
    pos = (heat_t >= 1.0).float()
    weight_pos = pos * (1 - p) ** 2
    weight_neg = (1 - pos) * (1 - heat_t) ** 4 * p ** 2
    loss = -(weight_pos * F.logsigmoid(logit) + weight_neg * F.logsigmoid(-logit)).sum()
    n = max(len(cell_idx), 1)
    loss = loss / n
    if len(cell_idx):
        reg = out[batch_idx, cell_idx, 1:]
        loss = loss + reg_weight * F.l1_loss(reg, reg_t, reduction="sum") / n
    return loss
