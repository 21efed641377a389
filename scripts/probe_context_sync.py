"""Probe, VALIDATION seeds only: does the whole head's online gain survive a cheap schedule?

With ``online_layers = "all"`` (the whole head trains online) the heuristic's 5-minute ITB_t is
~1.08x the shipped "cells" trainee's on VAL_SEEDS[:20], at 3-4x the wall time: each round changes
the context block, so every AP pass recomputes it over every view (docs/BENCHMARKS.md, "what else
moves the heuristic's five minutes"). Here the fast weights train the whole head every round as
there, but the *scored* head's context block follows the fast one only every K-th round (its
average taken with ``1 - decay**K``, the same time constant), so between syncs the scored context
output of a view can be reused. The per-cell layers are averaged every round by the trainee's own round.

The schedule it measured is now the trainee's default, built in (``online_layers = "all_synced"``,
perception/contexthead.py); this script stays as the record of the probe that chose k. It is a
measurement, not the trainee: it patches one Trainee instance (``_train_step`` wrapped to undo the context block's
average between syncs, ``detect_dense_cached``'s context block through a per-slot memo that ``copy_view``
invalidates). K = 1 is the whole head as shipped under "all".

    MUJOCO_GL=egl .venv/bin/python scripts/probe_context_sync.py [--scenes 20] [--k 1 --k 10 ...]
        [--platform A] [--policy heuristic] [--lr 0.006]

Prints one JSON line per (K, platform, policy), as scripts/validate_trainee.py does (``k`` added).
"""
from __future__ import annotations

import argparse
import sys


def patch(trainee, k: int) -> None:
    """Make ``trainee`` ("all", EMA > 0) sync its scored context block every ``k``-th round."""
    import numpy as np
    import torch

    from perception.detector import decode_numpy

    head, fast = trainee.head, trainee._fast_head
    assert fast is not head, "the probe needs ema_decay > 0 and online_layers 'all'"
    ctx_params = [(a, f) for (n, a), f in zip(head.named_parameters(), fast.parameters()) if n.startswith("ctx_")]
    decay = trainee.cfg.ema_decay
    state = {"version": 0}
    memo: dict = {}                                    # cache key -> (context [V, L, C], slot versions [V])

    train_step_all = trainee._train_step

    def train_step(x, box):
        """The trainee's own round, then its context block's average undone except every k-th round."""
        kept = [avg.detach().clone() for avg, _ in ctx_params]
        loss = train_step_all(x, box)              # steps the fast head and averages every parameter
        with torch.no_grad():
            for (avg, _), old in zip(ctx_params, kept):
                avg.copy_(old)
            if trainee.rounds % k == 0:
                for avg, f in ctx_params:
                    avg.lerp_(f, 1.0 - decay ** k)
                state["version"] += 1
        return loss

    def context_of(cache, idx):
        key = (id(cache), cache.features.data_ptr(), tuple(cache.features.shape))
        if key not in memo:
            v = cache.features.shape[0]
            if len(memo) > 8:
                memo.clear()
            memo[key] = [None, np.full(v, -1)]
        entry = memo[key]
        stale = idx[entry[1][idx] != state["version"]]
        if len(stale):
            with torch.inference_mode():
                ctx = head.context(cache.features.index_select(0, torch.from_numpy(stale)))
            if entry[0] is None:
                entry[0] = torch.empty((cache.features.shape[0],) + tuple(ctx.shape[1:]))
            entry[0][torch.from_numpy(stale)] = ctx
            entry[1][stale] = state["version"]
        return entry[0][torch.from_numpy(idx)]

    def detect_dense_cached(cache, view_indices):
        trainee._check_cache(cache)
        idx = trainee._indices(cache, view_indices)
        with torch.inference_mode():
            return decode_numpy(head.cells(context_of(cache, idx)).numpy(), trainee.cfg.detector)

    original_copy = trainee.copy_view

    def copy_view(dst, slot, src, view_index):
        original_copy(dst, slot, src, view_index)
        for key, entry in memo.items():
            if key[0] == id(dst):
                entry[1][slot] = -1

    def reset(seed=None, _orig=trainee.reset):
        _orig(seed)
        state["version"] += 1                          # the head is the base model's again

    trainee._train_step = train_step
    trainee.detect_dense_cached = detect_dense_cached
    trainee.copy_view = copy_view
    trainee.reset = reset


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=20, help="the first N validation seeds (default 20)")
    parser.add_argument("--seconds", type=float, default=300.0)
    parser.add_argument("--k", type=int, action="append", default=None, help="sync period in rounds (default 1 and 10)")
    parser.add_argument("--platform", action="append", choices=("A", "B"), default=None, help="default A")
    parser.add_argument("--policy", action="append", choices=("random", "heuristic"), default=None, help="default heuristic")
    parser.add_argument("--lr", type=float, default=0.006, help="the whole head's online lr (default 6e-3)")
    args = parser.parse_args(argv)

    from validate_trainee import play              # scripts/ is on the path of a script run from it
    for k in args.k or [1, 10]:
        play({"online_layers": "all", "lr": args.lr}, args.platform or ["A"], args.policy or ["heuristic"],
             args.scenes, args.seconds, prepare=lambda env, k=k: patch(env.trainee, k), label={"k": k})
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
