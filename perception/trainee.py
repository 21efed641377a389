"""The trainee: the detector that is trained online, one minibatch gradient step per round (§Trainee).

The detector (:mod:`perception.detector`) is a frozen backbone and a small head. Only the head
is trained in flight, so the backbone's features of a view never change during an episode and
can be computed once per scene: that is the **cached path** the environment uses
(:meth:`Trainee.prepare_views`, then ``*_cached``). The **plain path** (frames in) is the same code
run on features computed on the spot, so both give bit-identical results (tested):

* features are computed in chunks of ``FEATURE_BATCH`` frames (a plain call's single frame is a
  chunk of one). On one torch thread, as the trainee runs, the backbone's and context block's
  outputs do not depend on the chunk size to the last bit on these machines (checked on real
  and random frames for chunks of 1, 7, 16, 30, 32 and 180; the bit-identity tests pin it), and a
  scene's 180 views take ≈ 0.16 s instead of ≈ 0.5 s one frame at a time. A CPU where that does
  not hold makes those tests fail (set ``FEATURE_BATCH = 1`` there);
* the head runs on the same batch of features in both paths.

**A training round** (:meth:`Trainee.train_round`) is one optimiser step (Adam, ``lr`` after a
linear warm-up over the first ``warmup_rounds`` rounds of an episode) on a minibatch of the current labelled view plus up to ``replay_size`` earlier labelled views of this
episode, drawn uniformly without replacement from the last ``replay_capacity`` (the trainee's own
seeded generator draws them, so an episode is reproducible). There is no image augmentation: with
a frozen backbone an augmented image would need its own cached features; the replay supplies the
variety. A round on a frame without a box is an error, not a no-op.

**The first rounds** (issue #9). With plain Adam at the full ``lr`` the first round *lowered* AP
over the 180 views from P_0 (median 0.119 on 20 validation scenes) to 0.031, and it took about
ten rounds to recover. Two causes, both measured (docs/BENCHMARKS.md, "the first rounds"):
Adam's first step is ``lr · sign(g)`` for every weight whatever its gradient's size (each weight
moved by exactly ``lr``), a step five times longer than any step along the gradient that leaves
AP unharmed; and the gradient itself is the negatives' (norm ≈ 50 against the positive's 2.4: the
base model detects every object, so each obstruction in the view is a confident negative, while
the already-detected subject adds little), and steps along it alone lower AP: it suppresses the
generic object features the subject shares. Hence ``warmup_rounds`` (the step size rises
linearly from ``lr / warmup_rounds``) and ``neg_weight`` (the negative cells' focal terms
down-weighted in the online loss; pre-training keeps 1).

**Steady rounds** (issue #21). Even past the first rounds, each Adam step moves every online
weight by about the step size whatever the gradient, so one round moved AP over the 180 views
by ±0.11 (standard deviation 0.07) while it gained +0.004 on average: the detector a mission left
behind, and the agent's reward, were a lottery. With ``ema_decay`` > 0 the optimiser keeps
stepping the *fast* weights exactly as before, and what detects (the state's detections, the AP
the reward and the evaluation score, the detector a mission leaves behind, :meth:`Trainee.save`)
is their exponential moving average, updated after every round (Polyak averaging, as in
mean-teacher and SWA-style fine-tuning). A round then moves the detector by ``1 − decay`` of the
fast weights' change, and the noise of successive steps, which points every way, averages out
while the steady direction survives. The figures that chose the decay and the replay size are in
docs/BENCHMARKS.md ("trainee: steady rounds").

:meth:`Trainee.reset` restores the head and the optimiser to the base model, clears the replay and
reseeds the generator: bit-exact, no file read. ``head`` is always the module that detects
(the average when there is one); the fast weights live in the numpy learner ("cells") or a copy
of the head ("all").

**Online layers** (``TraineeConfig.online_layers``). ``"cells"`` (the default, chosen for issue
#4's speed target) keeps the head's context block (``ctx_dw``, ``ctx_pw``) at the base model's
weights and trains only the per-cell layers (``hidden``, ``out``). The context block's output is
then fixed per scene: :meth:`Trainee.prepare_views` computes it (``ViewCache.frozen``) and a round
or an AP pass runs only the per-cell layers on it, in numpy with a hand-written gradient and Adam
(:mod:`perception.cellhead`; the same arithmetic as torch's, about 3× faster on these shapes).
``"all"`` trains the whole head through torch's autograd and Adam (the issue #3 setting).
``"all_synced"`` (issue #21) trains the whole head every round as "all" does, in numpy
(:mod:`perception.contexthead` for the context block, :mod:`perception.cellhead` for the rest),
while the *scored* context block follows the fast one only every ``context_sync_rounds`` rounds.
Its cache holds the backbone's output per cell (``ViewCache.cells``) and, per view, the scored
context output (``ViewCache.frozen``, as "cells"' input) stamped with the scored block's version:
a view's row is computed when it is read after a sync, and read in place until the next, so the
AP pass costs what "cells"' does. The plain path computes the same rows on its one frame, so the
two paths stay bit-identical in every setting.
"""
from __future__ import annotations

import copy
import functools
import itertools
from collections import deque

import numpy as np
import torch

from perception.cellhead import CellHead, CellTargets, warmup_lr, with_ones
from perception.contexthead import ContextBlock
from perception.detector import (Backbone, Head, decode_numpy, detection_loss, frames_to_tensor,
                                 make_targets, peak_boxes, peak_cells, to_cells)
from perception.metrics import average_precision_dense
from perception.threads import ThreadLimits
from perception.trainee_config import TraineeConfig
from perception.trainee_inputs import ViewCache, check_box, check_frame, stack_targets  # noqa: F401 (re-exported)
from perception.weights import BASE_WEIGHTS, load_weights

FEATURE_BATCH = 16
"""Frames per backbone call when preparing a scene's views (see the module docstring: bit-identical
to one frame at a time here, about 3× faster)."""


_OWNER_KEYS = itertools.count(1)
"""Each trainee's :attr:`ViewCache.owner_key`: never reused, even after a trainee is collected."""
_CONTEXT_VERSIONS = itertools.count(0)
"""Versions of the scored context block ("all_synced"): a new one at each sync, reset and restore."""


def _learner_state(learner) -> dict:
    """A copy of a numpy learner's state (:class:`CellHead`, :class:`ContextBlock`): fast and scored
    weights, Adam's moments and step count."""
    return {"params": [p.copy() for p in learner.params], "scored": [p.copy() for p in learner.scored],
            "m": [m.copy() for m in learner._m], "v": [v.copy() for v in learner._v], "steps": learner.steps}


def _load_learner_state(learner, state: dict) -> None:
    """Put a :func:`_learner_state` back, in place (the arrays are shared with the module's tensors)."""
    for dst, src in zip(learner.params + learner.scored + learner._m + learner._v,
                        state["params"] + state["scored"] + state["m"] + state["v"]):
        dst[...] = src
    learner.steps = state["steps"]


def _limited(method):
    """Run a public compute method of :class:`Trainee` under its :class:`ThreadLimits`."""
    @functools.wraps(method)
    def wrapper(self, *args, **kwargs):
        with self._threads:
            return method(self, *args, **kwargs)
    return wrapper


class Trainee:
    """The online-trained detector. See the module docstring for what a round does.

    Its thread limits (``TraineeConfig.torch_threads``, ``blas_threads``) hold only while one of
    its methods computes; the process's own settings are left as they were."""

    def __init__(self, cfg: TraineeConfig | None = None, *, backbone: Backbone | None = None,
                 head: Head | None = None):
        """Load the base model from ``cfg.weights_path`` (default: shipped), or take ``backbone``
        and ``head`` modules as they are (pre-training and tests)."""
        self.cfg = cfg or TraineeConfig()
        self._threads = ThreadLimits(self.cfg.torch_threads, self.cfg.blas_threads)
        dcfg = self.cfg.detector
        self.backbone = Backbone(dcfg)
        self.head = Head(dcfg)
        if backbone is not None or head is not None:
            if backbone is None or head is None:
                raise ValueError("pass both backbone and head, or neither")
            self.backbone.load_state_dict(backbone.state_dict())
            self.head.load_state_dict(head.state_dict())
            self.meta: dict = {"source": "modules"}
        else:
            path = self.cfg.weights_path or BASE_WEIGHTS
            payload = load_weights(path, dcfg.arch(), self.backbone.state_dict(), self.head.state_dict())
            self.backbone.load_state_dict(payload["backbone"])
            self.head.load_state_dict(payload["head"])
            self.meta = {"source": str(path), **payload["meta"]}
        self.backbone.eval().requires_grad_(False)
        self.head.train()
        self._synced = self.cfg.online_layers == "all_synced"
        self._cells_only = self.cfg.online_layers == "cells" or self._synced   # the numpy learner
        self._n_cells = dcfg.grid * dcfg.grid
        self._cell_head: CellHead | None = None
        self._context: ContextBlock | None = None
        if self._cells_only:
            self.head.requires_grad_(False)        # the numpy learner updates hidden/out in place
            self._cell_head = CellHead(self.head.hidden, self.head.out, self.cfg.online_lr, self.cfg.reg_weight,
                                       self.cfg.neg_weight, self.cfg.warmup_rounds, self.cfg.ema_decay)
        if self._synced:                           # and ctx_dw/ctx_pw, the scored copy synced every k rounds
            self._context = ContextBlock(self.head.ctx_dw, self.head.ctx_pw, self.cfg.online_lr, self.cfg.warmup_rounds,
                                         self.cfg.ema_decay, self.cfg.context_sync_rounds)
        self._version = -1
        # "all": the optimiser steps the fast copy, ``self.head`` (the scored module) follows as
        # its average; without averaging the two are one module
        self._fast_head = self.head if self._cells_only or not self.cfg.ema_decay else copy.deepcopy(self.head)
        self._base_head = [p.detach().clone() for p in self.head.parameters()]
        self._key = next(_OWNER_KEYS)
        self.reset()

    @property
    def thread_limits(self) -> ThreadLimits:
        """The trainee's thread limits as a (re-entrant) context: a caller that makes several
        compute calls in a row (the env's step: a round, an AP pass, a detection) enters it once,
        so the libraries' thread counts are set and restored once instead of at every call."""
        return self._threads

    # ----------------------------------------------------------------------------- episode state

    def reset(self, seed: int | None = None) -> None:
        """Back to the base model for a new episode: head weights, optimiser, replay, generator."""
        with torch.no_grad():
            for p, fast, base in zip(self.head.parameters(), self._fast_head.parameters(), self._base_head):
                p.copy_(base)                      # in place: the numpy learner's views stay valid
                fast.copy_(base)
        if self._cell_head is not None:
            self._cell_head.reset()
            if self._context is not None:
                self._context.reset()
                self._version = next(_CONTEXT_VERSIONS)
        else:
            self.optimizer = torch.optim.Adam(list(self._fast_head.parameters()), lr=self.cfg.online_lr, fused=True)
        self._replay: deque[tuple] = deque(maxlen=self.cfg.replay_capacity)
        self._rng = np.random.default_rng(self.cfg.seed if seed is None else seed)
        self.rounds = 0

    def snapshot(self) -> dict:
        """The trainee's whole mutable state, copied: the weights that detect and the fast ones,
        the optimiser's moments and step count, the replay (its entries are shared: each is
        immutable, a view of a scene's cache and its targets), the replay generator and the round
        count. :meth:`restore` puts it back; the rounds after it are then bit-identical to the
        rounds after the snapshot. Nothing of the scene's views is copied."""
        state = {"head": [p.detach().clone() for p in self.head.parameters()],
                 "replay": list(self._replay), "rng": self._rng.bit_generator.state, "rounds": self.rounds}
        if self._cell_head is not None:
            state["cells"] = _learner_state(self._cell_head)
            if self._context is not None:
                state["context"] = _learner_state(self._context)
        else:
            state["fast"] = [p.detach().clone() for p in self._fast_head.parameters()]
            state["optimizer"] = copy.deepcopy(self.optimizer.state_dict())
        return state

    def restore(self, state: dict) -> None:
        """Back to a :meth:`snapshot` of this trainee (or of one with the same settings and base model)."""
        with torch.no_grad():
            for p, v in zip(self.head.parameters(), state["head"]):
                p.copy_(v)
        if self._cell_head is not None:
            ch = self._cell_head
            _load_learner_state(ch, state["cells"])
            ch._hidden_w[:] = ch.w1[:, :-1]           # the module holds the scored weights
            ch._hidden_b[:] = ch.w1[:, -1]
            if self._context is not None:
                _load_learner_state(self._context, state["context"])
                self._context._write_module()
                self._version = next(_CONTEXT_VERSIONS)   # every view's scored context output is stale
        else:
            with torch.no_grad():
                for p, v in zip(self._fast_head.parameters(), state["fast"]):
                    p.copy_(v)
            self.optimizer.load_state_dict(copy.deepcopy(state["optimizer"]))
        self._replay = deque(state["replay"], maxlen=self.cfg.replay_capacity)
        self._rng = np.random.default_rng()
        self._rng.bit_generator.state = state["rng"]
        self.rounds = int(state["rounds"])

    def head_state(self) -> list[torch.Tensor]:
        """Copies of the head's parameters, the weights that detect (for tests and checkpoints)."""
        return [p.detach().clone() for p in self.head.parameters()]

    @property
    def scored_weights(self) -> str:
        """Which weights detect, are scored and deployed: ``"ema(DECAY)"`` or ``"fast"`` (logged)."""
        return self.cfg.describe()["scored_weights"]

    def describe(self) -> dict:
        """What a log should say of this trainee: the weights scored, the online settings, the base model."""
        return {**self.cfg.describe(), "base_model": str(self.meta.get("source", ""))}

    def save(self, path, meta: dict | None = None):
        """Write the detector as it now detects (the frozen backbone and the scored head: the
        average with ``ema_decay``) to ``path``, a weights file ``TraineeConfig.weights_path``
        loads; ``meta`` joins :meth:`describe` in the file's metadata. Returns the path."""
        from perception.weights import save_weights
        return save_weights(path, self.cfg.detector.arch(), self.backbone.state_dict(), self.head.state_dict(),
                            {**self.describe(), "rounds": self.rounds, **(meta or {})})

    # ------------------------------------------------------------------------------ features
    def _features(self, frames: np.ndarray) -> ViewCache:
        """What the online layers take for ``frames``, computed ``FEATURE_BATCH`` frames at a time."""
        with torch.no_grad():
            feats = [self.backbone(frames_to_tensor(frames[i:i + FEATURE_BATCH]))
                     for i in range(0, len(frames), FEATURE_BATCH)]
            if self._synced:
                return self._synced_cache(torch.cat([to_cells(f.contiguous(memory_format=torch.channels_last))
                                                     for f in feats]).numpy())
            if self._cells_only:
                frozen = torch.cat([self.head.context(f) for f in feats]).numpy()
                return ViewCache(self._key, frozen=with_ones(frozen))
            return ViewCache(self._key, features=torch.cat(feats).contiguous(memory_format=torch.channels_last))

    def _synced_cache(self, cells: np.ndarray) -> ViewCache:
        """An "all_synced" cache of per-cell features ``[V, L, C]``: its scored rows still to compute."""
        v, n, c = cells.shape
        return ViewCache(self._key, frozen=np.empty((v, n, c + 1), np.float32), cells=np.ascontiguousarray(cells),
                         stamps=np.full(v, -1, np.int64))

    @_limited
    def prepare_views(self, frames: np.ndarray) -> ViewCache:
        """The online layers' input for ``frames`` uint8 ``[V, N, N, 3]``, once per scene: the
        backbone's features ("all", and per cell with "all_synced"), or the frozen context block's
        output ("cells")."""
        check_frame(frames, self.cfg.detector.image_size, "frames")
        if frames.ndim != 4 or len(frames) == 0:
            raise ValueError(f"frames must have shape [V, N, N, 3] with V ≥ 1, got {frames.shape}")
        return self._features(frames)

    def adopt_views(self, inputs: np.ndarray) -> ViewCache:
        """A cache of this trainee from ``inputs``, the array another process's trainee with the
        same settings and weights made with :meth:`prepare_views` (its ``ViewCache.inputs``: the
        backbone's cells with "all_synced", ``frozen`` with "cells", ``features`` as numpy with
        "all"). Shapes and dtype are checked; the caller checks the values (e.g. one view against
        its own :meth:`prepare_views`)."""
        if getattr(self, "_view_shape", None) is None:       # one view's shape, from a probe frame
            probe = self._features(np.zeros((1, *(self.cfg.detector.image_size,) * 2, 3), np.uint8))
            self._view_shape = tuple(probe.inputs.shape[1:])
        arr = np.asarray(inputs)
        if arr.dtype != np.float32 or arr.shape[1:] != self._view_shape or not len(arr):
            raise ValueError(f"inputs must be float32 [V, {', '.join(map(str, self._view_shape))}] with V ≥ 1, "
                             f"got {arr.dtype} {arr.shape}")
        if self._synced:
            return self._synced_cache(arr)
        if self._cells_only:
            return ViewCache(self._key, frozen=np.ascontiguousarray(arr))
        feats = torch.from_numpy(np.ascontiguousarray(arr)).contiguous(memory_format=torch.channels_last)
        return ViewCache(self._key, features=feats)

    def subset(self, cache: ViewCache, view_indices, spare: int = 0) -> ViewCache:
        """A cache of only the given views, in the given order, stored contiguously, plus ``spare``
        empty slots at the end for :meth:`copy_view`: view ``i`` of the result is view
        ``view_indices[i]`` of ``cache``. Scoring a fixed set of views many times (an episode's
        reward views, and the current view in the spare slot) then copies nothing per call:
        views ``0..m-1`` of a cache are read in place. Every view in order, without spare slots,
        gives ``cache`` itself."""
        self._check_cache(cache)
        idx = self._indices(cache, view_indices)
        if spare < 0:
            raise ValueError(f"spare must be ≥ 0, got {spare}")
        if not spare and len(idx) == cache.n_views and (idx == np.arange(cache.n_views)).all():
            return cache
        if self._synced:
            block = np.zeros((len(idx) + spare, *cache.cells.shape[1:]), np.float32)
            block[:len(idx)] = cache.cells[idx]
            return self._synced_cache(block)
        if self._cells_only:
            block = np.zeros((len(idx) + spare, *cache.frozen.shape[1:]), np.float32)
            block[:len(idx)] = cache.frozen[idx]
            return ViewCache(self._key, frozen=block)
        feats = cache.features
        block = torch.zeros((len(idx) + spare, *feats.shape[1:])).contiguous(memory_format=torch.channels_last)
        block[:len(idx)] = feats.index_select(0, torch.from_numpy(idx))
        return ViewCache(self._key, features=block)

    def copy_view(self, dst: ViewCache, slot: int, src: ViewCache, view_index: int) -> None:
        """Put view ``view_index`` of ``src`` into view ``slot`` of ``dst`` (a :meth:`subset`)."""
        self._check_cache(dst)
        self._check_cache(src)
        if not (0 <= slot < dst.n_views and 0 <= view_index < src.n_views):
            raise ValueError(f"slot must be in 0..{dst.n_views - 1} and view_index in 0..{src.n_views - 1}, "
                             f"got {slot} and {view_index}")
        if self._synced:
            dst.cells[slot] = src.cells[view_index]
            dst.stamps[slot] = -1
        elif self._cells_only:
            dst.frozen[slot] = src.frozen[view_index]
        else:
            dst.features[slot] = src.features[view_index]

    def _check_cache(self, cache: ViewCache) -> None:
        if not isinstance(cache, ViewCache) or cache.owner_key != self._key:
            raise ValueError("cache was not made by this trainee's prepare_views")

    def _indices(self, cache: ViewCache, view_indices) -> np.ndarray:
        idx = np.asarray(view_indices).reshape(-1)
        if idx.size and (not np.issubdtype(idx.dtype, np.integer) or idx.min() < 0 or idx.max() >= cache.n_views):
            raise ValueError(f"view indices must be integers in 0..{cache.n_views - 1}, got {view_indices!r}")
        return idx.astype(np.int64)

    def _inputs(self, cache: ViewCache, idx: np.ndarray):
        """The per-cell layers' input for views ``idx`` under the weights that detect (no copy when
        ``idx`` is 0, 1, ..., m-1); with "all_synced" the scored context output of the views whose
        row predates the last sync is computed first."""
        if self._synced:
            stale = idx[cache.stamps[idx] != self._version]
            if len(stale):
                stale = np.unique(stale)
                n, c = cache.cells.shape[1:]
                cache.frozen[stale] = self._context.forward(cache.cells[stale]).reshape(len(stale), n, c + 1)
                cache.stamps[stale] = self._version
        src = cache.frozen if self._cells_only else cache.features
        if len(idx) and idx[0] == 0 and (np.diff(idx) == 1).all():
            return src[:len(idx)]                  # views 0..m-1: read in place
        return src[idx] if self._cells_only else src.index_select(0, torch.from_numpy(idx))

    # ------------------------------------------------------------------------------ training
    def _train_step(self, x, box: np.ndarray) -> float:
        # one labelled view = the online layers' input and its training targets (made once,
        # reused by the replay)
        if self._cells_only:                       # with "all_synced", x is the features' cells [1, L, C]
            item = (x, CellTargets.for_box(box, self.cfg.detector))
        else:
            item = (x, make_targets([box[None]], self.cfg.detector))
        batch = [item]
        if self._replay and self.cfg.replay_size:
            n = min(self.cfg.replay_size, len(self._replay))
            batch += [self._replay[i] for i in self._rng.choice(len(self._replay), size=n, replace=False)]
        if self._synced:
            x_ctx, saved = self._context.forward(np.concatenate([f for f, _ in batch]), fast=True, keep=True)
            loss, grads, d_x = self._cell_head.loss_and_grads(x_ctx, CellTargets.stack([t for _, t in batch], self._n_cells),
                                                              input_grad=True)
            ctx_grads = self._context.backward(saved, d_x)
            self._cell_head.apply(grads)
            if self._context.apply(ctx_grads):
                self._version = next(_CONTEXT_VERSIONS)
        elif self._cells_only:
            cells = np.concatenate([f for f, _ in batch]).reshape(-1, x.shape[-1])
            loss = self._cell_head.train_step(cells, CellTargets.stack([t for _, t in batch], self._n_cells))
        else:
            self.optimizer.zero_grad(set_to_none=True)
            out = self._fast_head(torch.cat([f for f, _ in batch]))
            loss_t = detection_loss(out, stack_targets([t for _, t in batch]), self.cfg.reg_weight, self.cfg.neg_weight)
            loss_t.backward()
            for group in self.optimizer.param_groups:
                group["lr"] = warmup_lr(self.cfg.online_lr, self.cfg.warmup_rounds, self.rounds + 1)
            self.optimizer.step()
            if self._fast_head is not self.head:
                with torch.no_grad():
                    for avg, fast in zip(self.head.parameters(), self._fast_head.parameters()):
                        avg.lerp_(fast, 1.0 - self.cfg.ema_decay)
            loss = float(loss_t.detach())
        self._replay.append(item)
        self.rounds += 1
        return loss

    @_limited
    def train_round(self, frame: np.ndarray, box) -> float:
        """One training round on ``frame`` uint8 ``[N, N, 3]`` with the subject's ``box``
        (x1, y1, x2, y2 pixels). Returns the minibatch loss before the step. Bad input raises
        ValueError and changes nothing."""
        size = self.cfg.detector.image_size
        check_frame(frame, size)
        if frame.ndim != 3:
            raise ValueError(f"frame must have shape [{size}, {size}, 3], got {frame.shape}")
        b = check_box(box, size)
        return self._train_step(self._train_input(self._features(frame[None]), 0), b)

    @_limited
    def train_round_cached(self, cache: ViewCache, view_index: int, box) -> float:
        """:meth:`train_round` on view ``view_index`` of a prepared scene (bit-identical)."""
        self._check_cache(cache)
        if isinstance(view_index, (bool, np.bool_)) or not isinstance(view_index, (int, np.integer)) \
                or not 0 <= view_index < cache.n_views:
            raise ValueError(f"view_index must be an integer in 0..{cache.n_views - 1}, got {view_index!r}")
        b = check_box(box, self.cfg.detector.image_size)
        return self._train_step(self._train_input(cache, int(view_index)), b)

    def _train_input(self, cache: ViewCache, v: int):
        """What a round trains on for view ``v``: the learner's input ("cells": the frozen context
        output; "all_synced": the backbone's cells; "all": its feature map), one view."""
        src = cache.cells if self._synced else cache.frozen if self._cells_only else cache.features
        return src[v:v + 1]

    # ----------------------------------------------------------------------------- detection
    @_limited
    def detect(self, frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Detections on one frame: boxes float32 ``[M, 4]`` (pixels) and scores float32 ``[M]``,
        best first (every local peak up to ``top_k``; the state draws those ≥ ``score_threshold``)."""
        check_frame(frame, self.cfg.detector.image_size)
        if frame.ndim != 3:
            raise ValueError(f"frame must have shape [N, N, 3], got {frame.shape}")
        return self.detect_cached(self.prepare_views(frame[None]), [0])[0]

    @_limited
    def detect_dense_cached(self, cache: ViewCache, view_indices) -> tuple[np.ndarray, np.ndarray]:
        """Detections on the given views of a prepared scene as fixed-size arrays: boxes float32
        ``[B, K, 4]`` and scores ``[B, K]`` (``K = top_k``), each view's best first (a score of 0
        marks an empty slot and may sit between others: duplicate suppression empties slots)."""
        self._check_cache(cache)
        idx = self._indices(cache, view_indices)
        dcfg = self.cfg.detector
        k = min(dcfg.top_k, self._n_cells)
        if len(idx) == 0:
            return np.zeros((0, k, 4), np.float32), np.zeros((0, k), np.float32)
        x = self._inputs(cache, idx)
        if not self._cells_only:
            with torch.inference_mode():
                return decode_numpy(self.head(x).numpy(), dcfg)
        # objectness on every cell, the box outputs only at the K peaks of each view
        b, n, c = x.shape
        flat = x.reshape(b * n, c)
        cells, scores = peak_cells(self._cell_head.objectness_blocked(flat).reshape(b, n), dcfg)
        rows = (np.arange(b)[:, None] * n + cells).reshape(-1)
        reg = self._cell_head.regression(self._cell_head.hidden(flat[rows]))
        return peak_boxes(cells, scores, reg.reshape(b, k, 4), dcfg)

    @_limited
    def detect_cached(self, cache: ViewCache, view_indices) -> list[tuple[np.ndarray, np.ndarray]]:
        """Detections on the given views of a prepared scene, one ``(boxes, scores)`` per view."""
        boxes, scores = self.detect_dense_cached(cache, view_indices)
        keep = scores > 0.0
        return [(boxes[i][keep[i]], scores[i][keep[i]]) for i in range(len(scores))]

    # ------------------------------------------------------------------------------------ AP
    @_limited
    def average_precision(self, frames: np.ndarray, gt_boxes: np.ndarray) -> float:
        """AP@0.5 of the current detector over ``frames`` uint8 ``[V, N, N, 3]`` against
        ``gt_boxes`` float ``[V, 4]`` (a NaN row where the subject is not visible)."""
        cache = self.prepare_views(frames)
        return self.average_precision_cached(cache, np.arange(cache.n_views), gt_boxes)

    @_limited
    def average_precision_cached(self, cache: ViewCache, view_indices, gt_boxes: np.ndarray) -> float:
        """AP@0.5 over the given views of a prepared scene (``gt_boxes`` one row per index)."""
        idx = self._indices(cache, view_indices)
        gt = np.asarray(gt_boxes, dtype=np.float64)
        if gt.shape != (len(idx), 4):
            raise ValueError(f"gt_boxes must have shape [{len(idx)}, 4], got {gt.shape}")
        boxes, scores = self.detect_dense_cached(cache, idx)
        return average_precision_dense(boxes, scores, gt, presorted=True)
