"""Environment steps per second in training mode, one env and a vector env over both cores.

Scene supply is amortised: the scenes are rendered (or loaded from the cache) before timing
starts, as over a long training run where every pool scene is rendered once. ``steps_per_s`` is
measured under the heuristic policy, which trains on nearly every step (the trainee's worst
case); ``steps_per_s_random`` under the paper's random policy. The single env leaves numpy's BLAS
its default of one thread per core; ``steps_per_s_vec`` runs two async workers of one BLAS thread
each, under random actions. ``share_*`` split one env's step time into trainee (training, AP,
detection), tracker, state drawing, scene supply and the rest.
The paper's environment ran at about 1 step/s (≈ 1 s of GPU time per AP evaluation).
"""
from __future__ import annotations

import statistics
import time

import numpy as np

PAPER_STEPS_PER_S = 1.0


def add_arguments(parser) -> None:
    parser.add_argument("--steps", type=int, default=1500, help="timed steps per repeat (default 1500)")
    parser.add_argument("--repeats", type=int, default=3, help="repeats; the median is reported (default 3)")
    parser.add_argument("--scenes", type=int, default=4, help="training scenes cycled through (default 4)")


def _run(env, policy, steps: int, rng) -> float:
    obs, _ = env.reset(seed=int(rng.integers(2**31)))
    policy.reset()
    t0 = time.perf_counter()
    for _ in range(steps):
        obs, _, term, trunc, _ = env.step(policy(obs))
        if term or trunc:
            obs, _ = env.reset(seed=int(rng.integers(2**31)))
            policy.reset()
    return steps / (time.perf_counter() - t0)


def _vector_steps_per_s(n_scenes: int, steps: int) -> float:
    import gymnasium as gym
    import policy  # noqa: F401  (registers the env)

    from perception.trainee import TraineeConfig

    envs = gym.make_vec("curiosity/Disk-v0", num_envs=2, vectorization_mode="async",
                        vector_kwargs={"context": "spawn"}, n_train_scenes=n_scenes,
                        trainee_config=TraineeConfig(blas_threads=1))   # one core each
    try:
        envs.reset(seed=0)
        rng = np.random.default_rng(1)
        for _ in range(50):                      # warm: scenes rendered or loaded in each worker
            envs.step(rng.integers(6, size=2))
        t0 = time.perf_counter()
        n = steps // 2
        for _ in range(n):
            envs.step(rng.integers(6, size=2))
        return 2 * n / (time.perf_counter() - t0)
    finally:
        envs.close()


def run(args) -> dict:
    from policy.baselines import HeuristicPolicy, RandomPolicy
    from policy.env import CuriosityEnv, EnvConfig

    env = CuriosityEnv(EnvConfig(n_train_scenes=args.scenes, memory_scenes=args.scenes))
    rng = np.random.default_rng(0)
    for seed in range(args.scenes * 3):          # warm the scene supply
        env.reset(seed=seed)
    env.profile_s.clear()
    heuristic, rand = [], []
    t_total = 0.0
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        heuristic.append(_run(env, HeuristicPolicy(), args.steps, rng))
        t_total += time.perf_counter() - t0
    profile = dict(env.profile_s)
    for _ in range(args.repeats):
        rand.append(_run(env, RandomPolicy(int(rng.integers(1000))), args.steps, rng))
    vec = _vector_steps_per_s(args.scenes, args.steps)
    trainee = sum(v for k, v in profile.items() if k.startswith("trainee"))
    accounted = trainee + profile.get("tracker", 0) + profile.get("state", 0) + profile.get("scene", 0)
    steps_per_s = statistics.median(heuristic)
    return {
        "steps_per_s": steps_per_s,
        "steps_per_s_random": statistics.median(rand),
        "steps_per_s_vec": vec,
        "speedup_vs_paper": steps_per_s / PAPER_STEPS_PER_S,
        "share_trainee": trainee / t_total,
        "share_trainee_train": profile.get("trainee_train", 0) / t_total,
        "share_trainee_ap": profile.get("trainee_ap", 0) / t_total,
        "share_trainee_detect": profile.get("trainee_detect", 0) / t_total,
        "share_tracker": profile.get("tracker", 0) / t_total,
        "share_state": profile.get("state", 0) / t_total,
        "share_scene": profile.get("scene", 0) / t_total,
        "share_other": max(0.0, 1 - accounted / t_total),
        "steps_timed": args.steps * args.repeats,
    }
