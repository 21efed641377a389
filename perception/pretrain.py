"""Pre-training the base model (``curiosity trainee pretrain``): the paper's "pre-trained SSD".

The paper fine-tunes a COCO-pretrained SSD that had never been taught the subject (COCO has no
cube or capsule class): general visual features, no idea what to detect. Ours is trained on
generated scenes from ``PRETRAIN_SEEDS`` only (never an evaluation, validation or RL-training
seed) with this choice of targets:

* **positives: every object**: the obstructions (8 types, none a subject type), the subject and
  the confusors, boxed from the renderer's instance masks (at least ``truth.min_visible_px``
  pixels; smaller slivers are ignored, no loss on their cells). The base model is a generic
  object detector: it boxes the subject well, and just as eagerly the 20-25 obstructions and
  the two confusors, so it does not know *which* object is the subject and P_0 is low (median
  0.12 on 20 validation scenes). ``subject_positive_frac`` < 1 ignores the subject-type objects in
  the other scenes instead: at 0.3 the base model hardly ever ranked the subject (P_0 ≈ 0.002 on
  6 validation scenes), which leaves the agent no early reward. Subject types alone as positives
  gave AP ≈ 0.7 before any online training (issue #3): nothing left to learn.
* an **auxiliary colour target**: a linear layer (dropped after pre-training) regresses each
  cell's mean RGB from the features, so the frozen features keep hue, the only cue that tells the
  subject from its confusors.

Images are a seeded random subset of each scene's disk views, flipped left-right at random.
Progress is shown with tqdm; rendered scenes and checkpoints live in ``work_dir`` and a rerun
resumes from them (``fresh=True`` starts over). The result is written atomically to ``out``.
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from logs.files import atomic_write
from perception.detector import Backbone, DetectorConfig, Head, detection_loss, frames_to_tensor, make_targets, to_cells
from perception.weights import BASE_WEIGHTS, save_weights


@dataclass(frozen=True)
class PretrainConfig:
    """Parameters of pre-training (all ours: the paper used an off-the-shelf COCO SSD)."""

    n_scenes: int = 200
    """Scenes, the first of ``PRETRAIN_SEEDS`` (rendering takes ~0.5 s each on these cores)."""
    views_per_scene: int = 60
    """Disk views drawn per scene (seeded): variety over scenes matters more than all 180 views."""
    steps: int = 5000
    """Optimiser steps (Adam, cosine-decayed learning rate)."""
    batch_size: int = 32
    lr: float = 2e-3
    """Peak learning rate (Adam)."""
    weight_decay: float = 1e-4
    subject_positive_frac: float = 1.0
    """Share of scenes whose subject and confusors are positives (elsewhere ignored); 1 = every
    object is a positive (see the module docstring for what lower values gave)."""
    colour_weight: float = 1.0
    """Weight of the auxiliary per-cell colour regression (keeps hue in the frozen features)."""
    checkpoint_every: int = 250
    """Steps between checkpoints in ``work_dir``."""
    seed: int = 0
    """Seed of view draws, flips, batches and initial weights."""
    detector: DetectorConfig = field(default_factory=DetectorConfig)
    """Architecture to pre-train (the trainee's ``TraineeConfig.detector`` must match it)."""
    threads: int = 1
    """torch threads while pre-training. One: on these shared cores two threads ran 13 steps/s
    alone but fell to 1-3 steps/s whenever another process ran (OpenMP spin-waits)."""

    def __post_init__(self) -> None:
        for name in ("n_scenes", "views_per_scene", "steps", "batch_size", "checkpoint_every", "threads"):
            if getattr(self, name) < 1:
                raise ValueError(f"PretrainConfig.{name} must be at least 1, got {getattr(self, name)}")
        if self.views_per_scene > 180:
            raise ValueError(f"PretrainConfig.views_per_scene must be at most 180, got {self.views_per_scene}")
        if not 0.0 <= self.subject_positive_frac <= 1.0:
            raise ValueError(f"PretrainConfig.subject_positive_frac must be in [0, 1], got {self.subject_positive_frac}")
        if not (self.lr > 0 and self.weight_decay >= 0 and self.colour_weight >= 0):
            raise ValueError("PretrainConfig: lr must be > 0, weight_decay and colour_weight ≥ 0")


def pretrain_seeds(n: int) -> list[int]:
    from perception.world import PRETRAIN_SEEDS
    if n > len(PRETRAIN_SEEDS):
        raise ValueError(f"only {len(PRETRAIN_SEEDS)} pretraining seeds exist, asked for {n}")
    return list(PRETRAIN_SEEDS[:n])


def scene_examples(views, rng: np.random.Generator, n_views: int) -> dict[str, np.ndarray]:
    """Frames, obstruction boxes (``pos``) and subject/confusor boxes (``subj``, with a last column
    saying whether they are big enough to be boxed) of ``n_views`` random views of one rendered
    scene (``DiskViews``), as flat arrays whose first column is the view."""
    from perception.world import truth
    rgb = views.rgb.reshape(-1, *views.rgb.shape[2:])
    mask = views.mask.reshape(-1, *views.mask.shape[2:])
    pick = np.sort(rng.choice(len(rgb), size=n_views, replace=False))
    mask = mask[pick]
    ids = views.scene.instance_ids()
    min_px = truth.min_visible_px(views.size)
    pos, subj = [], []
    for kind in ("obstruction", "subject", "confusor"):
        for iid in ids[kind]:
            box, count = truth.instance_boxes(mask, iid)
            keep = np.flatnonzero(count >= (min_px if kind == "obstruction" else 1))
            row = np.concatenate([keep[:, None].astype(np.float32), box[keep]], axis=1)
            if kind == "obstruction":
                pos.append(row)
            else:
                subj.append(np.concatenate([row, (count[keep] >= min_px)[:, None].astype(np.float32)], axis=1))
    flat = lambda parts, n: np.concatenate(parts) if parts else np.zeros((0, n), np.float32)  # noqa: E731
    return {"rgb": rgb[pick], "pos": flat(pos, 5), "subj": flat(subj, 6)}


def build_dataset(cfg: PretrainConfig, work_dir: Path, progress: bool = True) -> dict[str, np.ndarray]:
    """Render (or reload) the pre-training scenes; one ``.npz`` per scene in ``work_dir/scenes``."""
    from tqdm import tqdm
    scene_dir = work_dir / "scenes"
    renderer = None
    parts = []
    for seed in tqdm(pretrain_seeds(cfg.n_scenes), desc="render pretraining scenes", disable=not progress):
        path = scene_dir / f"{seed}_{cfg.views_per_scene}_v2.npz"
        if not path.is_file():
            from perception.world import SceneRenderer, generate_scene
            renderer = renderer or SceneRenderer(sizes=(DetectorConfig().image_size,))
            views = renderer.render_disk(generate_scene(seed))[DetectorConfig().image_size]
            ex = scene_examples(views, np.random.default_rng([cfg.seed, seed]), cfg.views_per_scene)
            atomic_write(path, lambda f: np.savez_compressed(f, **ex))
        with np.load(path) as z:
            part = {k: z[k] for k in ("rgb", "pos", "subj")}
        # per scene: are its subject-type objects positives or ignored? (seeded coin)
        part["subj_pos"] = np.full(len(part["rgb"]), np.random.default_rng([cfg.seed, seed, 1]).random()
                                   < cfg.subject_positive_frac)
        parts.append(part)
    if renderer is not None:
        renderer.close()
    offsets = np.cumsum([0] + [len(p["rgb"]) for p in parts])[:-1]

    def shift(key: str) -> np.ndarray:
        rows = [p[key].copy() for p in parts]
        for r, o in zip(rows, offsets):
            r[:, 0] += o
        return np.concatenate(rows)
    return {"rgb": np.concatenate([p["rgb"] for p in parts]), "pos": shift("pos"), "subj": shift("subj"),
            "subj_pos": np.concatenate([p["subj_pos"] for p in parts])}


class _Model(nn.Module):
    def __init__(self, dcfg: DetectorConfig):
        super().__init__()
        self.backbone, self.head = Backbone(dcfg), Head(dcfg)
        self.colour = nn.Linear(dcfg.feat_channels, 3)  # auxiliary, dropped after pre-training


def _rows(table: np.ndarray, idx: np.ndarray, flip: np.ndarray, size: int) -> list[np.ndarray]:
    starts, ends = np.searchsorted(table[:, 0], idx, side="left"), np.searchsorted(table[:, 0], idx, side="right")
    out = []
    for i, (a, b) in enumerate(zip(starts, ends)):
        rows = table[a:b, 1:].copy()
        if flip[i]:
            rows[:, [0, 2]] = size - rows[:, [2, 0]]
        out.append(rows)
    return out


def _batch(data, idx: np.ndarray, flip: np.ndarray, size: int):
    """Frames (flipped where ``flip``), positive boxes and ignored boxes per image."""
    rgb = data["rgb"][idx].copy()
    rgb[flip] = rgb[flip][:, :, ::-1]
    pos, ign = [], []
    for p, s, subj_pos in zip(_rows(data["pos"], idx, flip, size), _rows(data["subj"], idx, flip, size),
                              data["subj_pos"][idx]):
        big = s[:, 4] > 0 if subj_pos else np.zeros(len(s), bool)
        pos.append(np.concatenate([p, s[big, :4]]))
        ign.append(s[~big, :4])
    return rgb, pos, ign


def pretrain(cfg: PretrainConfig = PretrainConfig(), out: Path | str = BASE_WEIGHTS,
             work_dir: Path | str | None = None, fresh: bool = False, progress: bool = True,
             stop_after_steps: int | None = None) -> dict:
    """Pre-train the detector and write the base weights to ``out``. Returns a summary dict.

    ``stop_after_steps`` checkpoints and returns at that step without writing weights (a rerun
    resumes there): for time-boxed sessions and the resume test."""
    from tqdm import tqdm
    work_dir = Path(work_dir) if work_dir else Path.home() / ".cache" / "curiosity" / "pretrain"
    ckpt_path = work_dir / "checkpoint.pt"
    torch.set_num_threads(cfg.threads)
    dcfg = cfg.detector
    data = build_dataset(cfg, work_dir, progress)
    for key in ("pos", "subj"):  # sorted by view for the batch lookup
        data[key] = data[key][np.argsort(data[key][:, 0], kind="stable")]
    torch.manual_seed(cfg.seed)
    model = _Model(dcfg)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: 0.5 * (1 + np.cos(np.pi * min(s, cfg.steps) / cfg.steps)))
    rng = np.random.default_rng(cfg.seed)
    step, losses = 0, []
    if ckpt_path.is_file() and not fresh:
        ck = torch.load(ckpt_path, map_location="cpu", weights_only=False)
        if ck["config"] != dataclasses.asdict(cfg):
            raise ValueError(f"{ckpt_path}: checkpoint was made with another configuration "
                             f"({ck['config']}); pass fresh=True (--fresh) to start over")
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["optimizer"])
        sched.load_state_dict(ck["scheduler"])
        rng.bit_generator.state = ck["rng"]
        step, losses = ck["step"], ck["losses"]
    t0 = time.perf_counter()
    bar = tqdm(total=cfg.steps, initial=step, desc="pretrain", disable=not progress)
    while step < cfg.steps:
        idx = rng.integers(0, len(data["rgb"]), cfg.batch_size)
        flip = rng.random(cfg.batch_size) < 0.5
        rgb, pos, ign = _batch(data, idx, flip, dcfg.image_size)
        x = frames_to_tensor(rgb)
        fmap = model.backbone(x)
        loss_det = detection_loss(model.head(fmap), make_targets(pos, dcfg, ign))
        colour_t = to_cells(F.avg_pool2d(x / 255.0, dcfg.stride, ceil_mode=True))
        loss_col = F.mse_loss(model.colour(to_cells(fmap)), colour_t) * 100.0
        loss = loss_det + cfg.colour_weight * loss_col
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        step += 1
        losses.append((float(loss_det.detach()), float(loss_col.detach())))
        bar.update(1)
        if step % 20 == 0:
            recent = np.mean(losses[-100:], axis=0)
            bar.set_postfix(det=f"{recent[0]:.3f}", colour=f"{recent[1]:.3f}")
        stopping = stop_after_steps is not None and step >= stop_after_steps
        if step % cfg.checkpoint_every == 0 or step == cfg.steps or stopping:
            state = {"model": model.state_dict(), "optimizer": opt.state_dict(), "scheduler": sched.state_dict(),
                     "rng": rng.bit_generator.state, "step": step, "losses": losses, "config": dataclasses.asdict(cfg)}
            atomic_write(ckpt_path, lambda f: torch.save(state, f))
        if stopping:
            bar.close()
            return {"out": None, "steps": step, "images": int(len(data["rgb"])), "stopped": True}
    bar.close()
    recent = np.mean(losses[-200:], axis=0) if losses else (float("nan"), float("nan"))
    meta = {"split": "pretrain", "seeds": f"PRETRAIN_SEEDS[:{cfg.n_scenes}]", "config": dataclasses.asdict(cfg),
            "positives": f"obstructions; subject and confusors in {cfg.subject_positive_frac:.0%} of scenes",
            "ignored": "subject and confusors in the other scenes", "steps": step,
            "final_det_loss": float(recent[0]), "final_colour_loss": float(recent[1]),
            "images": int(len(data["rgb"]))}
    save_weights(out, dcfg.arch(), model.backbone.state_dict(), model.head.state_dict(), meta)
    return {"out": str(out), "steps": step, "images": int(len(data["rgb"])),
            "det_loss": float(recent[0]), "colour_loss": float(recent[1]), "train_s": time.perf_counter() - t0}
