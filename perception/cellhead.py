"""The head's per-cell layers as online learner: forward, loss gradient and Adam written out in numpy.

With ``TraineeConfig.online_layers = "cells"`` only the head's two per-cell layers train in
flight (``hidden`` C → H, ReLU, ``out`` H → 5), on inputs that are fixed per scene (the frozen
context block's output). Run through torch, such a round is mostly framework overhead: autograd
over a dozen small ops, the optimiser's bookkeeping, and torch's matrix product, which on these
skinny shapes (13,230 × 48 by 48 × 48) is about half as fast as numpy's OpenBLAS here
(docs/BENCHMARKS.md). So this module does the same arithmetic directly:

* **forward** ``out = relu(x W₁ᵀ + b₁) W₂ᵀ + b₂`` on cells ``x`` ``[N, C]``;
* **loss** exactly :func:`perception.detector.detection_loss`: CenterNet's penalty-reduced focal
  loss on the objectness logit ``l`` (α = 2, β = 4), summed and divided by the number of objects,
  plus ``reg_weight`` times the L1 loss of offset and log-size averaged over the regression cells;
* **gradient** in closed form. With ``p = σ(l)``, a positive cell's term ``−(1 − p)² log p`` has
  derivative ``−(1 − p)² [(1 − p) − 2 p log p]``; a negative cell's term ``−w p² log(1 − p)``
  (``w = (1 − heat)⁴`` times the ignore weight) has derivative ``w [p³ − 2 p² (1 − p) log(1 − p)]``;
  the L1 term's is ``sign(o − t)`` (0 at 0, as torch's);
  then the usual backpropagation through the two layers (ReLU passes where its input is > 0);
* **Adam** as ``torch.optim.Adam`` with its defaults (β 0.9, 0.999, ε 1e-8, no weight decay):
  ``p ← p − lr/(1 − β₁ᵗ) · m / (√v / √(1 − β₂ᵗ) + ε)``.

``tests/perception/test_cellhead.py`` checks the loss, the gradient and twenty Adam steps against
torch's autograd and optimiser (to float rounding: the two sum in different orders).

The parameters are numpy *views* of the torch module's parameters, updated in place, so the
``Head`` module always holds the current weights.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

BETA1, BETA2, EPS = 0.9, 0.999, 1e-8
"""torch.optim.Adam's defaults (also the paper-era DQN/SSD default)."""


@dataclass(frozen=True)
class CellTargets:
    """One batch's training targets, in the flat cell layout of the online input ``[B·L, C]``."""

    heat: np.ndarray
    """float32 ``[B·L]``: the Gaussian objectness target (1 at each object's centre cell)."""
    reg_rows: np.ndarray
    """int64 ``[n]``: the flat row (``b·L + cell``) of each regression sample."""
    reg: np.ndarray
    """float32 ``[n, 4]``: offset x, y and log width, height targets (cells)."""
    n_obj: int
    """Objects in the batch (the focal loss is divided by it)."""
    neg_weight: np.ndarray | None = None
    """float32 ``[B·L]`` or None: 0 on cells inside an ignore box, else 1."""

    @staticmethod
    def from_detector(targets: tuple, n_cells: int) -> "CellTargets":
        """From :func:`perception.detector.make_targets`'s tuple (torch tensors) for one batch."""
        heat, batch_idx, cell_idx, reg, n_obj, weight = targets
        return CellTargets(heat.numpy().reshape(-1).astype(np.float32, copy=False),
                           (batch_idx.numpy() * n_cells + cell_idx.numpy()).astype(np.int64),
                           reg.numpy().astype(np.float32, copy=False), int(n_obj),
                           None if weight is None else weight.numpy().reshape(-1).astype(np.float32, copy=False))

    @staticmethod
    def stack(items: list["CellTargets"], n_cells: int) -> "CellTargets":
        """Targets of several batches one after the other (the replay's minibatch)."""
        if len(items) == 1:
            return items[0]
        rows, offset = [], 0
        for t in items:
            rows.append(t.reg_rows + offset)
            offset += len(t.heat)
        weights = [t.neg_weight for t in items]
        neg = None if all(w is None for w in weights) else np.concatenate(
            [np.ones_like(t.heat) if w is None else w for t, w in zip(items, weights)])
        return CellTargets(np.concatenate([t.heat for t in items]), np.concatenate(rows),
                           np.concatenate([t.reg for t in items]), sum(t.n_obj for t in items), neg)


def _log_sigmoid(x: np.ndarray) -> np.ndarray:
    """log σ(x) without overflow: −softplus(−x)."""
    return -np.logaddexp(np.float32(0.0), -x)


class CellHead:
    """``hidden`` and ``out`` of a :class:`perception.detector.Head`, trained by hand-written Adam.

    ``lr`` is Adam's step size; ``reg_weight`` the weight of the regression loss (as in
    ``detection_loss``). :meth:`reset` zeroes the optimiser state; the weights themselves are the
    module's (reset them there).
    """

    def __init__(self, hidden: nn.Linear, out: nn.Linear, lr: float, reg_weight: float = 1.0):
        self.params = [p.detach().numpy() for p in (hidden.weight, hidden.bias, out.weight, out.bias)]
        if any(p.dtype != np.float32 for p in self.params):
            raise ValueError("CellHead needs float32 layers")
        self._b1_t = hidden.bias.detach()               # the same memory as params[1]
        self.lr, self.reg_weight = float(lr), float(reg_weight)
        self.reset()

    def reset(self) -> None:
        """Forget the optimiser state (moments and step count)."""
        self._m = [np.zeros_like(p) for p in self.params]
        self._v = [np.zeros_like(p) for p in self.params]
        self.steps = 0

    # -------------------------------------------------------------------------------- forward
    def forward(self, x: np.ndarray) -> np.ndarray:
        """Cells ``x`` float32 ``[N, C]`` → ``[N, 5]`` (objectness logit, offset x, y, log w, log h)."""
        w1, b1, w2, b2 = self.params
        h = x @ w1.T
        torch.from_numpy(h).add_(self._b1_t).relu_()   # in place, on the same memory: numpy's
        out = h @ w2.T                                 # maximum is ~8x slower than torch's relu here
        out += b2
        return out

    # ------------------------------------------------------------------------------- training
    def loss_and_grads(self, x: np.ndarray, t: CellTargets) -> tuple[float, list[np.ndarray]]:
        """The detection loss on cells ``x`` ``[N, C]`` and its gradient for each parameter."""
        w1, b1, w2, b2 = self.params
        h = x @ w1.T
        torch.from_numpy(h).add_(self._b1_t).relu_()   # h > 0 exactly where the pre-activation is
        out = h @ w2.T
        out += b2
        logit = out[:, 0]
        p = 1.0 / (1.0 + np.exp(-logit))
        q = 1.0 - p
        log_p, log_q = _log_sigmoid(logit), _log_sigmoid(-logit)
        pos = t.heat >= 1.0
        w_neg = (1.0 - t.heat) ** 4
        if t.neg_weight is not None:
            w_neg = w_neg * t.neg_weight
        w_neg = np.where(pos, np.float32(0.0), w_neg)
        n_obj = max(t.n_obj, 1)
        loss = -(np.where(pos, q * q * log_p, 0.0).sum() + (w_neg * p * p * log_q).sum()) / n_obj
        d_logit = np.where(pos, -q * q * (q - 2.0 * p * log_p), w_neg * (p * p * p - 2.0 * p * p * q * log_q)) / n_obj
        d_out = np.zeros_like(out)
        d_out[:, 0] = d_logit
        if len(t.reg_rows):
            diff = out[t.reg_rows, 1:] - t.reg
            loss = loss + self.reg_weight * np.abs(diff).sum() / len(t.reg_rows)
            np.add.at(d_out[:, 1:], t.reg_rows, np.sign(diff) * np.float32(self.reg_weight / len(t.reg_rows)))
        d_h = d_out @ w2
        d_h *= h > 0.0
        grads = [d_h.T @ x, d_h.sum(axis=0), d_out.T @ h, d_out.sum(axis=0)]
        return float(loss), [g.astype(np.float32, copy=False) for g in grads]

    def train_step(self, x: np.ndarray, t: CellTargets) -> float:
        """One Adam step on the loss over cells ``x``; returns the loss before the step."""
        loss, grads = self.loss_and_grads(x, t)
        self.steps += 1
        c1 = 1.0 - BETA1 ** self.steps
        c2_sqrt = np.sqrt(1.0 - BETA2 ** self.steps)
        step_size = np.float32(self.lr / c1)
        for p, g, m, v in zip(self.params, grads, self._m, self._v):
            m *= np.float32(BETA1)
            m += np.float32(1.0 - BETA1) * g
            v *= np.float32(BETA2)
            v += np.float32(1.0 - BETA2) * g * g
            denom = np.sqrt(v) / np.float32(c2_sqrt)
            denom += np.float32(EPS)
            p -= step_size * m / denom      # in place: the torch module sees the new weights
        return loss
