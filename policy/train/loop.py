"""The training loop of ``curiosity train``: phases of acting and learning, logs, evaluations,
checkpoints.

**A phase**: the actors get the online network's parameters and play ``phase_steps`` steps each
(in worker processes when ``actor_procs`` > 0) while the learner does ``updates_per_phase``
updates on the replay as it was when the phase began (once it holds ``learn_start`` sequences);
then the phase's sequences join the replay. Nothing in a phase depends on which side finishes
first, so a run is a deterministic function of its config, and a checkpoint, always taken between
phases, resumes it bit-exactly.

**Files** in the run directory ``out``: ``config.json``; ``metrics.jsonl``, one JSON object per
line — ``"kind": "train"`` every ``log_every`` env steps (the learner's loss terms, |δ| and Q means
over the updates since the last line, the episodes finished since then: return, win rate, length,
final AP, clicks and action shares, ``agent_*`` and demonstration ``demo_*`` episodes apart; ε;
throughput) and
``"kind": "eval"`` after each validation (:mod:`policy.train.evaluation`); ``checkpoint/``
(:mod:`policy.train.checkpoint`); ``agent.pt`` + ``agent.json`` (the latest network, at each
checkpoint and at the end) and ``best.pt`` + ``best.json`` (the best on validation so far).
The keys in :data:`WALL_KEYS` measure this machine's speed; every other figure of a resumed run
equals the uninterrupted run's. On resume the metrics log is cut back to where the checkpoint was
taken (what an interrupted sitting wrote after it is played again).

A first Ctrl-C or SIGTERM ends the run at the end of the current phase, with a checkpoint; a
second one interrupts at once.
"""
from __future__ import annotations

import json
import math
import signal
import threading
import time
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from logs.files import atomic_write
from policy.train.actors import ActorPool
from policy.train.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from policy.train.config import TrainConfig
from policy.train.evaluation import Validator
from policy.train.export import commit, export_agent, provenance, snapshot_name
from policy.train.learner import Learner
from policy.train.replay import SequenceReplay

WALL_KEYS = ("wall_s", "steps_per_s", "updates_per_s", "learner_busy")
"""Figures of the metrics log that depend on the machine's speed, not on the run."""
RESUMABLE = ("steps", "checkpoint_every", "log_every", "eval_every", "snapshots")
"""Config fields a resumed run may change (they do not change what it learns)."""
WINDOW = 50
"""Recent agent episodes behind the progress bar's return and win rate."""
UPDATE_STATS = ("loss", "td_loss", "margin_loss", "td_abs", "q_mean", "grad_norm")


def read_run_config(run_dir: Path) -> TrainConfig:
    """The config of the run in ``run_dir`` (its checkpoint's)."""
    state, _ = load_checkpoint(run_dir)
    return TrainConfig.from_dict(state["config"])


def check_resume_config(cfg: TrainConfig, saved: dict, where: str) -> None:
    """``CheckpointError`` naming ``where`` and each field where ``cfg`` differs from the run's
    saved config, other than :data:`RESUMABLE` ones."""
    mine, defaults = cfg.to_dict(), TrainConfig().to_dict()
    # a field newer than the checkpoint reads as its default there (it did not exist: the old behaviour)
    diffs = [f"{k}: the checkpoint has {saved.get(k, defaults[k])!r}, this run asks for {v!r}"
             for k, v in mine.items() if k not in RESUMABLE and _norm(saved.get(k, defaults[k])) != _norm(v)]
    diffs += [f"{k}: in the checkpoint, unknown here" for k in saved if k not in mine]
    if diffs:
        raise CheckpointError(f"{where}: the checkpoint is of another run ({'; '.join(diffs)})")


def json_safe(obj):
    """NaN and infinities as null (JSON has no NaN), recursively."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [json_safe(v) for v in obj]
    return obj


def _norm(v):
    return list(v) if isinstance(v, (tuple, list)) else v


def _mean(values) -> float:
    values = [v for v in values if v is not None and np.isfinite(v)]
    return float(np.mean(values)) if values else math.nan


def episode_figures(episodes: list[dict], prefix: str) -> dict:
    if not episodes:
        return {f"{prefix}episodes": 0}
    actions = np.sum([e["actions"] for e in episodes], axis=0)
    return {f"{prefix}episodes": len(episodes), f"{prefix}return": _mean(e["return"] for e in episodes),
            f"{prefix}win_rate": _mean(float(e["win"]) for e in episodes),
            f"{prefix}length": _mean(e["length"] for e in episodes), f"{prefix}ap": _mean(e["ap"] for e in episodes),
            f"{prefix}clicks": _mean(e["clicks"] for e in episodes),
            f"{prefix}actions": (actions / max(actions.sum(), 1)).round(4).tolist()}


class Trainer:
    def __init__(self, cfg: TrainConfig, out: str | Path, *, resume: bool = False, progress: bool = True):
        self.cfg, self.out, self.progress = cfg, Path(out), progress
        torch.set_num_threads(cfg.learner_threads)
        self.learner = Learner(cfg)
        self.replay = SequenceReplay(cfg.replay_capacity, cfg.seq_len, cfg.train_len, cfg.agent_config.lstm_hidden,
                                     cfg.priority_exponent, cfg.importance_exponent,
                                     prev_action=cfg.agent_config.prev_action_input,
                                     feature_dim=cfg.agent_config.feature_dim,
                                     stay_mask=cfg.agent_config.mask_idle_stay)
        self.rng = np.random.default_rng(np.random.SeedSequence([cfg.seed, 1]))
        self.validator = Validator(cfg)
        self.loop = {"env_steps": 0, "phases": 0, "episodes": 0, "wall_s": 0.0, "metrics_bytes": 0,
                     "window": [], "log_episodes": [], "log_updates": {k: [] for k in UPDATE_STATS},
                     "baselines": None, "best_score": -math.inf, "last_eval": None, "last_eval_step": -1,
                     "commits": []}
        self.metrics_path = self.out / "metrics.jsonl"
        self._t_sitting = time.perf_counter()
        saved = None
        if resume:
            saved, arrays = load_checkpoint(self.out)
            check_resume_config(cfg, saved["config"], f"{saved['_dir']}/state.pt")
        else:
            if (self.out / "checkpoint").exists():
                raise ValueError(f"{self.out} already holds a training run: resume it (--resume) or choose another --out")
            self.out.mkdir(parents=True, exist_ok=True)
            atomic_write(self.out / "config.json", (json.dumps(cfg.to_dict(), indent=1) + "\n").encode())
            self.metrics_path.write_bytes(b"")
        self.pool = self._make_pool()
        if saved is not None:
            try:
                self._restore(saved, arrays)
            except BaseException:
                self.pool.close()
                raise
        # the code each sitting ran (taken now: the checkout may change while a run goes on)
        self._commit = commit()
        self.loop["commits"] = [*self.loop.get("commits", []), {"env_steps": self.loop["env_steps"],
                                                                 "commit": self._commit}]

    def _make_pool(self):
        if self.cfg.actor_procs == 0:
            return ActorPool(self.cfg)
        from policy.train.workers import ProcessActorPool
        return ProcessActorPool(self.cfg)

    # -- checkpoint -------------------------------------------------------------------------------
    def _state(self) -> dict:
        loop = {**self.loop, "sampler_rng": self.rng.bit_generator.state,
                "torch_rng": torch.get_rng_state().numpy(), "wall_s": self._wall()}
        return {"config": self.cfg.to_dict(), "learner": self.learner.state_dict(),
                "replay": self.replay.meta(), "actors": self.pool.state_dicts(), "loop": loop}

    def _restore(self, saved: dict, arrays: dict) -> None:
        where = saved["_dir"]
        from perception.weights import check_state
        for part in ("online", "target"):
            check_state(Path(where) / "state.pt", f"learner.{part}", saved["learner"][part],
                        self.learner.online.state_dict(), CheckpointError, "this run's network")
        self.learner.load_state_dict(saved["learner"])
        try:
            self.replay.load(saved["replay"], arrays, f"{where}/replay.npz")
        except ValueError as exc:
            raise CheckpointError(str(exc)) from exc
        if len(saved["actors"]) != self.cfg.n_actors:
            raise CheckpointError(f"{where}/state.pt: {len(saved['actors'])} actors, this run has {self.cfg.n_actors}")
        self.pool.load_state_dicts(saved["actors"])
        loop = dict(saved["loop"])
        self.rng.bit_generator.state = loop.pop("sampler_rng")
        torch.set_rng_state(torch.from_numpy(np.asarray(loop.pop("torch_rng"))))
        self.loop.update(loop)
        with open(self.metrics_path, "r+b") as f:         # drop what was written after the checkpoint
            f.truncate(int(self.loop["metrics_bytes"]))

    def checkpoint(self) -> None:
        self.loop["metrics_bytes"] = self.metrics_path.stat().st_size
        save_checkpoint(self.out, self._state(), self.replay.arrays(), self.loop["env_steps"])
        self._export("agent")

    # -- logging ----------------------------------------------------------------------------------
    def _wall(self) -> float:
        return float(self.loop["wall_s"]) + time.perf_counter() - self._t_sitting

    def _write(self, record: dict) -> None:
        with open(self.metrics_path, "a") as f:
            f.write(json.dumps(json_safe(record), default=float) + "\n")

    def _card(self) -> dict:
        cfg, loop = self.cfg, self.loop
        return {"made_by": "curiosity train", "platform": cfg.platform, "w_n": cfg.w_n,
                "wn_range": list(cfg.wn_range) if cfg.wn_range else None, "network": cfg.network,
                "env_steps": loop["env_steps"], "updates": self.learner.updates, "episodes": loop["episodes"],
                "wall_s": round(self._wall(), 1), "commit": self._commit, "commits": self.loop["commits"],
                "validation": loop["last_eval"], "validation_step": loop["last_eval_step"],
                **provenance(cfg.to_dict()), "config": cfg.to_dict()}

    def _export(self, name: str) -> None:
        export_agent(self.out / f"{name}.pt", self.learner.online, self._card())

    def _log_train(self, eps: list[float], rate: dict) -> None:
        loop = self.loop
        eps_all = loop["log_episodes"]
        record = {"kind": "train", "env_steps": loop["env_steps"], "updates": self.learner.updates,
                  "episodes": loop["episodes"], "phases": loop["phases"], "replay": len(self.replay),
                  "eps": [round(e, 5) for e in eps], "demo_prob": self.cfg.demo_prob(loop["env_steps"]),
                  **{k: _mean(v) for k, v in loop["log_updates"].items()},
                  **episode_figures([e for e in eps_all if not e["demo"]], "agent_"),
                  **episode_figures([e for e in eps_all if e["demo"]], "demo_"),
                  "wall_s": round(self._wall(), 2), **rate}
        self._write(record)
        loop["log_episodes"] = []
        loop["log_updates"] = {k: [] for k in UPDATE_STATS}

    def evaluate(self) -> dict:
        loop = self.loop
        if loop["baselines"] is None:
            loop["baselines"] = self.validator.baselines()
        agent = self.validator.agent(self.learner.online)
        score = Validator.score(agent, self.cfg.eval_score)
        best = score > loop["best_score"]
        loop["last_eval"], loop["last_eval_step"] = agent, loop["env_steps"]
        if best:
            loop["best_score"] = score
            self._export("best")
        if self.cfg.snapshots:
            self._export(snapshot_name(loop["env_steps"]))
        record = {"kind": "eval", "env_steps": loop["env_steps"], "updates": self.learner.updates,
                  "score": score, "best": best, **agent, **loop["baselines"], "wall_s": round(self._wall(), 2)}
        self._write(record)
        return record

    # -- the loop ---------------------------------------------------------------------------------
    def _phase(self) -> tuple[list[float], float, int]:
        cfg, loop = self.cfg, self.loop
        eps = [cfg.actor_eps(i, loop["env_steps"]) for i in range(cfg.n_actors)]
        self.pool.start(self.learner.actor_params(), cfg.phase_steps, eps, cfg.demo_prob(loop["env_steps"]))
        t0, updates = time.perf_counter(), 0
        if len(self.replay) >= cfg.learn_start:
            for _ in range(cfg.updates_per_phase):
                idx, arrays, weights = self.replay.sample(cfg.batch_size, self.rng)
                priorities, stats = self.learner.update(arrays, weights)
                self.replay.update_priorities(idx, priorities)
                for k in UPDATE_STATS:
                    loop["log_updates"][k].append(stats[k])
                updates += 1
        learner_s = time.perf_counter() - t0
        seqs, episodes = self.pool.finish()
        for seq in seqs:
            self.replay.add(seq)
        loop["env_steps"] += cfg.n_actors * cfg.phase_steps
        loop["phases"] += 1
        loop["episodes"] += len(episodes)
        loop["log_episodes"] += episodes
        loop["window"] = (loop["window"] + [e for e in episodes if not e["demo"]])[-WINDOW:]
        return eps, learner_s, updates

    def run(self) -> dict:
        cfg, loop = self.cfg, self.loop
        self._t_sitting = t_start = time.perf_counter()
        steps0, updates0 = loop["env_steps"], self.learner.updates
        stop = threading.Event()
        old_handlers = {}
        if threading.current_thread() is threading.main_thread():
            def on_stop(signum, frame):                      # Ctrl-C, or SIGTERM (kill, systemd, CI)
                stop.set()
                signal.signal(signum, old_handlers[signum])  # a second one interrupts at once
            old_handlers = {sig: signal.signal(sig, on_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
        bar = tqdm(total=cfg.steps, initial=min(loop["env_steps"], cfg.steps), unit="step", dynamic_ncols=True,
                   disable=not self.progress, desc=f"train {cfg.platform} w_n={cfg.wn_range or cfg.w_n}")
        t_log, steps_log, updates_log, busy = time.perf_counter(), loop["env_steps"], self.learner.updates, 0.0
        try:
            while loop["env_steps"] < cfg.steps and not stop.is_set():
                before = loop["env_steps"]
                eps, learner_s, _ = self._phase()
                busy += learner_s
                now = loop["env_steps"]
                bar.update(min(now, cfg.steps) - min(before, cfg.steps))
                elapsed = time.perf_counter() - t_start
                window = loop["window"]
                bar.set_postfix_str(
                    f"{(now - steps0) / elapsed:.1f} steps/s, {(self.learner.updates - updates0) / elapsed:.2f} upd/s, "
                    f"return {_mean(e['return'] for e in window):.2f}, win {_mean(float(e['win']) for e in window):.0%}, "
                    f"ε {eps[0]:.3f}", refresh=False)
                if now // cfg.log_every > before // cfg.log_every:
                    dt = time.perf_counter() - t_log
                    self._log_train(eps, {"steps_per_s": round((now - steps_log) / dt, 2),
                                          "updates_per_s": round((self.learner.updates - updates_log) / dt, 3),
                                          "learner_busy": round(busy / dt, 3)})
                    t_log, steps_log, updates_log, busy = time.perf_counter(), now, self.learner.updates, 0.0
                if now // cfg.eval_every > before // cfg.eval_every:
                    self.evaluate()
                if now // cfg.checkpoint_every > before // cfg.checkpoint_every or stop.is_set() or now >= cfg.steps:
                    self.checkpoint()
            if loop["last_eval_step"] != loop["env_steps"] and not stop.is_set():
                self.evaluate()                    # after the last checkpoint: a resumed run redoes it
                self._export("agent")
        finally:
            bar.close()
            for sig, handler in old_handlers.items():
                if signal.getsignal(sig) is not handler:
                    signal.signal(sig, handler)
            self.close()
        sitting = time.perf_counter() - t_start
        return {"out": str(self.out), "env_steps": loop["env_steps"], "updates": self.learner.updates,
                "episodes": loop["episodes"], "wall_s": round(self._wall(), 1), "sitting_s": round(sitting, 1),
                "steps_per_s": round((loop["env_steps"] - steps0) / sitting, 2),
                "updates_per_s": round((self.learner.updates - updates0) / sitting, 3),
                "interrupted": stop.is_set(), "best_score": loop["best_score"], "last_eval": loop["last_eval"]}

    def close(self) -> None:
        self.pool.close()
        self.validator.close()


def train(cfg: TrainConfig, out: str | Path, *, resume: bool = False, progress: bool = True) -> dict:
    """Train (or, with ``resume``, go on training) the run in ``out``; its summary."""
    return Trainer(cfg, out, resume=resume, progress=progress).run()
