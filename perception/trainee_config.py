"""The trainee's parameters (:class:`TraineeConfig`) and the online learning rates chosen for
them; :mod:`perception.trainee` is the trainee itself and re-exports these names."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from perception.detector import DetectorConfig

ONLINE_LAYERS = ("all", "all_synced", "cells")
DEFAULT_LR = {"all": 3e-3, "all_synced": 6e-3, "cells": 1e-2}
"""Online learning rate per setting, each chosen on the 20 validation scenes 10000-10019
(docs/BENCHMARKS.md): the smallest rate with the best median oracle rounds to AP 0.85 that stays
clear of the "trivial" bound of 50 rounds ("all": 3e-3 → 90 rounds, 6e-3 → 60; "cells": 1e-2 → 90,
3e-3 → 150, 2e-2 → 90 with a weaker one-view gain). "all_synced": 6e-3, the rate at which the
whole head online gave the heuristic's best five minutes on the same scenes (docs/BENCHMARKS.md,
"what else moves the heuristic's five minutes")."""


@dataclass(frozen=True)
class TraineeConfig:
    """Parameters of the trainee (paper §Trainee). Paper values where it gives them, else ours."""

    detector: DetectorConfig = field(default_factory=DetectorConfig)
    """Detector architecture; must match the weights file."""
    weights_path: str | None = None
    """Base model to load; None = the shipped ``perception/weights/base.pt`` (the paper's pre-trained SSD)."""
    online_layers: str = "all_synced"
    """Which head layers train online. ``"all_synced"`` (the default since issue #21): the whole
    head trains every round, in numpy, while the scored context block follows the fast one only
    every ``context_sync_rounds`` rounds, so that its output per view is computed once per sync
    (:mod:`perception.contexthead`); on 20 validation scenes it gave 1.05–1.08× the 5-minute ITB_t
    of "cells" for Random and the heuristic on both platforms, at about half the environment's
    warm steps per second (docs/BENCHMARKS.md, "the whole head online, its scored context synced").
    ``"cells"`` (the default before): the context block stays at the base model's weights and is
    cached per scene; ``hidden`` and ``out`` train. ``"all"``: the whole head through torch, its
    average taken every round (the reference; several times slower). The paper fine-tunes its SSD
    without saying which layers."""
    lr: float | None = None
    """Online learning rate of the head (Adam); None = ``DEFAULT_LR[online_layers]`` (6e-3 for
    "all_synced", 1e-2 for "cells", 3e-3 for "all"; ours, chosen on validation scenes)."""
    warmup_rounds: int = 20
    """Rounds of linear learning-rate warm-up after ``reset()``: round ``t`` steps with
    ``lr · min(1, t / warmup_rounds)``; 0 = none (ours, chosen on validation scenes: without it
    Adam's first step moves every weight by ``lr`` and AP falls below P_0, module docstring)."""
    neg_weight: float = 0.03
    """Weight of the negative cells' focal terms in the online loss (pre-training: 1). Ours,
    chosen on validation scenes: at 1 the negatives (every other object the base model detects)
    dominate the first rounds' gradient and pull AP below P_0 (module docstring)."""
    ema_decay: float = 0.85
    """Decay of the exponential moving (Polyak) average of the online weights that detects, is
    scored and is deployed: after each round ``avg ← decay·avg + (1 − decay)·fast``, where the
    fast weights take the optimiser's steps exactly as without it; 0 = detect with the fast
    weights (the paper's plain fine-tuning). Ours (issue #21, module docstring), chosen on 20
    validation scenes among 0.8, 0.85 and 0.9 at ``replay_size`` 7 (docs/BENCHMARKS.md, "trainee:
    steady rounds"): every round-steadiness bar met with margin, and faster in its first rounds than 0.9."""
    context_sync_rounds: int = 10
    """With ``online_layers = "all_synced"``: the scored context block takes the fast one's average
    every this many rounds (``avg ← avg + (1 − decay^k)(fast − avg)``), and is fixed between.
    Ours: 10 kept the whole head's gain on 20 validation scenes where 30 lost some
    (scripts/probe_context_sync.py, docs/BENCHMARKS.md)."""
    replay_size: int = 7
    """Earlier labelled views added to each round's minibatch (ours; the paper trains on one view;
    7, with ``ema_decay``, chosen on validation scenes as above: 3 before issue #21)."""
    replay_capacity: int = 64
    """Labelled views the replay remembers, newest first out of the window (ours)."""
    reg_weight: float = 1.0
    """Weight of the box-regression loss against the objectness loss (CenterNet's size weight is 0.1
    on pixel sizes; ours regresses log sizes, on a similar scale to the focal loss)."""
    score_threshold: float = 0.3
    """Detections at or above this confidence are what the agent's state draws (paper §State: SSD
    output threshold 0.3). ``detect`` returns every peak; this is for callers."""
    seed: int = 0
    """Seed of the replay draws after ``reset()`` without a seed."""
    torch_threads: int | None = 1
    """torch's intra-op threads while the trainee computes (set on entry to each of its public
    compute methods and restored on exit; None leaves them). One thread: torch runs the backbone
    once per scene and the "all" head; small ops gain nothing from more."""
    blas_threads: int | None = None
    """Threads of numpy's BLAS (OpenBLAS), which runs the "cells" learner's matrix products,
    while the trainee computes (set and restored around each public compute method, as
    ``torch_threads``; None leaves the library default, one per core). One environment alone gains
    ≈ 2× on its AP pass from both cores; give each of several environments in one machine 1
    (``curiosity bench env`` does for its vector env)."""

    def __post_init__(self) -> None:
        if self.online_layers not in ONLINE_LAYERS:
            raise ValueError(f"TraineeConfig.online_layers must be one of {ONLINE_LAYERS}, got {self.online_layers!r}")
        if self.lr is not None and not (np.isfinite(self.lr) and self.lr > 0):
            raise ValueError(f"TraineeConfig.lr must be a positive number or None, got {self.lr}")
        if self.replay_size < 0 or self.replay_capacity < self.replay_size:
            raise ValueError(f"TraineeConfig needs 0 ≤ replay_size ≤ replay_capacity, got "
                             f"{self.replay_size} and {self.replay_capacity}")
        if not (self.reg_weight >= 0 and np.isfinite(self.reg_weight)):
            raise ValueError(f"TraineeConfig.reg_weight must be ≥ 0, got {self.reg_weight}")
        if not (isinstance(self.ema_decay, (int, float)) and 0.0 <= self.ema_decay < 1.0):
            raise ValueError(f"TraineeConfig.ema_decay must be in [0, 1), got {self.ema_decay!r}")
        if not (self.neg_weight > 0 and np.isfinite(self.neg_weight)):
            raise ValueError(f"TraineeConfig.neg_weight must be > 0, got {self.neg_weight}")
        if isinstance(self.warmup_rounds, bool) or not isinstance(self.warmup_rounds, int) or self.warmup_rounds < 0:
            raise ValueError(f"TraineeConfig.warmup_rounds must be an integer ≥ 0, got {self.warmup_rounds!r}")
        if isinstance(self.context_sync_rounds, bool) or not isinstance(self.context_sync_rounds, int) \
                or self.context_sync_rounds < 1:
            raise ValueError(f"TraineeConfig.context_sync_rounds must be an integer ≥ 1, got {self.context_sync_rounds!r}")
        if not 0.0 <= self.score_threshold <= 1.0:
            raise ValueError(f"TraineeConfig.score_threshold must be in [0, 1], got {self.score_threshold}")
        for name in ("torch_threads", "blas_threads"):
            if getattr(self, name) is not None and getattr(self, name) < 1:
                raise ValueError(f"TraineeConfig.{name} must be ≥ 1 or None, got {getattr(self, name)}")

    @property
    def online_lr(self) -> float:
        """The learning rate in use: ``lr``, or the default for ``online_layers``."""
        return DEFAULT_LR[self.online_layers] if self.lr is None else float(self.lr)

    def describe(self) -> dict:
        """The online settings a log or an agent card names this trainee by (no base model: that is
        the loaded trainee's, :meth:`Trainee.describe`)."""
        return {"scored_weights": f"ema({self.ema_decay:g})" if self.ema_decay else "fast",
                "online_layers": self.online_layers, "lr": self.online_lr, "warmup_rounds": self.warmup_rounds,
                "neg_weight": self.neg_weight, "ema_decay": self.ema_decay, "replay_size": self.replay_size,
                **({"context_sync_rounds": self.context_sync_rounds} if self.online_layers == "all_synced" else {})}
