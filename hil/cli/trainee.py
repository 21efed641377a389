"""``curiosity trainee``: pre-train the base detector, plot learning curves.

* ``curiosity trainee pretrain [--scenes N] [--steps N] [--out PATH] [--work-dir DIR] [--fresh]``
  renders pre-training scenes (PRETRAIN_SEEDS only), trains the detector with progress bars,
  checkpoints into the work directory and resumes from it when rerun, then writes the base
  weights (default: the shipped ``perception/weights/base.pt``).
* ``curiosity trainee curve [--scenes N] [--rounds N] [--out-dir DIR]`` plots, per subject type,
  AP over all 180 views against training rounds for the oracle schedule and for one fixed view.
"""
from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("trainee", help="pre-train the trainee's base detector; plot its learning curves",
                            description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    actions = parser.add_subparsers(dest="trainee_action", metavar="ACTION")
    actions.required = True

    p = actions.add_parser("pretrain", help="pre-train the base detector on generated scenes (resumable)",
                           description="Pre-train the base detector on PRETRAIN_SEEDS scenes: every object "
                           "(obstructions, subject, confusors) is a positive, plus a colour auxiliary, so the "
                           "base model detects objects but not which one is the subject (see "
                           "perception/pretrain.py). Rerunning resumes from the work directory's checkpoint.")
    p.add_argument("--scenes", type=int, default=None, help="pre-training scenes (default 200)")
    p.add_argument("--steps", type=int, default=None, help="optimiser steps (default 5000)")
    p.add_argument("--views", type=int, default=None, help="views drawn per scene (default 60)")
    p.add_argument("--seed", type=int, default=None, help="seed of draws and initial weights (default 0)")
    p.add_argument("--out", type=Path, default=None, help="weights file to write (default: the shipped base.pt)")
    p.add_argument("--work-dir", type=Path, default=None,
                   help="rendered scenes and checkpoints (default ~/.cache/curiosity/pretrain)")
    p.add_argument("--fresh", action="store_true", help="ignore an existing checkpoint and start over")
    p.set_defaults(func=_pretrain)

    c = actions.add_parser("curve", help="plot AP against training rounds per subject type",
                           description="Per subject type, AP over all 180 views against training rounds, for the "
                           "oracle schedule (views spread over the disk) and for one fixed view, averaged over "
                           "held-out scenes. Writes docs/images/ap_curve_<type>.png.")
    c.add_argument("--scenes", type=int, default=3, help="scenes per subject type (default 3)")
    c.add_argument("--rounds", type=int, default=300, help="training rounds (default 300)")
    c.add_argument("--split", choices=("eval", "val"), default="eval", help="seed split of the scenes (default eval)")
    c.add_argument("--out-dir", type=Path, default=Path("docs/images"), help="where the PNGs go (default docs/images)")
    c.set_defaults(func=_curve)


def _pretrain(args: argparse.Namespace) -> int:
    from hil.cli import UsageError
    from perception.pretrain import PretrainConfig, pretrain
    from perception.weights import BASE_WEIGHTS
    overrides = {k: v for k, v in (("n_scenes", args.scenes), ("steps", args.steps),
                                   ("views_per_scene", args.views), ("seed", args.seed)) if v is not None}
    try:
        cfg = PretrainConfig(**overrides)
        summary = pretrain(cfg, out=args.out or BASE_WEIGHTS, work_dir=args.work_dir, fresh=args.fresh)
    except ValueError as exc:
        raise UsageError(str(exc)) from exc
    print(f"wrote {summary['out']}: {summary['steps']} steps on {summary['images']} images, "
          f"detection loss {summary['det_loss']:.3f}, colour loss {summary['colour_loss']:.3f}")
    return 0


def _curve(args: argparse.Namespace) -> int:
    from hil.cli import UsageError
    from perception.study import plot_curves
    if args.scenes < 1 or args.rounds < 10:
        raise UsageError("--scenes must be ≥ 1 and --rounds ≥ 10")
    for path in plot_curves(args.scenes, args.rounds, args.split, args.out_dir):
        print(f"wrote {path}")
    return 0
