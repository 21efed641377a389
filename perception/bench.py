"""Trainee benchmark: how fast it learns, how fast it runs, how well it tracks (issue #3).

Over ``--scenes`` held-out scenes (default 20, the first of EVAL_SEEDS; ``--split val`` for
tuning) with the shipped base model:

* ``p0_median``: AP of the base model over all 180 views;
* ``rounds_to_085_median``: rounds of the oracle schedule (see perception/study.py) until AP over
  all views ≥ 0.85, checked every 10 rounds, up to ``--max-rounds`` (inf if never; the share that
  got there is ``rounds_to_085_reached``);
* the first rounds of the same oracle runs (issue #9), AP checked after every one of the first 10:
  ``early_dip_median`` (per scene P_0 minus the lowest AP after rounds 1..10, 0 when it never
  falls below P_0; ``early_dip_max`` the worst scene, ``early_dip_share`` the share of scenes
  whose dip exceeds 0.02) and ``ap_after_1_median``, ``ap_after_3_median``, ``ap_after_10_median``;
* ``diversity_gain``: median AP gain after 50 rounds spread over 10 views over the median gain
  after 50 rounds on one view; ``diversity_diff``: median per-scene difference of the two gains;
* ``confusor_in_view``: share of views in which at least one confusor is visible;
* timings, each the median over the scenes of its per-scene median over ``--repeats`` calls:
  ``t_train_ms`` (a round from a frame) and ``t_train_cached_ms``; ``eval30_ms``/``eval180_ms``: AP
  over 30/180 views on the cached path (head, decoding and AP; what an environment step pays),
  ``*_full_ms`` the same from frames (backbone included), ``eval180_loop_ms`` the baseline that
  detects view by view from frames and then scores, and ``eval180_loop_ratio`` = loop / full;
* ``track_stay``/``track_orbit``/``track_radial``: tracking survival after one move (and
  ``*_lost``, ``*_wrong``: gave up, or kept a box that misses the subject).
"""
from __future__ import annotations

import argparse
import time

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:              # imported where used: `curiosity --help` must not load torch
    from perception import study


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenes", type=int, default=20, help="held-out scenes (default 20)")
    parser.add_argument("--split", choices=("eval", "val"), default="eval",
                        help="seed split: eval (reported figures) or val (tuning); default eval")
    parser.add_argument("--max-rounds", type=int, default=400, help="oracle rounds cap (default 400)")
    parser.add_argument("--repeats", type=int, default=30, help="timing repeats (default 30)")
    parser.add_argument("--weights", default=None, help="base weights file (default: the shipped one)")
    parser.add_argument("--lr", type=float, default=None, help="online learning rate (default: TraineeConfig's, 1e-2 for cells, 3e-3 for all, 6e-3 for all_synced)")
    parser.add_argument("--warmup-rounds", type=int, default=None,
                        help="rounds of linear lr warm-up after a reset (default: TraineeConfig's, 20)")
    parser.add_argument("--neg-weight", type=float, default=None,
                        help="weight of the negative cells in the online loss (default: TraineeConfig's, 0.03)")
    parser.add_argument("--ema-decay", type=float, default=None,
                        help="decay of the averaged weights that detect (default: TraineeConfig's, 0.85; "
                             "0 = the fast weights, the paper's plain fine-tuning)")
    parser.add_argument("--replay-size", type=int, default=None,
                        help="earlier labelled views in each round's minibatch (default: TraineeConfig's, 7)")
    parser.add_argument("--stride", type=int, choices=(4, 8), default=None,
                        help="detector output stride (default 4; 8 needs --weights of a stride-8 base model)")
    parser.add_argument("--online-layers", choices=("all", "all_synced", "cells"), default=None,
                        help="head layers trained online (default: TraineeConfig's): cells (the context block "
                             "frozen and cached per scene), all (the whole head, through torch) or all_synced "
                             "(the whole head in numpy, the scored context block synced every k rounds)")
    parser.add_argument("--context-sync-rounds", type=int, default=None,
                        help="with all_synced: rounds between syncs of the scored context block (default: TraineeConfig's, 10)")


def _median_ms(fn, repeats: int) -> float:
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times) * 1e3)


def timings(trainee, scene: study.SceneData, repeats: int) -> dict:
    """Median times of a training round and of AP over 30 and 180 views (plain, cached, loop)."""
    cache = trainee.prepare_views(scene.rgb)
    vis = np.flatnonzero(scene.visible)
    rng = np.random.default_rng(0)
    trainee.reset()
    v = iter(np.resize(vis, 10 * repeats + 10))
    t_train = _median_ms(lambda: (lambda i: trainee.train_round(scene.rgb[i], scene.box[i]))(next(v)), repeats)
    t_train_c = _median_ms(lambda: (lambda i: trainee.train_round_cached(cache, i, scene.box[i]))(next(v)), repeats)
    v30 = np.sort(rng.choice(len(scene.box), 30, replace=False))
    if not scene.visible[v30].any():
        v30[0] = vis[0]
    allv = np.arange(len(scene.box))
    out = {"t_train_ms": t_train, "t_train_cached_ms": t_train_c,
           "eval30_ms": _median_ms(lambda: trainee.average_precision_cached(cache, v30, scene.box[v30]), repeats),
           "eval30_full_ms": _median_ms(lambda: trainee.average_precision(scene.rgb[v30], scene.box[v30]),
                                        max(3, repeats // 5)),
           "eval180_ms": _median_ms(lambda: trainee.average_precision_cached(cache, allv, scene.box), repeats)}
    few = max(3, repeats // 5)
    out["eval180_full_ms"] = _median_ms(lambda: trainee.average_precision(scene.rgb, scene.box), few)

    from perception.metrics import average_precision

    def loop() -> float:
        dets = [trainee.detect(frame) for frame in scene.rgb]
        return average_precision([d[0] for d in dets], [d[1] for d in dets], scene.box)
    out["eval180_loop_ms"] = _median_ms(loop, few)
    out["eval180_loop_ratio"] = out["eval180_loop_ms"] / out["eval180_full_ms"]
    # the loop's per-view head batches may differ from the batched head in the last bit only
    out["eval180_loop_ap_diff"] = abs(loop() - trainee.average_precision_cached(cache, allv, scene.box))
    trainee.reset()
    return out


def trainee_config(args: argparse.Namespace):
    """The :class:`~perception.trainee.TraineeConfig` the arguments ask for (the shipped defaults
    where an argument is left out)."""
    import dataclasses

    from perception.trainee import TraineeConfig
    cfg = TraineeConfig()
    fields = {"weights_path": str(args.weights) if args.weights else None, "lr": args.lr,
              "online_layers": args.online_layers, "warmup_rounds": args.warmup_rounds,
              "neg_weight": args.neg_weight, "ema_decay": args.ema_decay, "replay_size": args.replay_size,
              "context_sync_rounds": getattr(args, "context_sync_rounds", None)}
    cfg = dataclasses.replace(cfg, **{k: v for k, v in fields.items() if v is not None})
    if args.stride is not None:
        cfg = dataclasses.replace(cfg, detector=dataclasses.replace(cfg.detector, out_stride=args.stride))
    return cfg


def run(args: argparse.Namespace) -> dict:
    from perception import study
    from perception.trainee import Trainee
    if args.scenes < 1 or args.max_rounds < 50 or args.repeats < 1:
        raise ValueError("need --scenes ≥ 1, --max-rounds ≥ 50, --repeats ≥ 1")
    cfg = trainee_config(args)
    trainee = Trainee(cfg)
    seeds = study.split_seeds(args.split)[:args.scenes]
    every = 10
    p0, r085, gain10, gain1, conf, dip, after = [], [], [], [], [], [], {1: [], 3: [], 10: []}
    oracle = []
    track = {m: np.zeros(3, int) for m in study.MOVES}
    times: list[dict] = []
    for scene in study.load_scenes(seeds):
        cache = trainee.prepare_views(scene.rgb)
        aps = study.ap_at(trainee, cache, scene, study.oracle_schedule(scene, args.max_rounds, 0),
                          np.arange(args.max_rounds + 1))     # AP after every round
        oracle.append(aps)
        early, curve = aps[1:11], aps[::every]
        p0.append(curve[0])
        r085.append(study.rounds_to(curve, every, 0.85))
        dip.append(study.early_dip(early, curve[0]))
        for r in after:
            after[r].append(early[r - 1])
        spread = study.ap_curve(trainee, cache, scene, study.spread_schedule(scene, 10, 50, 0), 50)
        one = study.ap_curve(trainee, cache, scene, study.one_view_schedule(scene, 50), 50)
        gain10.append(spread[-1] - spread[0])
        gain1.append(one[-1] - one[0])
        conf.append(study.confusor_share(scene))
        for move, counts in study.tracking_trials(scene).items():
            track[move] += counts
        times.append(timings(trainee, scene, args.repeats))
    gain10, gain1 = np.asarray(gain10), np.asarray(gain1)
    figures = {
        "scenes": len(p0), "split": args.split, "online_layers": cfg.online_layers, "lr": cfg.online_lr,
        "warmup_rounds": cfg.warmup_rounds, "neg_weight": cfg.neg_weight, "ema_decay": cfg.ema_decay,
        "replay_size": cfg.replay_size, "out_stride": cfg.detector.out_stride,
        "p0_median": float(np.median(p0)),
        "rounds_to_085_median": float(np.median(r085)),
        "rounds_to_085_reached": float(np.mean(np.isfinite(r085))),
        "early_dip_median": float(np.median(dip)),
        "early_dip_max": float(np.max(dip)),
        "early_dip_share": float(np.mean(np.asarray(dip) > 0.02)),
        "early_dip_p90": float(np.percentile(dip, 90)),
        **{f"ap_after_{r}_median": float(np.median(v)) for r, v in after.items()},
        "gain_10views_median": float(np.median(gain10)),
        "gain_1view_median": float(np.median(gain1)),
        "diversity_gain": float(np.median(gain10) / np.median(gain1)) if np.median(gain1) > 0 else float("inf"),
        "diversity_diff": float(np.median(gain10 - gain1)),
        "ap_after_50_1view_min": float(np.min(np.asarray(p0) + gain1)),
        "confusor_in_view": float(np.mean(conf)),
        **{f"oracle_{k}": v for k, v in study.round_figures(oracle).items()},
    }
    figures.update({key: float((np.max if key.endswith("_diff") else np.median)([t[key] for t in times]))
                    for key in times[0]})
    for move, (ok, lost, wrong) in track.items():
        n = max(ok + lost + wrong, 1)
        figures[f"track_{move}"] = ok / n
        figures[f"track_{move}_lost"] = lost / n
        figures[f"track_{move}_wrong"] = wrong / n
    return figures
