"""A corrupt, truncated or mismatched training checkpoint fails naming the file and what does not
match; a missing one says there is none."""
from __future__ import annotations

import hashlib
import json
import shutil

import numpy as np
import pytest
import torch

from policy.train.checkpoint import CheckpointError, load_checkpoint
from policy.train.loop import Trainer

from .test_training import tiny


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("ck") / "run"
    Trainer(tiny(steps=100, eval_every=10 ** 6), out, progress=False).run()
    return out


@pytest.fixture
def copy(run_dir, tmp_path):
    target = tmp_path / "run"
    shutil.copytree(run_dir, target)
    return target


def _rehash(run, name):
    """Make the manifest agree with a file we changed, so that the contents are what is checked."""
    manifest_path = run / "checkpoint" / "manifest.json"
    manifest = json.loads(manifest_path.read_text())
    data = (run / "checkpoint" / name).read_bytes()
    manifest["files"][name] = {"bytes": len(data), **({"sha256": hashlib.sha256(data).hexdigest()}
                                                      if name == "state.pt" else {})}
    manifest_path.write_text(json.dumps(manifest))


def _resume(run, **kw):
    return Trainer(tiny(steps=200, eval_every=10 ** 6, **kw), run, resume=True, progress=False)


def test_the_checkpoint_resumes(copy):
    trainer = _resume(copy)
    trainer.close()
    assert trainer.loop["env_steps"] == 100


def test_missing(tmp_path):
    with pytest.raises(CheckpointError, match=r"checkpoint/manifest\.json: no such file"):
        load_checkpoint(tmp_path)


def test_truncated_file(copy):
    path = copy / "checkpoint" / "replay.npz"
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match=rf"replay\.npz: {len(data) // 2} bytes, the manifest says {len(data)} "
                                              r"\(truncated"):
        load_checkpoint(copy)


def test_damaged_file(copy):
    path = copy / "checkpoint" / "state.pt"
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match=r"state\.pt: contents do not match the manifest's sha256"):
        load_checkpoint(copy)


def test_damaged_replay(copy):
    path = copy / "checkpoint" / "replay.npz"
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF                          # inside the views' data: the zip CRC catches it
    path.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match=r"replay\.npz: corrupt or unreadable \(BadZipFile: Bad CRC-32"):
        load_checkpoint(copy)


def test_corrupt_file_behind_a_matching_manifest(copy):
    (copy / "checkpoint" / "replay.npz").write_bytes(b"not a zip file at all")
    _rehash(copy, "replay.npz")
    with pytest.raises(CheckpointError, match=r"replay\.npz: corrupt or unreadable"):
        load_checkpoint(copy)
    (copy / "checkpoint" / "state.pt").write_bytes(b"garbage")
    _rehash(copy, "state.pt")
    with pytest.raises(CheckpointError, match=r"state\.pt: corrupt or unreadable"):
        load_checkpoint(copy)


def test_bad_manifest(copy):
    (copy / "checkpoint" / "manifest.json").write_text("{not json")
    with pytest.raises(CheckpointError, match=r"manifest\.json: unreadable manifest"):
        load_checkpoint(copy)


def test_another_runs_config(copy):
    with pytest.raises(CheckpointError, match=r"state\.pt: the checkpoint is of another run \(batch_size: the "
                                              r"checkpoint has 8, this run asks for 16\)"):
        _resume(copy, batch_size=16)


def test_network_of_another_shape(copy):
    path = copy / "checkpoint" / "state.pt"
    state = torch.load(path, weights_only=True)
    key = "lstm.weight_hh_l0"
    state["learner"]["online"][key] = torch.zeros(3, 3)
    torch.save(state, path)
    _rehash(copy, "state.pt")
    with pytest.raises(CheckpointError, match=rf"state\.pt: learner\.online\.{key} has shape \(3, 3\), this run's "
                                              r"network needs"):
        _resume(copy)


def test_replay_of_another_shape(copy):
    path = copy / "checkpoint" / "replay.npz"
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["reward"] = arrays["reward"][:, :-1]
    np.savez(path, **arrays)
    _rehash(copy, "replay.npz")
    with pytest.raises(CheckpointError, match=r"replay\.npz: replay field 'reward' is float32\[\d+, 14\], this run "
                                              r"needs float32\[\d+, 15\]"):
        _resume(copy)
