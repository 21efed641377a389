"""A training run's checkpoint: everything needed to go on bit-exactly, checked when read.

``DIR/checkpoint/`` holds three files:

* ``state.pt`` — a ``torch.save`` dictionary, read back with ``weights_only=True`` (it can hold no
  code): ``format`` ``"curiosity-train-state"``, ``version``, the run's ``config``, the learner (online
  and target networks, Adam's state, the update count), the actors (generators, the episode in
  progress, the sequence builders' entries), the loop's counters and generators (the replay
  sampler's, torch's), the recent episodes behind the progress figures, the metrics log's length
  and the cached baseline evaluation. Numpy arrays are stored as tensors and come back as arrays.
* ``replay.npz`` — the replay's filled rows, one uncompressed array per field plus the priorities
  (``np.savez``: zip members carry a CRC-32, checked on reading).
* ``manifest.json`` — the format, the env steps, each file's size, and the sha256 of ``state.pt``
  (the replay is guarded by its zip CRCs instead: hashing a full replay's 2.3 GB took ≈ 12 s on
  these cores, at each save and each load).

It is written to ``checkpoint.tmp/`` and renamed into place (the previous checkpoint is kept as
``checkpoint.old/`` until then), so a crash leaves the last complete checkpoint. Reading checks the
manifest, each file's size (a truncated file) and hash (a damaged one), then the contents; every
failure raises :class:`CheckpointError` naming the file and what does not match.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import zipfile
from pathlib import Path

import numpy as np
import torch

from perception.weights import read_checked

FORMAT = "curiosity-train-state"
VERSION = 1
FILES = ("state.pt", "replay.npz")


class CheckpointError(ValueError):
    """A training checkpoint that cannot be resumed: missing, truncated, damaged or of another run."""


def _storable(obj):
    """Numpy arrays (and numpy scalars) → tensors and Python numbers, recursively."""
    if isinstance(obj, np.ndarray):
        return torch.from_numpy(np.ascontiguousarray(obj).copy())
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, dict):
        return {k: _storable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return type(obj)(_storable(v) for v in obj)
    return obj


def _numpy(obj, keep: frozenset = frozenset()):
    """Tensors → numpy arrays, recursively, except under the keys in ``keep`` (network and
    optimiser states, which stay tensors)."""
    if isinstance(obj, torch.Tensor):
        return obj.numpy()
    if isinstance(obj, dict):
        return {k: (v if k in keep else _numpy(v, keep)) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_numpy(v, keep) for v in obj]
    if isinstance(obj, tuple):
        return tuple(_numpy(v, keep) for v in obj)
    return obj


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 22), b""):
            h.update(block)
    return h.hexdigest()


def _fsync(path: Path) -> None:
    with open(path, "rb") as f:
        os.fsync(f.fileno())


def checkpoint_dir(run_dir: Path) -> Path:
    return Path(run_dir) / "checkpoint"


def save_checkpoint(run_dir: Path, state: dict, replay_arrays: dict[str, np.ndarray], env_steps: int) -> Path:
    """Write the checkpoint of ``run_dir`` (see the module's docstring); its directory."""
    run_dir = Path(run_dir)
    final, tmp, old = checkpoint_dir(run_dir), run_dir / "checkpoint.tmp", run_dir / "checkpoint.old"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    torch.save({"format": FORMAT, "version": VERSION, **_storable(state)}, tmp / "state.pt")
    with open(tmp / "replay.npz", "wb") as f:
        np.savez(f, **replay_arrays)
    files = {}
    for name in FILES:
        _fsync(tmp / name)
        files[name] = {"bytes": (tmp / name).stat().st_size}
    files["state.pt"]["sha256"] = _sha256(tmp / "state.pt")
    manifest = {"format": FORMAT, "version": VERSION, "env_steps": int(env_steps), "files": files}
    (tmp / "manifest.json").write_text(json.dumps(manifest, indent=1))
    _fsync(tmp / "manifest.json")
    if final.exists():
        shutil.rmtree(old, ignore_errors=True)
        final.rename(old)
    tmp.rename(final)
    shutil.rmtree(old, ignore_errors=True)
    return final


def read_manifest(run_dir: Path) -> tuple[Path, dict]:
    """The checkpoint directory of ``run_dir`` and its manifest, checked."""
    ck = checkpoint_dir(run_dir)
    if not ck.exists() and (Path(run_dir) / "checkpoint.old").exists():
        ck = Path(run_dir) / "checkpoint.old"          # a crash between the two renames
    path = ck / "manifest.json"
    if not path.is_file():
        raise CheckpointError(f"{path}: no such file (no checkpoint in {run_dir}: "
                              f"'curiosity train --out DIR' writes one)")
    try:
        manifest = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"{path}: unreadable manifest ({exc})") from exc
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not a curiosity training checkpoint manifest")
    if manifest.get("version") != VERSION:
        raise CheckpointError(f"{path}: checkpoint format version {manifest.get('version')}, this code reads {VERSION}")
    files = manifest.get("files")
    if not isinstance(files, dict) or sorted(files) != sorted(FILES):
        raise CheckpointError(f"{path}: the manifest lists {sorted(files) if isinstance(files, dict) else files}, "
                              f"expected {sorted(FILES)}")
    return ck, manifest


def load_checkpoint(run_dir: Path) -> tuple[dict, dict[str, np.ndarray]]:
    """The state and the replay arrays of ``run_dir``'s checkpoint; :class:`CheckpointError` naming
    the file and what is wrong otherwise."""
    ck, manifest = read_manifest(run_dir)
    for name, want in manifest["files"].items():
        path = ck / name
        if not path.is_file():
            raise CheckpointError(f"{path}: missing (the manifest lists it)")
        size = path.stat().st_size
        if size != want.get("bytes"):
            raise CheckpointError(f"{path}: {size} bytes, the manifest says {want.get('bytes')} (truncated or "
                                  f"overwritten)")
        if "sha256" in want and _sha256(path) != want["sha256"]:
            raise CheckpointError(f"{path}: contents do not match the manifest's sha256 (the file is damaged)")
    path = ck / "state.pt"
    state = read_checked(path, FORMAT, VERSION, CheckpointError, "curiosity training state",
                         "the checkpoint lacks its state")
    for key in ("config", "learner", "actors", "loop"):
        if key not in state:
            raise CheckpointError(f"{path}: no {key!r} in the training state")
    state = _numpy(state, keep=frozenset({"learner"}))
    path = ck / "replay.npz"
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {name: z[name] for name in z.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise CheckpointError(f"{path}: corrupt or unreadable ({type(exc).__name__}: {exc})") from exc
    state["_dir"] = str(ck)
    return state, arrays
