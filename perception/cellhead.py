"""The head's per-cell layers as online learner: forward, loss gradient and Adam written out in numpy.

With ``TraineeConfig.online_layers = "cells"`` only the head's two per-cell layers train in
flight (``hidden`` C → H, ReLU, ``out`` H → 5), on inputs that are fixed per scene (the frozen
context block's output). Run through torch, such a round is mostly framework overhead (autograd
over a dozen small ops, the optimiser's bookkeeping), so this module does the same arithmetic
directly: numpy's matrix products (OpenBLAS, which uses both cores on the big ones) and, for the
elementwise loss gradient and Adam, compiled loops (:mod:`perception.kernels`):

* **forward** ``out = relu(x W₁ᵀ + b₁) W₂ᵀ + b₂`` on cells ``x`` ``[N, C]`` (b₁ folded into W₁ as
  a last column, the cells given with a column of ones);
* **loss** exactly :func:`perception.detector.detection_loss`: CenterNet's penalty-reduced focal
  loss on the objectness logit ``l`` (α = 2, β = 4), summed and divided by the number of objects,
  plus ``reg_weight`` times the L1 loss of offset and log-size averaged over the regression cells;
* **gradient** in closed form. With ``p = σ(l)``, a positive cell's term ``−(1 − p)² log p`` has
  derivative ``−(1 − p)² [(1 − p) − 2 p log p]``; a negative cell's term ``−w p² log(1 − p)``
  (``w = (1 − heat)⁴`` times the ignore weight) has derivative ``w [p³ − 2 p² (1 − p) log(1 − p)]``;
  the L1 term's is ``sign(o − t)`` (0 at 0, as torch's);
  then the usual backpropagation through the two layers (ReLU passes where its input is > 0);
* **Adam** as ``torch.optim.Adam`` with its defaults (β 0.9, 0.999, ε 1e-8, no weight decay):
  ``p ← p − lrₜ/(1 − β₁ᵗ) · m / (√v / √(1 − β₂ᵗ) + ε)`` (torch's fused Adam fed these gradients
  was slower: its per-step overhead exceeds these 2,600 parameters' arithmetic), with the step
  size ``lrₜ`` warmed up linearly over the first ``warmup_steps`` steps (:func:`warmup_lr`;
  torch's ``LambdaLR`` with the same factor is the reference);
* **negative weight** ``neg_weight`` multiplies every negative cell's focal term (the trainee's
  online loss down-weights the negatives; ``detection_loss(..., neg_weight=)`` is the same in torch).

``tests/perception/test_cellhead.py`` checks the loss, the gradient and twenty Adam steps against
torch's autograd and optimiser (to float rounding: the two sum in different orders).

* **averaging** (``ema_decay`` > 0): Adam steps the *fast* weights (:attr:`CellHead.params`);
  detection reads the *scored* weights (:attr:`CellHead.scored`), their exponential moving average
  ``s ← s + (1 − decay)(p − s)`` after every step (:mod:`perception.trainee`, "steady rounds").
  With ``ema_decay`` 0 the two are the same arrays.

The module's parameters always hold the scored weights, so the ``Head`` can be saved or run
through torch at any time and detects as the learner does.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from perception import kernels
from perception.detector import REG_RADIUS

BETA1, BETA2, EPS = 0.9, 0.999, 1e-8
"""torch.optim.Adam's defaults (Kingma & Ba, 2015), which the trainee uses."""


OBJECTNESS_BLOCK = 2048
"""Rows per block of :meth:`CellHead.objectness_blocked` (about 400 KB of hidden activations)."""


def warmup_lr(lr: float, warmup_steps: int, step: int) -> float:
    """The step size of optimiser step ``step`` (1, 2, ...): ``lr · min(1, step / warmup_steps)``,
    a linear warm-up (``warmup_steps`` 0: ``lr`` from the first step)."""
    return lr if warmup_steps <= 0 or step >= warmup_steps else lr * step / warmup_steps


def adam_step(params: list[np.ndarray], grads: list[np.ndarray], m: list[np.ndarray], v: list[np.ndarray],
              lr: float, step: int) -> None:
    """Adam's step number ``step`` (1, 2, ...) of step size ``lr`` in place on ``params`` with their
    moments ``m``, ``v`` (torch.optim.Adam's defaults and formula, :func:`perception.kernels.adam_update`)."""
    step_size = lr / (1.0 - BETA1 ** step)
    c2_sqrt = float(np.sqrt(1.0 - BETA2 ** step))
    for p, g, mp, vp in zip(params, grads, m, v):
        kernels.adam_update(p.reshape(-1), np.ascontiguousarray(g, dtype=np.float32).reshape(-1), mp.reshape(-1),
                            vp.reshape(-1), step_size, c2_sqrt, BETA1, 1.0 - BETA1, BETA2, 1.0 - BETA2, EPS)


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
        """From the tuple of :func:`perception.detector.make_targets` (torch tensors) or
        :func:`~perception.detector.make_targets_numpy` for one batch."""
        heat, batch_idx, cell_idx, reg, n_obj, weight = (
            t.numpy() if isinstance(t, torch.Tensor) else t for t in targets)
        return CellTargets(heat.reshape(-1).astype(np.float32, copy=False),
                           (batch_idx * n_cells + cell_idx).astype(np.int64),
                           reg.astype(np.float32, copy=False), int(n_obj),
                           None if weight is None else weight.reshape(-1).astype(np.float32, copy=False))

    @staticmethod
    def for_box(box: np.ndarray, cfg) -> "CellTargets":
        """One view's targets for one box (pixels) under detector settings ``cfg``: what
        :meth:`from_detector` makes of ``make_targets_numpy([box[None]], cfg)``, bit for bit, in one
        compiled call (:func:`perception.kernels.box_targets`)."""
        x1, y1, x2, y2 = (float(v) for v in np.asarray(box, np.float64).reshape(4))
        heat, cells, reg = kernels.box_targets(x1, y1, x2, y2, cfg.grid, float(cfg.stride), REG_RADIUS)
        return CellTargets(heat, cells, reg, 1, None)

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


def with_ones(x: np.ndarray) -> np.ndarray:
    """Cells ``[..., C]`` → ``[..., C + 1]`` with a last column of ones: the layout the learner
    takes, so that the hidden layer's bias rides in its matrix product (one pass fewer over the
    13,230 × 48 activations of an AP pass)."""
    out = np.empty((*x.shape[:-1], x.shape[-1] + 1), np.float32)
    out[..., :-1] = x
    out[..., -1] = 1.0
    return out


class CellHead:
    """``hidden`` and ``out`` of a :class:`perception.detector.Head`, trained by hand-written Adam.

    Inputs are cells with a column of ones appended (:func:`with_ones`): the hidden layer is one
    matrix ``[H, C + 1]``, its bias the last column. ``lr`` is Adam's step size, reached after
    ``warmup_steps`` linear warm-up steps (:func:`warmup_lr`); ``reg_weight`` the weight of the
    regression loss and ``neg_weight`` that of the negative cells' focal terms (as in
    ``detection_loss``), ``ema_decay`` that of the scored average (0: score the fast weights). The
    module's parameters always hold the scored weights (``out`` is updated in place, ``hidden``
    copied back after each step). :meth:`reset` reloads the weights from the module (reset them
    there first) and zeroes the optimiser state.
    """

    def __init__(self, hidden: nn.Linear, out: nn.Linear, lr: float, reg_weight: float = 1.0,
                 neg_weight: float = 1.0, warmup_steps: int = 0, ema_decay: float = 0.0):
        self._hidden_w, self._hidden_b, w2, b2 = (p.detach().numpy() for p in
                                                  (hidden.weight, hidden.bias, out.weight, out.bias))
        if any(p.dtype != np.float32 for p in (self._hidden_w, self._hidden_b, w2, b2)):
            raise ValueError("CellHead needs float32 layers")
        if not 0.0 <= ema_decay < 1.0:
            raise ValueError(f"CellHead.ema_decay must be in [0, 1), got {ema_decay}")
        w1 = np.empty((self._hidden_w.shape[0], self._hidden_w.shape[1] + 1), np.float32)
        self.scored = [w1, w2, b2]
        """The weights that detect (and so are scored and deployed): the hidden matrix with its
        bias column, ``out``'s weight and bias (the last two are numpy views of the module's
        tensors, the first is copied into the module after each step). With ``ema_decay`` 0 they
        are :attr:`params` themselves; else the exponential moving average of :attr:`params`."""
        self.ema_decay = float(ema_decay)
        self.params = self.scored if self.ema_decay == 0.0 else [np.empty_like(p) for p in self.scored]
        """What Adam updates (the fast weights)."""
        self.lr, self.reg_weight, self.warmup_steps = float(lr), float(reg_weight), int(warmup_steps)
        self.neg_weight = np.float32(neg_weight)
        self._neg_cache = np.ones(0, np.float32)
        self.reset()

    @property
    def w1(self) -> np.ndarray:
        """The scored hidden matrix ``[H, C + 1]`` (bias in the last column)."""
        return self.scored[0]

    def _negs(self, n: int) -> np.ndarray:
        """``n`` cells' negative weights when the targets carry none: ``neg_weight`` each."""
        if len(self._neg_cache) != n:
            self._neg_cache = np.full(n, self.neg_weight, np.float32)
        return self._neg_cache

    def reset(self) -> None:
        """Take the module's current weights (as the fast and the scored weights alike) and forget
        the optimiser state (moments, step count)."""
        w1 = self.scored[0]
        w1[:, :-1] = self._hidden_w
        w1[:, -1] = self._hidden_b
        if self.params is not self.scored:
            for p, s in zip(self.params, self.scored):
                p[...] = s
        self._m = [np.zeros_like(p) for p in self.params]
        self._v = [np.zeros_like(p) for p in self.params]
        self.steps = 0

    # -------------------------------------------------------------------------------- forward
    def hidden(self, x: np.ndarray, w1: np.ndarray | None = None) -> np.ndarray:
        """Cells ``x`` float32 ``[N, C + 1]`` (with ones) → the hidden activations ``[N, H]``
        under the scored weights (or the hidden matrix ``w1`` given)."""
        h = x @ (self.scored[0] if w1 is None else w1).T
        torch.from_numpy(h).relu_()     # in place, on the same memory: numpy's maximum is ~8x slower here
        return h

    def objectness_blocked(self, x: np.ndarray) -> np.ndarray:
        """Cells ``x`` ``[N, C + 1]`` → the objectness logits ``[N]`` under the scored weights
        (:meth:`hidden` then :meth:`objectness`), ``OBJECTNESS_BLOCK`` rows at a time: each block's
        hidden pre-activations are made and reduced to logits while they are in the cache
        (:func:`perception.kernels.relu_objectness`), never written out for all ``N`` rows (an AP
        pass's 13,671 × 48 would be 2.6 MB, beyond these cores' caches)."""
        w1, w0, b0 = self.scored[0].T, self.scored[1][0], float(self.scored[2][0])
        n = len(x)
        logits = np.empty(n, np.float32)
        buf = np.empty((min(n, OBJECTNESS_BLOCK), w1.shape[1]), np.float32)
        for start in range(0, n, OBJECTNESS_BLOCK):
            xb = x[start:start + OBJECTNESS_BLOCK]
            hb = buf[:len(xb)]
            np.matmul(xb, w1, out=hb)
            logits[start:start + len(xb)] = kernels.relu_objectness(hb, w0, b0)
        return logits

    def objectness(self, h: np.ndarray) -> np.ndarray:
        """Hidden activations ``[N, H]`` → objectness logits ``[N]`` (the first output alone)."""
        return h @ self.scored[1][0] + self.scored[2][0]

    def regression(self, h: np.ndarray) -> np.ndarray:
        """Hidden activations ``[N, H]`` → offset x, y, log w, log h ``[N, 4]`` (the other outputs)."""
        return h @ self.scored[1][1:].T + self.scored[2][1:]

    # ------------------------------------------------------------------------------- training
    def loss_and_grads(self, x: np.ndarray, t: CellTargets, input_grad: bool = False):
        """The detection loss of the fast weights on cells ``x`` ``[N, C + 1]`` and its gradient
        for each of :attr:`params`; with ``input_grad`` also its gradient at ``x``'s first ``C``
        columns ``[N, C]`` (what the context block learns from, :mod:`perception.contexthead`)."""
        w1, w2, b2 = self.params
        h = self.hidden(x, w1)
        neg_weight = self._negs(len(h)) if t.neg_weight is None else t.neg_weight * self.neg_weight
        logits = h @ w2[0]
        logits += b2[0]
        loss, d_logit, d_reg, d_h = kernels.head_backward(h, logits, w2, b2, t.heat, neg_weight, float(max(t.n_obj, 1)),
                                                          t.reg_rows, t.reg, self.reg_weight)
        d_w2 = np.empty_like(w2)
        d_w2[0] = d_logit @ h
        d_w2[1:] = d_reg.T @ h[t.reg_rows]
        d_b2 = np.concatenate([[d_logit.sum()], d_reg.sum(axis=0)]).astype(np.float32)
        grads = [d_h.T @ x, d_w2, d_b2]
        if input_grad:
            return float(loss), grads, d_h @ w1[:, :-1]
        return float(loss), grads

    def train_step(self, x: np.ndarray, t: CellTargets) -> float:
        """One Adam step on the loss over cells ``x`` ``[N, C + 1]``; returns the loss before the step."""
        loss, grads = self.loss_and_grads(x, t)
        self.apply(grads)
        return loss

    def apply(self, grads: list[np.ndarray]) -> None:
        """One Adam step of :attr:`params` along ``grads`` (:meth:`loss_and_grads`'), then the average."""
        self.steps += 1
        adam_step(self.params, grads, self._m, self._v, warmup_lr(self.lr, self.warmup_steps, self.steps), self.steps)
        if self.params is not self.scored:           # the average follows: s ← s + (1 − decay)(p − s)
            for s, p in zip(self.scored, self.params):
                s += np.float32(1.0 - self.ema_decay) * (p - s)
        self._hidden_w[:] = self.w1[:, :-1]          # the module sees the new scored weights
        self._hidden_b[:] = self.w1[:, -1]
