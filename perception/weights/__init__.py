"""Detector weights files: the shipped base model and the checked reader and writer for them.

A weights file is a ``torch.save`` of a plain dictionary (read back with ``weights_only=True``,
so it can hold no code)::

    {"format": "curiosity-detector", "version": 1,
     "arch": DetectorConfig.arch(),          # must equal the reader's configuration
     "backbone": state_dict, "head": state_dict,
     "meta": {...}}                           # how it was made: seeds, steps, losses

``base.pt`` beside this module is the base model that ``curiosity trainee pretrain`` produced
(see perception/pretrain.py and the README); the trainee loads it by default. Files are written
atomically (a temporary file renamed over the target), so a crash never leaves half a file.
"""
from __future__ import annotations

from pathlib import Path

import torch

from logs.files import atomic_write

FORMAT = "curiosity-detector"
VERSION = 1
BASE_WEIGHTS = Path(__file__).with_name("base.pt")
"""The shipped base model (the paper's pre-trained detector, §Trainee)."""


class WeightsError(ValueError):
    """A weights file that cannot be used: missing, corrupt, or made for another architecture."""


def save_weights(path: str | Path, arch: dict, backbone: dict, head: dict, meta: dict | None = None) -> Path:
    """Write a weights file atomically and return its path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {"format": FORMAT, "version": VERSION, "arch": dict(arch),
               "backbone": {k: v.detach().clone().contiguous() for k, v in backbone.items()},
               "head": {k: v.detach().clone().contiguous() for k, v in head.items()},
               "meta": dict(meta or {})}
    return atomic_write(path, lambda f: torch.save(payload, f))


def check_state(path: Path, part: str, got: dict, expected: dict, error: type[ValueError] = WeightsError,
                what: str = "this detector") -> None:
    """Raise ``error`` naming ``path`` unless ``got`` has exactly ``expected``'s tensor names,
    shapes and dtypes, with finite values (shared by the detector and agent files)."""
    missing = sorted(set(expected) - set(got))
    unexpected = sorted(set(got) - set(expected))
    if missing or unexpected:
        raise error(f"{path}: {part} tensors do not match {what} (missing {missing}, unexpected {unexpected})")
    for key, ref in expected.items():
        value = got[key]
        if not isinstance(value, torch.Tensor):
            raise error(f"{path}: {part}.{key} is not a tensor")
        if tuple(value.shape) != tuple(ref.shape):
            raise error(f"{path}: {part}.{key} has shape {tuple(value.shape)}, {what} needs {tuple(ref.shape)}")
        if value.dtype != ref.dtype:
            raise error(f"{path}: {part}.{key} has dtype {value.dtype}, expected {ref.dtype}")
        if not torch.isfinite(value).all():
            raise error(f"{path}: {part}.{key} holds NaN or infinite values")


def read_checked(path: Path, fmt: str, version: int, error: type[ValueError], description: str,
                 missing_hint: str) -> dict:
    """Load a ``torch.save`` dictionary (``weights_only``: it can hold no code) and check its
    ``format`` and ``version`` fields; raise ``error`` naming the file and the problem
    (``description`` names the kind of file, ``missing_hint`` says how to make one)."""
    if not path.is_file():
        raise error(f"{path}: no such file ({missing_hint})")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several types for a damaged file
        raise error(f"{path}: corrupt or unreadable file ({type(exc).__name__}: {exc})") from exc
    if not isinstance(payload, dict) or payload.get("format") != fmt:
        raise error(f"{path}: not a {description} file")
    if payload.get("version") != version:
        raise error(f"{path}: {fmt} format version {payload.get('version')}, this code reads {version}")
    return payload


def load_weights(path: str | Path, arch: dict, backbone_template: dict, head_template: dict) -> dict:
    """Read and check a weights file against the expected architecture and tensor shapes.

    Returns the payload (``backbone``, ``head``, ``meta``...). Raises :class:`WeightsError` naming
    the file and what is wrong: missing, unreadable, not a detector file, another version, another
    architecture (field by field), or tensors of the wrong name, shape, dtype or value.
    """
    path = Path(path)
    payload = read_checked(path, FORMAT, VERSION, WeightsError, "curiosity detector weights",
                           "run 'curiosity trainee pretrain' to make one")
    got_arch = payload.get("arch")
    if not isinstance(got_arch, dict):
        raise WeightsError(f"{path}: no architecture record")
    diffs = [f"{k}: file {got_arch.get(k)!r} vs config {v!r}" for k, v in arch.items() if got_arch.get(k) != v]
    diffs += [f"{k}: file {got_arch[k]!r}, unknown here" for k in got_arch if k not in arch]
    if diffs:
        raise WeightsError(f"{path}: architecture mismatch ({'; '.join(diffs)})")
    for part, template in (("backbone", backbone_template), ("head", head_template)):
        state = payload.get(part)
        if not isinstance(state, dict):
            raise WeightsError(f"{path}: no {part} tensors")
        check_state(path, part, state, template)
    payload.setdefault("meta", {})
    return payload
