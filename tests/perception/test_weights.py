"""Weights files: round trip, and a corrupt or mismatched file fails naming the file and the problem."""
from __future__ import annotations

import dataclasses

import pytest
import torch

from perception.detector import Backbone, DetectorConfig, Head
from perception.trainee import Trainee, TraineeConfig
from perception.weights import BASE_WEIGHTS, WeightsError, save_weights


def _save(path, cfg: DetectorConfig, seed: int = 0, **overrides):
    torch.manual_seed(seed)
    bb, hd = Backbone(cfg), Head(cfg)
    backbone, head = bb.state_dict(), hd.state_dict()
    backbone.update(overrides.pop("backbone", {}))
    head.update(overrides.pop("head", {}))
    return save_weights(path, overrides.pop("arch", cfg.arch()), backbone, head, {"note": "test"}), bb, hd


def test_round_trip_loads_the_same_tensors(tmp_path):
    cfg = DetectorConfig()
    path, bb, hd = _save(tmp_path / "w.pt", cfg)
    t = Trainee(TraineeConfig(weights_path=str(path)))
    for a, b in zip(bb.state_dict().values(), t.backbone.state_dict().values()):
        assert torch.equal(a, b)
    for a, b in zip(hd.state_dict().values(), t.head.state_dict().values()):
        assert torch.equal(a, b)
    assert t.meta["note"] == "test" and t.meta["source"] == str(path)
    assert not list(tmp_path.glob(".*.tmp"))  # atomic write leaves no temporary behind


def test_missing_file_names_it_and_says_what_to_do(tmp_path):
    path = tmp_path / "nope.pt"
    with pytest.raises(WeightsError, match=r"nope\.pt.*curiosity trainee pretrain"):
        Trainee(TraineeConfig(weights_path=str(path)))


@pytest.mark.parametrize("damage", ["garbage", "truncated", "empty"])
def test_corrupt_file_names_the_file(tmp_path, damage):
    path, _, _ = _save(tmp_path / "w.pt", DetectorConfig())
    data = path.read_bytes()
    path.write_bytes({"garbage": b"not a torch file at all" * 10, "truncated": data[: len(data) // 2],
                      "empty": b""}[damage])
    with pytest.raises(WeightsError, match=r"w\.pt: corrupt or unreadable"):
        Trainee(TraineeConfig(weights_path=str(path)))


def test_architecture_mismatch_names_the_field(tmp_path):
    path, _, _ = _save(tmp_path / "small.pt", DetectorConfig(feat_channels=16, head_hidden=16))
    with pytest.raises(WeightsError, match=r"small\.pt: architecture mismatch \(feat_channels: file 16 vs config 48"):
        Trainee(TraineeConfig(weights_path=str(path)))


def test_tensor_shape_mismatch_names_the_tensor(tmp_path):
    cfg = DetectorConfig()
    path, _, _ = _save(tmp_path / "w.pt", cfg, head={"out.weight": torch.zeros(4, cfg.head_hidden)})
    with pytest.raises(WeightsError, match=r"w\.pt: head\.out\.weight has shape \(4, 48\), this detector needs \(5, 48\)"):
        Trainee(TraineeConfig(weights_path=str(path)))


def test_missing_tensor_and_nan_values_are_named(tmp_path):
    cfg = DetectorConfig()
    torch.manual_seed(0)
    backbone = Backbone(cfg).state_dict()
    del backbone["conv1.bias"]
    path = save_weights(tmp_path / "m.pt", cfg.arch(), backbone, Head(cfg).state_dict())
    with pytest.raises(WeightsError, match=r"m\.pt: backbone tensors .*missing \['conv1.bias'\]"):
        Trainee(TraineeConfig(weights_path=str(path)))
    head = Head(cfg).state_dict()
    head["hidden.bias"] = torch.full_like(head["hidden.bias"], float("nan"))
    path = save_weights(tmp_path / "n.pt", cfg.arch(), Backbone(cfg).state_dict(), head)
    with pytest.raises(WeightsError, match=r"n\.pt: head\.hidden\.bias holds NaN"):
        Trainee(TraineeConfig(weights_path=str(path)))


def test_not_a_detector_file(tmp_path):
    path = tmp_path / "other.pt"
    torch.save({"hello": torch.zeros(3)}, path)
    with pytest.raises(WeightsError, match=r"other\.pt: not a curiosity detector weights file"):
        Trainee(TraineeConfig(weights_path=str(path)))
    assert issubclass(WeightsError, ValueError)


def test_shipped_base_model_loads_by_default_and_is_small():
    assert BASE_WEIGHTS.is_file(), "perception/weights/base.pt is missing: run 'curiosity trainee pretrain'"
    assert BASE_WEIGHTS.stat().st_size <= 10 * 2**20
    t = Trainee()
    assert t.meta["source"] == str(BASE_WEIGHTS)
    assert t.meta.get("split") == "pretrain"  # made from pretraining seeds only
    assert t.meta["seeds"].startswith("PRETRAIN_SEEDS[")
    # decoding settings are not part of the architecture: changing them keeps the file usable
    t2 = Trainee(dataclasses.replace(TraineeConfig(), detector=dataclasses.replace(DetectorConfig(), top_k=20)))
    assert all(torch.equal(a, b) for a, b in zip(t.head_state(), t2.head_state()))
