"""The project's seed split: one seed -> one scene, and disjoint ranges for each use.

Every scene is ``generate_scene(seed)``; which seeds a component may use is fixed here, so that no
evaluation scene is ever seen in training, pretraining or tuning, by construction:

* ``EVAL_SEEDS``      0 .. 9,999       final evaluation only (the paper's 50 scenes: ``PAPER_EVAL_SEEDS``);
* ``VAL_SEEDS``       10,000 .. 99,999 validation, hyper-parameter choices, early stopping;
* ``TRAIN_SEEDS``     1,000,000 .. 1,999,999  the curiosity agent's RL training (policy/);
* ``PRETRAIN_SEEDS``  2,000,000 .. 2,999,999  the trainee's pretraining (perception/);
* ``DEMO_SEED``       500,000, outside every range above: ``curiosity demo`` and the README images.

Nothing else than a seed's range decides its use; never pick "good" seeds from ``EVAL_SEEDS``.
"""
from __future__ import annotations

EVAL_SEEDS = range(0, 10_000)
PAPER_EVAL_SEEDS = EVAL_SEEDS[:50]
"""The 50 evaluation scenes of the paper's experiments (§Experiments), each with n_obs in 20..25."""
VAL_SEEDS = range(10_000, 100_000)
TRAIN_SEEDS = range(1_000_000, 2_000_000)
PRETRAIN_SEEDS = range(2_000_000, 3_000_000)
DEMO_SEED = 500_000

SPLITS = {
    "eval": EVAL_SEEDS,
    "val": VAL_SEEDS,
    "train": TRAIN_SEEDS,
    "pretrain": PRETRAIN_SEEDS,
}


def split_of(seed: int) -> str:
    """The name of the split a seed belongs to: eval, val, train, pretrain, demo or "none"."""
    if seed == DEMO_SEED:
        return "demo"
    for name, seeds in SPLITS.items():
        if seed in seeds:
            return name
    return "none"
