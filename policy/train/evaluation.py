"""Greedy evaluation during training, on validation scenes only, against Random and the heuristic.

On the real environment: evaluation-mode episodes (AP over all 180 views, ``eval_seconds`` of
elapsed time) on ``VAL_SEEDS[:eval_scenes]`` — never an evaluation seed, which is kept for the
final tables — of the greedy agent (policy.agent.AgentPolicy), the paper's Random and the
heuristic, summarised with the paper's figures (:mod:`policy.metrics`): ``itb_t`` and ``itb_u``
over the whole episode, ``itb_t_1min``, ``p_final``, clicks, and the share of each action. The
baselines do not change during a run, so the loop computes them once. A w_n-conditioned agent is
evaluated at the ends and the middle of its range.

On the debug environment: the mean return of greedy episodes on fixed seeds and the share of its
best action, against uniform random actions.

Evaluation touches none of the training state (its env and policies are its own), so it does not
change what a resumed run does.
"""
from __future__ import annotations

import numpy as np

from policy.train.config import TrainConfig

N_ACTIONS = 6


def eval_wns(cfg: TrainConfig) -> list[float]:
    """The w_n values an evaluation runs the agent at."""
    if cfg.wn_range is None:
        return [cfg.w_n]
    lo, hi = cfg.wn_range
    return sorted({lo, (lo + hi) / 2, hi})


def _summary(traces, seconds: float) -> dict:
    from policy.metrics import aggregate
    agg = aggregate([t.summary(seconds) for t in traces])
    actions = np.bincount(np.concatenate([np.asarray(t.action, int) for t in traces]), minlength=N_ACTIONS)
    return {"itb_t": agg["itb_t_5min"], "itb_u": agg["itb_u_5min"], "itb_t_1min": agg["itb_t_1min"],
            "p_final": agg["p_final"], "clicks": agg["clicks"], "episodes": agg["episodes"],
            "actions": (actions / max(actions.sum(), 1)).round(4).tolist()}


class Validator:
    """Evaluation episodes on the validation scenes of a run (its env is built on first use)."""

    def __init__(self, cfg: TrainConfig):
        self.cfg = cfg
        self._env = None

    @property
    def seeds(self) -> list[int]:
        from perception.world import seeds as world_seeds
        return [int(s) for s in world_seeds.VAL_SEEDS[:self.cfg.eval_scenes]]

    def _real_env(self):
        if self._env is None:
            from policy.env import CuriosityEnv, EnvConfig
            from policy.reward import RewardConfig
            self._env = CuriosityEnv(EnvConfig(platform=self.cfg.platform, mode="eval",
                                               eval_seconds=self.cfg.eval_seconds, eval_seeds=tuple(self.seeds),
                                               reward=RewardConfig(w_n=self.cfg.w_n)))
        return self._env

    def _episodes(self, policy) -> dict:
        from policy.rollout import run_episode
        env = self._real_env()
        return _summary([run_episode(env, policy, s) for s in self.seeds], self.cfg.eval_seconds)

    def baselines(self) -> dict:
        """Random's and the heuristic's figures on the validation scenes."""
        from policy.baselines import make_policy
        if self.cfg.env == "debug":
            return {"random": self._debug_episodes(None)}
        return {name: self._episodes(make_policy(name, seed=0, platform=self.cfg.platform))
                for name in ("random", "heuristic")}

    def agent(self, net) -> dict:
        """The greedy agent's figures, by w_n (``"w_n=0.3"`` keys) for a conditioned agent."""
        import copy

        from policy.agent import AgentPolicy
        net = copy.deepcopy(net).eval()
        if self.cfg.env == "debug":
            return {"agent": self._debug_episodes(AgentPolicy(net))}
        out = {}
        for w in eval_wns(self.cfg):
            out[f"w_n={w:g}"] = self._episodes(AgentPolicy(net, w_n=w))
        return out

    def _debug_episodes(self, policy) -> dict:
        from policy.train.debug_env import DebugEnv
        env = DebugEnv()
        rng = np.random.default_rng(0)
        returns, actions = [], []
        for seed in range(self.cfg.eval_scenes):
            obs, _ = env.reset(seed=seed)
            if policy is not None:
                policy.reset()
            done, total = False, 0.0
            while not done:
                a = int(policy(obs)) if policy is not None else int(rng.integers(N_ACTIONS))
                obs, r, term, trunc, _ = env.step(a)
                total += r
                actions.append(a)
                done = term or trunc
            returns.append(total)
        counts = np.bincount(actions, minlength=N_ACTIONS)
        return {"return": float(np.mean(returns)), "best_share": float(counts[env.best_action] / counts.sum()),
                "actions": (counts / counts.sum()).round(4).tolist()}

    @staticmethod
    def score(agent_summary: dict, key: str = "itb_t_1min") -> float:
        """One number to pick the best checkpoint by: the ITB_t that ``key`` names (first minute,
        or the whole episode: ``TrainConfig.eval_score``; mean over the w_n evaluated), or the
        debug env's return."""
        values = [s.get(key, s.get("return")) for s in agent_summary.values()]
        values = [v for v in values if v is not None and np.isfinite(v)]
        return float(np.mean(values)) if values else float("-inf")

    def close(self) -> None:
        if self._env is not None:
            self._env.close()
            self._env = None
