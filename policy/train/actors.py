"""Actors: each plays one environment with the network, ε-greedily (or as the heuristic, for a
demonstration episode), and cuts what it plays into sequences for the replay.

**An actor's episode** is fully determined by what it draws from its own generator (seeded from
the run's seed and the actor's index), in this order: the episode's env seed, its w_n (drawn from
``wn_range`` for the conditioned agent, else the fixed ``w_n``), whether it is a demonstration,
then its training scene (from the pool, two drawn ahead so that the env's prefetch worker prepares
them while this episode runs). The env is reset with ``reset(seed=..., options={"scene_seed": ...})``;
a scene the env refuses (P_0 already wins on every draw of reward views) is replaced by the next
one drawn. At each step the actor feeds the observation to its network, carrying the LSTM state
(also in demonstration episodes, so that the state stored with each sequence is the network's);
the action is the demonstrator's in a demonstration (``TrainConfig.demonstrator``: the heuristic,
or the privileged teacher handing over to it), else uniform with probability ε, else greedy.
For the w_n-conditioned agent the reward is recomputed at the episode's w_n from the env's reward
terms (:func:`policy.reward.step_reward`); otherwise it is the env's.

**Checkpoint**: an actor's state is its generator, the scenes drawn ahead, the current episode's
seed, scene, w_n, demo flag and actions so far, its LSTM state, and the sequence builder's kept
entries. Restoring resets a fresh env the same way and replays the actions (envs are
deterministic under a seed): the env, the demonstrator and the observation are then where they were,
which is checked against the builder's last entry.

**A cached network** (policy.cached): the actor encodes each view's RGB once per (scene, grid
point), named by the env's ``info`` (:class:`policy.cached.ViewFeatureCache`), and feeds the
network, and stores, the step's features in place of the view; they equal what the network
computes on the spot. A restored episode's last observation is checked on its dynamic numbers.

:class:`ActorPool` runs the actors one after the other in this process; :mod:`policy.train.workers`
runs them in worker processes with the same results.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import torch

from policy.agent import build_net, choose_action, stay_allowed
from policy.baselines import HeuristicConfig, HeuristicPolicy
from policy.cached import CachedNet, ViewFeatureCache
from policy.qnet import RecurrentQNet
from policy.reward import RewardConfig, step_reward
from policy.train.config import TrainConfig
from policy.train.sequences import SequenceBuilder

SCENES_AHEAD = 2
"""Training scenes drawn ahead of the current episode and handed to the env's prefetch worker."""
MAX_SCENE_TRIES = 20
"""Scenes tried for one episode before the env's refusal is taken as an error (ours)."""
EPISODE_ID_STRIDE = 10 ** 9
"""Episode ids are ``actor · stride + the actor's episode count``: unique over a run."""


def make_env(cfg: TrainConfig):
    """The training environment an actor plays."""
    if cfg.env == "debug":
        from policy.train.debug_env import DebugEnv
        return DebugEnv()
    from policy.env import CuriosityEnv, EnvConfig
    return CuriosityEnv(EnvConfig(platform=cfg.platform, mode="train", reward=RewardConfig(w_n=cfg.w_n),
                                  n_train_scenes=cfg.n_train_scenes, max_steps=cfg.max_episode_steps))


def load_params(net: RecurrentQNet, params: dict[str, np.ndarray]) -> None:
    net.load_state_dict({k: torch.from_numpy(np.asarray(v)) for k, v in params.items()})


def view_key(info: dict):
    """The (scene, grid point) an observation was made at, from the env's ``info``; None when the
    env does not say (the debug env): a cached network then encodes every view afresh."""
    try:
        return int(info["scene_seed"]), int(info["orbit"]), int(info["angle"])
    except (KeyError, TypeError):
        return None


def demonstrator_settings(cfg: TrainConfig, wn: float) -> HeuristicConfig:
    """The demonstrating heuristic's settings in an episode at ``wn``: the platform's, priced at
    ``wn`` for a "priced" demonstrator, with ``cfg.demo_orbit_steps`` where it is set."""
    base = HeuristicConfig.priced(cfg.platform, wn) if cfg.demonstrator == "priced" else HeuristicConfig.for_platform(cfg.platform)
    return dataclasses.replace(base, orbit_steps=cfg.demo_orbit_steps) if cfg.demo_orbit_steps else base


def make_demonstrator(cfg: TrainConfig, env):
    """The policy that plays an actor's demonstration episodes on ``env`` (``cfg.demonstrator``)."""
    heuristic = HeuristicPolicy(demonstrator_settings(cfg, cfg.w_n))
    if cfg.demonstrator in ("heuristic", "priced"):      # "priced": Actor._price_demonstrator sets its w_n's
        return heuristic
    from policy.teacher import HandoverPolicy, TeacherConfig
    return HandoverPolicy(env, heuristic, cfg.handover_s, TeacherConfig(max_stays=cfg.teacher_max_stays))


class Actor:
    def __init__(self, cfg: TrainConfig, index: int, env=None):
        self.cfg, self.index = cfg, int(index)
        self.rng = np.random.default_rng(np.random.SeedSequence([cfg.seed, 1000 + self.index]))
        self.env = env if env is not None else make_env(cfg)
        with torch.random.fork_rng(devices=[]):      # its weights come from the learner: leave the
            self.net = build_net(cfg.agent_config, pretrained=False).eval()   # process's torch generator as it was
        self.hidden = cfg.agent_config.lstm_hidden
        self.prev_input = cfg.agent_config.prev_action_input
        self.features = ViewFeatureCache(self.net) if isinstance(self.net, CachedNet) else None
        self.view_key = None
        self.builder = SequenceBuilder(cfg.burn_in, cfg.train_len, cfg.n_step, cfg.gamma, self.hidden, actor=self.index,
                                       prev_action=self.prev_input, feature_dim=cfg.agent_config.feature_dim,
                                       discount_time_s=cfg.discount_time_s,
                                       stay_mask=cfg.agent_config.mask_idle_stay)
        self.mask_idle_stay = cfg.agent_config.mask_idle_stay
        self.demonstrator = make_demonstrator(cfg, self.env)
        if cfg.env == "curiosity":
            from policy.scenes import training_pool
            self.pool = training_pool(cfg.n_train_scenes)
        else:
            self.pool = None
        self.upcoming: list[int] = []
        self.episodes = 0
        self.ep: dict | None = None
        self.obs: dict | None = None
        self.record: list | None = None        # set to a list to record every step (tests)

    # -- episodes ---------------------------------------------------------------------------------
    def _draw_scene(self) -> int:
        while len(self.upcoming) < SCENES_AHEAD + 1:
            self.upcoming.append(int(self.pool[self.rng.integers(len(self.pool))]) if self.pool is not None else 0)
        return self.upcoming.pop(0)

    def _prefetch(self) -> None:
        prefetcher = getattr(self.env, "prefetcher", None)
        if prefetcher is not None:
            for scene in self.upcoming:
                prefetcher.request(scene)

    def _reset_env(self, seed: int, scene: int | None):
        """Reset on ``scene`` (or on newly drawn scenes until one is accepted): obs, info, scene."""
        for _ in range(MAX_SCENE_TRIES):
            try_scene = self._draw_scene() if scene is None else scene
            try:
                obs, info = self.env.reset(seed=seed, options={"scene_seed": try_scene})
                return obs, info, try_scene
            except ValueError:
                if scene is not None:
                    raise
        raise RuntimeError(f"actor {self.index}: the env refused {MAX_SCENE_TRIES} training scenes in a row")

    def _start_episode(self, demo_prob: float) -> None:
        seed = int(self.rng.integers(2 ** 31))
        lo_hi = self.cfg.wn_range
        wn = float(self.rng.uniform(lo_hi[0], lo_hi[1])) if lo_hi is not None else float(self.cfg.w_n)
        demo = bool(self.rng.random() < demo_prob)
        obs, info, scene = self._reset_env(seed, None)
        self.view_key = view_key(info)
        self._prefetch()
        self.ep = {"seed": seed, "scene": scene, "wn": wn, "demo": demo, "actions": [], "return": 0.0,
                   "prev_ap": float(info.get("ap", 0.0)), "id": self.index * EPISODE_ID_STRIDE + self.episodes}
        self.episodes += 1
        self.obs = obs
        self.state = (torch.zeros(1, 1, self.hidden), torch.zeros(1, 1, self.hidden))
        self.wn_tensor = torch.full((1, 1), wn)
        self._price_demonstrator(wn)
        self.demonstrator.reset()
        self.builder.begin(self.ep["id"], wn, demo)

    def _price_demonstrator(self, wn: float) -> None:
        """A "priced" demonstrator plays each episode with its w_n's settings."""
        if self.cfg.demonstrator == "priced":
            self.demonstrator.cfg = demonstrator_settings(self.cfg, wn)

    def _reward(self, action: int, reward: float, info: dict) -> float:
        """The env's reward, or, for the conditioned agent, the same step at the episode's w_n."""
        if self.cfg.wn_range is None:
            return float(reward)
        env_reward = self.env.cfg.reward
        cfg = RewardConfig(**{**env_reward.__dict__, "w_n": self.ep["wn"]})
        return float(step_reward(cfg, action=action, ap=info["ap"], ap_prev=self.ep["prev_ap"], p0=info["p0"],
                                 t_i_s=info["t_i"]).total)

    def step(self, eps: float, demo_prob: float) -> tuple[list[dict], dict | None]:
        """One action-step: the sequences it completes and, if the episode ended, its summary."""
        if self.ep is None:
            self._start_episode(demo_prob)
        obs, ep = self._observed(self.obs, self.view_key), self.ep
        state = self.state
        with torch.inference_mode():
            x = torch.from_numpy(obs[self.builder.observed])[None, None]
            position = torch.from_numpy(np.asarray(obs["position"], np.float32))[None, None]
            prev = None
            if self.prev_input:
                prev = torch.full((1, 1), ep["actions"][-1] if ep["actions"] else -1, dtype=torch.int64)
            q, new_state = self.net(x, position, state, wn=self.wn_tensor, prev_action=prev)
        q = q[0, 0].numpy()
        stay_ok = not self.mask_idle_stay or stay_allowed(self.obs["view"])
        if ep["demo"]:
            action = int(self.demonstrator(obs))
        else:
            action = choose_action(q, stay_ok, self.rng.random() < eps, self.rng)
        next_obs, reward, terminated, truncated, info = self.env.step(action)
        self.view_key = view_key(info)
        reward = self._reward(action, reward, info)
        if self.record is not None:
            self.record.append({"episode": ep["id"], "t": len(ep["actions"]), "h": state[0].numpy().ravel().copy(),
                                "c": state[1].numpy().ravel().copy(), "q": q.copy(), "action": action})
        h, c = state[0].numpy().ravel(), state[1].numpy().ravel()
        seqs = self.builder.add(obs, (h, c), action, reward, terminated, float(info.get("t_i", 0.0)), stay_ok)
        ep["actions"].append(action)
        ep["return"] += reward
        ep["prev_ap"] = float(info.get("ap", 0.0))
        self.obs, self.state = next_obs, new_state
        if not (terminated or truncated):
            return seqs, None
        seqs += self.builder.end(self._observed(next_obs, self.view_key),
                                 (new_state[0].numpy().ravel(), new_state[1].numpy().ravel()),
                                 not self.mask_idle_stay or stay_allowed(next_obs["view"]))
        summary = {"actor": self.index, "episode": ep["id"], "scene": ep["scene"], "return": ep["return"],
                   "length": len(ep["actions"]), "win": bool(info.get("win", False)), "demo": ep["demo"],
                   "wn": ep["wn"], "ap": float(info.get("ap", float("nan"))), "p0": float(info.get("p0", float("nan"))),
                   "clicks": int(info.get("clicks", 0)), "actions": np.bincount(ep["actions"], minlength=6).tolist()}
        self.ep = None
        return seqs, summary

    def _observed(self, obs: dict, key) -> dict:
        """``obs`` as the network takes it and the replay stores it: as it is, or for a cached
        network with its ``feature`` (the view's encoding from the cache, by ``key``) in place of the view."""
        if self.features is None:
            return obs
        return {"feature": self.features.features(obs["view"], key)[0].numpy(), "position": obs["position"],
                "view": obs["view"]}

    def run(self, params: dict | None, n_steps: int, eps: float, demo_prob: float) -> tuple[list[dict], list[dict]]:
        """A phase: ``n_steps`` steps with ``params``; the sequences and the finished episodes."""
        if params is not None:
            load_params(self.net, params)
            if self.features is not None:
                self.features.check_encoder()
        seqs, episodes = [], []
        for _ in range(n_steps):
            s, summary = self.step(eps, demo_prob)
            seqs += s
            if summary is not None:
                episodes.append(summary)
        return seqs, episodes

    # -- checkpoint -------------------------------------------------------------------------------
    def state_dict(self) -> dict:
        ep = None
        if self.ep is not None:
            ep = {**self.ep, "actions": np.asarray(self.ep["actions"], np.int64),
                  "h": self.state[0].numpy().copy(), "c": self.state[1].numpy().copy()}
        return {"rng": self.rng.bit_generator.state, "upcoming": list(self.upcoming), "episodes": self.episodes,
                "ep": ep, "builder": self.builder.state_dict()}

    def load_state_dict(self, d: dict) -> None:
        self.rng.bit_generator.state = d["rng"]
        self.upcoming = [int(s) for s in d["upcoming"]]
        self.episodes = int(d["episodes"])
        self.ep, self.obs = None, None
        self.builder.load_state_dict(d["builder"])
        if d["ep"] is None:
            return
        ep = dict(d["ep"])
        actions = [int(a) for a in np.asarray(ep.pop("actions"))]
        h, c = torch.as_tensor(np.asarray(ep.pop("h"))).clone(), torch.as_tensor(np.asarray(ep.pop("c"))).clone()
        obs, info, _ = self._reset_env(int(ep["seed"]), int(ep["scene"]))
        self._price_demonstrator(float(ep["wn"]))
        self.demonstrator.reset()
        last = obs
        for t, action in enumerate(actions):                  # play the episode again up to here
            if ep["demo"] and int(self.demonstrator(obs)) != action:
                raise RuntimeError(f"actor {self.index}: replaying episode {ep['id']}, the demonstrator chose another "
                                   f"action at step {t}: the env does not repeat the episode")
            last = obs
            obs, _, terminated, truncated, info = self.env.step(action)
            if terminated or truncated:
                raise RuntimeError(f"actor {self.index}: replaying episode {ep['id']}, it ended at step {t}, "
                                   f"before the {len(actions)} steps recorded")
        self.view_key = view_key(info)
        entries = self.builder.state_dict()["entries"]
        if actions and not self._same_observation(entries, last):
            raise RuntimeError(f"actor {self.index}: replaying episode {ep['id']} gave another observation at step "
                               f"{len(actions) - 1} than the one recorded: the env does not repeat the episode")
        self._prefetch()
        self.ep = {**ep, "actions": actions, "seed": int(ep["seed"]), "scene": int(ep["scene"]),
                   "wn": float(ep["wn"]), "demo": bool(ep["demo"]), "id": int(ep["id"]),
                   "return": float(ep["return"]), "prev_ap": float(ep["prev_ap"])}
        self.obs, self.state = obs, (h, c)
        self.wn_tensor = torch.full((1, 1), self.ep["wn"])

    def _same_observation(self, entries: dict, obs: dict) -> bool:
        """Whether the builder's last entry observed ``obs``: the view, or a cached network's
        dynamic numbers (its encoder's weights may not have come from the learner yet)."""
        if self.features is None:
            return np.array_equal(entries["view"][-1], obs["view"])
        got = entries["feature"][-1][self.net.view_dim:]
        return np.array_equal(got, self.net.dynamic(torch.from_numpy(obs["view"])[None])[0].numpy())

    def close(self) -> None:
        self.env.close()


class ActorPool:
    """The actors in this process: a phase's steps run when :meth:`finish` is called."""

    def __init__(self, cfg: TrainConfig, envs=None):
        self.actors = [Actor(cfg, i, None if envs is None else envs[i]) for i in range(cfg.n_actors)]
        self._job = None

    def start(self, params: dict, n_steps: int, eps: list[float], demo_prob: float) -> None:
        self._job = (params, n_steps, eps, demo_prob)

    def finish(self) -> tuple[list[dict], list[dict]]:
        params, n_steps, eps, demo_prob = self._job
        self._job = None
        seqs, episodes = [], []
        for actor in self.actors:
            s, e = actor.run(params, n_steps, eps[actor.index], demo_prob)
            seqs += s
            episodes += e
        return seqs, episodes

    def state_dicts(self) -> list[dict]:
        return [a.state_dict() for a in self.actors]

    def load_state_dicts(self, states: list[dict]) -> None:
        for actor, state in zip(self.actors, states):
            actor.load_state_dict(state)

    def close(self) -> None:
        for actor in self.actors:
            actor.close()
