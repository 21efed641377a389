"""The head's context block as online learner, in numpy, with a scored copy that follows every k rounds.

With ``TraineeConfig.online_layers = "all_synced"`` the whole head trains online, as with
``"all"``, but in numpy like ``"cells"`` (:mod:`perception.cellhead`), and what *detects* keeps
``"cells"``' cost. The context block (:class:`perception.detector.Head`'s ``ctx_dw``, a depthwise
3 × 3 convolution of dilation ``d``, and ``ctx_pw``, a 1 × 1 convolution, with the backbone's
features added back and a ReLU) is, on features ``f`` ``[B, G, G, C]`` (channels last):

* **depthwise** ``u[b, i, j, c] = β[c] + Σ_{p, q ∈ 0..2} w[c, p, q] · f[b, i + (p − 1)d, j + (q − 1)d, c]``
  (zero outside the map: torch's cross-correlation with ``padding = d``);
* **pointwise and residual** ``x = relu([u, 1] Wᵀ + f)`` per cell, ``W`` ``[C, C + 1]`` with the
  bias as its last column;
* **gradient** from the per-cell layers' gradient at ``x`` (:meth:`CellHead.loss_and_grads` with
  ``input_grad``): ``g = ∂x ⊙ [pre > 0]``, ``∂W = gᵀ [u, 1]``, ``∂u = g W[:, :C]``,
  ``∂w[c, p, q] = Σ ∂u[…, c] · f[shifted by (p, q)…, c]``, ``∂β = Σ ∂u`` (the backbone is frozen:
  ``f`` takes none);
* **Adam** as the per-cell layers' (:func:`perception.cellhead.adam_step`, the same step count and
  warm-up).

The depthwise convolution and its taps' gradient are compiled loops
(:func:`perception.kernels.depthwise_conv`, :func:`perception.kernels.depthwise_tap_grads`: on
8 views about 0.2 ms each, where nine shifted numpy products took about 1 ms); the rest is numpy's
matrix products. A round of the whole head costs ≈ 1.9 ms against "cells"' 0.65 ms.

The **scored** context block (what the AP pass, the state's detections and a saved detector use)
is not the fast one: every ``sync_rounds``-th step it moves toward the fast weights by
``1 − decay^k`` (the per-round average's time constant over k rounds; ``decay`` 0: it takes the
fast weights), and between syncs it is fixed. So the scored context output of a view, the input of
the per-cell layers' AP pass, is the same for k rounds and is computed once per view per sync
(:class:`perception.trainee.Trainee` keeps it in the scene's cache with a stamp). With
``sync_rounds`` 1 it is the per-round average, the "all" setting's.

``tests/perception/test_contexthead.py`` checks the forward pass, the gradient and Adam steps
against torch's convolution, autograd and optimiser, and the sync schedule.
"""
from __future__ import annotations

import numpy as np
from torch import nn

from perception import kernels
from perception.cellhead import adam_step, warmup_lr


class ContextBlock:
    """``ctx_dw`` and ``ctx_pw`` of a :class:`perception.detector.Head`, trained by hand-written Adam.

    :attr:`params` are the fast weights (what Adam steps), :attr:`scored` the weights that detect:
    the depthwise taps ``[C, 9]`` and bias ``[C]``, the pointwise matrix with its bias column
    ``[C, C + 1]``. The module's parameters hold the scored weights (copied in at each sync).
    :meth:`reset` reloads both from the module and zeroes the optimiser state."""

    def __init__(self, dw: nn.Conv2d, pw: nn.Conv2d, lr: float, warmup_steps: int = 0, ema_decay: float = 0.0,
                 sync_rounds: int = 1):
        self._dw_w, self._dw_b, self._pw_w, self._pw_b = (p.detach().numpy() for p in (dw.weight, dw.bias, pw.weight, pw.bias))
        if self._dw_w.shape[1:] != (1, 3, 3) or self._pw_w.shape[2:] != (1, 1):
            raise ValueError("ContextBlock needs a depthwise 3x3 and a 1x1 convolution")
        if isinstance(sync_rounds, bool) or not isinstance(sync_rounds, int) or sync_rounds < 1:
            raise ValueError(f"ContextBlock.sync_rounds must be an integer ≥ 1, got {sync_rounds!r}")
        if not 0.0 <= ema_decay < 1.0:
            raise ValueError(f"ContextBlock.ema_decay must be in [0, 1), got {ema_decay}")
        self.dilation = int(dw.dilation[0])
        c = self._dw_w.shape[0]
        self.scored = [np.empty((c, 9), np.float32), np.empty(c, np.float32), np.empty((c, c + 1), np.float32)]
        self.params = [np.empty_like(p) for p in self.scored]
        self.lr, self.warmup_steps = float(lr), int(warmup_steps)
        self.ema_decay, self.sync_rounds = float(ema_decay), int(sync_rounds)
        self.reset()

    def reset(self) -> None:
        """Take the module's weights as the fast and the scored weights; forget the optimiser state."""
        c = self._dw_w.shape[0]
        self.scored[0][...] = self._dw_w.reshape(c, 9)
        self.scored[1][...] = self._dw_b
        self.scored[2][:, :-1] = self._pw_w.reshape(c, c)
        self.scored[2][:, -1] = self._pw_b
        for p, s in zip(self.params, self.scored):
            p[...] = s
        self._m = [np.zeros_like(p) for p in self.params]
        self._v = [np.zeros_like(p) for p in self.params]
        self.steps = 0

    def _write_module(self) -> None:
        c = self._dw_w.shape[0]
        self._dw_w[...] = self.scored[0].reshape(c, 1, 3, 3)
        self._dw_b[...] = self.scored[1]
        self._pw_w[...] = self.scored[2][:, :-1].reshape(c, c, 1, 1)
        self._pw_b[...] = self.scored[2][:, -1]

    # -------------------------------------------------------------------------------- forward
    def forward(self, f: np.ndarray, fast: bool = False, keep: bool = False):
        """Features ``f`` float32 ``[B, L, C]`` (cells of a ``G × G`` map, row-major) → the block's
        output with a column of ones ``[B·L, C + 1]`` (the per-cell layers' input), under the
        scored weights or the ``fast`` ones; with ``keep`` also what :meth:`backward` needs."""
        taps, bias, w = self.params if fast else self.scored
        b, n, c = f.shape
        g = int(round(np.sqrt(n)))
        f = np.ascontiguousarray(f, dtype=np.float32)
        u = np.empty((b * n, c + 1), np.float32)
        kernels.depthwise_conv(f.reshape(b, g, g, c), taps, bias, self.dilation, u[:, :c].reshape(b, g, g, c))
        u[:, c] = 1.0
        x = np.empty((b * n, c + 1), np.float32)
        kernels.residual_relu(u @ w.T, f.reshape(b * n, c), x)
        return (x, (u, x, f.reshape(b, g, g, c))) if keep else x

    # ------------------------------------------------------------------------------- training
    def backward(self, saved, d_x: np.ndarray) -> list[np.ndarray]:
        """The gradient for each of :attr:`params` from ``d_x`` ``[B·L, C]``, the loss's gradient at
        the block's output (:meth:`forward` with ``fast`` and ``keep`` made ``saved``)."""
        u, x, fmap = saved
        c = u.shape[1] - 1
        g = kernels.relu_grad(np.ascontiguousarray(d_x, dtype=np.float32), x)
        d_w = g.T @ u
        d_u = g @ self.params[2][:, :c]
        return [kernels.depthwise_tap_grads(d_u.reshape(fmap.shape), fmap, self.dilation), d_u.sum(axis=0), d_w]

    def apply(self, grads: list[np.ndarray]) -> bool:
        """One Adam step of the fast weights; then, on every ``sync_rounds``-th step, the scored
        weights follow (returns True: the scored context output of every view is stale)."""
        self.steps += 1
        adam_step(self.params, grads, self._m, self._v, warmup_lr(self.lr, self.warmup_steps, self.steps), self.steps)
        if self.steps % self.sync_rounds:
            return False
        rate = np.float32(1.0 - self.ema_decay ** self.sync_rounds)
        for s, p in zip(self.scored, self.params):
            s += rate * (p - s)
        self._write_module()
        return True
