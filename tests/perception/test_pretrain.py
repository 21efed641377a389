"""Pre-training on one small real scene: it checkpoints, resumes to the same weights as an
uninterrupted run, writes a loadable base model, and refuses a checkpoint of another config."""
from __future__ import annotations

import dataclasses

import pytest
import torch

from perception.pretrain import PretrainConfig, pretrain
from perception.trainee import Trainee, TraineeConfig

CFG = PretrainConfig(n_scenes=1, views_per_scene=8, steps=6, batch_size=4, checkpoint_every=2)


def test_resume_gives_the_same_weights_as_one_run(tmp_path):
    whole = pretrain(CFG, out=tmp_path / "a.pt", work_dir=tmp_path / "a", progress=False)
    assert whole["steps"] == 6
    part = pretrain(CFG, out=tmp_path / "b.pt", work_dir=tmp_path / "b", progress=False, stop_after_steps=3)
    assert part["stopped"] and not (tmp_path / "b.pt").exists()
    resumed = pretrain(CFG, out=tmp_path / "b.pt", work_dir=tmp_path / "b", progress=False)
    assert resumed["steps"] == 6
    a = Trainee(TraineeConfig(weights_path=str(tmp_path / "a.pt")))
    b = Trainee(TraineeConfig(weights_path=str(tmp_path / "b.pt")))
    for x, y in zip(list(a.backbone.parameters()) + list(a.head.parameters()),
                    list(b.backbone.parameters()) + list(b.head.parameters())):
        assert torch.equal(x, y)
    assert a.meta["split"] == "pretrain" and a.meta["steps"] == 6
    with pytest.raises(ValueError, match="checkpoint was made with another configuration"):
        pretrain(dataclasses.replace(CFG, lr=1e-3), out=tmp_path / "c.pt", work_dir=tmp_path / "b", progress=False)


def test_bad_config_raises():
    with pytest.raises(ValueError, match="subject_positive_frac"):
        PretrainConfig(subject_positive_frac=1.5)
    with pytest.raises(ValueError, match="views_per_scene"):
        PretrainConfig(views_per_scene=181)
