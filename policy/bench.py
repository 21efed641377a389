"""Environment steps per second on the path agent training takes, and on the warm path beside it.

Every figure is one env in training mode under the heuristic policy (it trains on nearly every
step and wins short episodes, so it asks the most of the trainee and of the scene supply), unless
its name says otherwise. Timing starts after each env's first reset; medians over ``--repeats``.

* ``steps_per_s`` — **the cold path**: the real training pool (``--pool``, default 2,000 scenes),
  the env's default memory cache (16 scenes) and an empty scene cache on disk, so nearly every
  episode meets a scene never seen before: rendered, and its trainee inputs computed, by the
  prefetch worker (``policy.prefetch``) while the previous episode runs. This is the first pass of
  a training run over its pool, the costliest; ``scenes_*`` count where the scenes came from.
* ``steps_per_s_no_prefetch`` — the same path with each scene prepared at reset, in process.
* ``steps_per_s_disk`` — the same scenes again, from the disk cache the cold pass wrote (a
  long run's steady state once the pool is rendered), prefetched.
* ``steps_per_s_warm`` — **warm path** (what this bench used to report): ``--warm-scenes`` scenes,
  all in memory; the scene supply costs nothing.
* ``steps_per_s_random`` — the cold path under the paper's random policy (long episodes).
* ``steps_per_s_vec`` — two async vector-env workers, cold path, heuristic, each worker with its
  prefetch worker (four processes on two cores).
* ``share_*`` — one cold env's step time split into the trainee (a training round, AP over the
  reward views, detection), tracker, state drawing, scene supply (waiting at reset) and the rest.

``--cache default`` runs the cold passes on the user's scene cache instead of an empty one (what
is there is read, what is not is rendered and kept); the counts then say which path was taken.
"""
from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

import numpy as np


def add_arguments(parser) -> None:
    parser.add_argument("--steps", type=int, default=1500, help="timed steps per repeat (default 1500)")
    parser.add_argument("--repeats", type=int, default=3, help="repeats; the median is reported (default 3)")
    parser.add_argument("--pool", type=int, default=2000, help="training scenes drawn from (default 2000, the env's)")
    parser.add_argument("--warm-scenes", type=int, default=4, help="scenes of the warm path (default 4)")
    parser.add_argument("--cache", choices=("fresh", "default"), default="fresh",
                        help="scene cache of the cold passes: fresh (an empty temporary directory, the "
                             "default) or default (the user's, ~/.cache/curiosity or CURIOSITY_CACHE)")
    parser.add_argument("--no-vec", action="store_true", help="skip the vector-env figure")


def _policy(name: str, seed: int):
    from policy.baselines import HeuristicPolicy, RandomPolicy
    return HeuristicPolicy() if name == "heuristic" else RandomPolicy(seed)


def _steps_per_s(env, policy_name: str, steps: int, seed: int) -> tuple[float, int]:
    """Steps per second over ``steps`` steps after a first (untimed) reset, and the episodes begun."""
    policy = _policy(policy_name, seed)
    obs, _ = env.reset(seed=seed)
    policy.reset()
    episodes = 0
    t0 = time.perf_counter()
    for _ in range(steps):
        obs, _, term, trunc, _ = env.step(policy(obs))
        if term or trunc:
            obs, _ = env.reset()
            policy.reset()
            episodes += 1
    return steps / (time.perf_counter() - t0), episodes


def _pass(args, cache_dir, policy_name="heuristic", seed0=0, **env_kw) -> dict:
    """One env per repeat on the given cache; the median rate, the profile and the scene counts."""
    from policy.env import CuriosityEnv, EnvConfig
    from policy.scenes import SceneSupply

    rates, episodes, profile = [], 0, {}
    counts = {"memory": 0, "disk": 0, "rendered": 0, "prefetched": 0}
    wall = 0.0
    for r in range(args.repeats):
        cfg = EnvConfig(**{"n_train_scenes": args.pool, **env_kw})
        env = CuriosityEnv(cfg, scenes=SceneSupply(84, memory_scenes=cfg.memory_scenes, cache_dir=cache_dir))
        try:
            env.reset(seed=seed0 + r)                 # the first scene: untimed, as is the worker's start
            if env.prefetcher is not None:
                env.prefetcher.wait_ready()
            env.profile_s.clear()
            start = dict(env.scenes.stats)
            t0 = time.perf_counter()
            rate, n_ep = _steps_per_s(env, policy_name, args.steps, seed0 + r)
            wall += time.perf_counter() - t0
            rates.append(rate)
            episodes += n_ep
            for k, v in env.profile_s.items():
                profile[k] = profile.get(k, 0.0) + v
            for k in ("memory", "disk", "rendered"):
                counts[k] += env.scenes.stats[k] - start[k]
            if env.prefetcher is not None:
                counts["prefetched"] += env.prefetcher.stats["taken"]
        finally:
            env.close()
    return {"rate": statistics.median(rates), "rates": rates, "episodes": episodes, "profile": profile,
            "wall": wall, "counts": counts}


def _vector_steps_per_s(args) -> float:
    """Two async workers on the cold path; their scene caches follow ``CURIOSITY_CACHE``."""
    import gymnasium as gym
    import policy  # noqa: F401  (registers the env)

    from perception.trainee import TraineeConfig

    envs = gym.make_vec("curiosity/Disk-v0", num_envs=2, vectorization_mode="async",
                        vector_kwargs={"context": "spawn"}, n_train_scenes=args.pool,
                        trainee_config=TraineeConfig(blas_threads=1))
    try:
        policies = [_policy("heuristic", i) for i in range(2)]
        obs, _ = envs.reset(seed=0)
        n = args.steps // 2
        t0 = time.perf_counter()
        for _ in range(n):
            actions = np.array([p({k: v[i] for k, v in obs.items()}) for i, p in enumerate(policies)])
            obs, _, term, trunc, _ = envs.step(actions)
            for i in np.flatnonzero(term | trunc):
                policies[i].reset()
        return 2 * n / (time.perf_counter() - t0)
    finally:
        envs.close()


def run(args) -> dict:
    import os

    from policy.scenes import default_cache_dir

    tmp = tempfile.TemporaryDirectory(prefix="curiosity-bench-env-")
    try:
        cold_dir = Path(tmp.name) / "scenes" if args.cache == "fresh" else default_cache_dir()
        cold = _pass(args, cold_dir)
        disk = _pass(args, cold_dir)                               # the same seeds: now on disk
        no_prefetch = _pass(args, Path(tmp.name) / "scenes2" if args.cache == "fresh" else cold_dir,
                            seed0=100, prefetch=False)
        rand = _pass(args, cold_dir, policy_name="random", seed0=200)
        warm_dir = Path(tmp.name) / "warm"
        warm = _warm(args, warm_dir)
        vec = float("nan")
        if not args.no_vec:
            env_before = os.environ.get("CURIOSITY_CACHE")
            if args.cache == "fresh":                                # the workers' scene cache: empty
                os.environ["CURIOSITY_CACHE"] = str(Path(tmp.name) / "vec")
            try:
                vec = _vector_steps_per_s(args)
            finally:
                if env_before is None:
                    os.environ.pop("CURIOSITY_CACHE", None)
                else:
                    os.environ["CURIOSITY_CACHE"] = env_before
    finally:
        tmp.cleanup()
    p, total = cold["profile"], cold["wall"]
    trainee = sum(v for k, v in p.items() if k.startswith("trainee"))
    parts = trainee + p.get("tracker", 0) + p.get("state", 0) + p.get("scene", 0)
    c = cold["counts"]
    return {
        "steps_per_s": cold["rate"],
        "steps_per_s_no_prefetch": no_prefetch["rate"],
        "steps_per_s_disk": disk["rate"],
        "steps_per_s_warm": warm["rate"],
        "steps_per_s_random": rand["rate"],
        "steps_per_s_vec": vec,
        "steps_per_s_runs": [round(r, 1) for r in cold["rates"]],
        "episodes_cold": cold["episodes"],
        "steps_per_episode_cold": args.steps * args.repeats / max(cold["episodes"], 1),
        "scenes_cold_prefetched": c["prefetched"],
        "scenes_cold_rendered_in_process": c["rendered"],
        "scenes_cold_from_disk_in_process": c["disk"],
        "scenes_cold_from_memory": c["memory"],
        "share_trainee": trainee / total,
        "share_trainee_train": p.get("trainee_train", 0) / total,
        "share_trainee_ap": p.get("trainee_ap", 0) / total,
        "share_trainee_detect": p.get("trainee_detect", 0) / total,
        "share_tracker": p.get("tracker", 0) / total,
        "share_state": p.get("state", 0) / total,
        "share_scene": p.get("scene", 0) / total,
        "share_other": max(0.0, 1 - parts / total),
        "share_scene_no_prefetch": no_prefetch["profile"].get("scene", 0) / no_prefetch["wall"],
        "pool_scenes": args.pool,
        "cache": args.cache,
        "steps_timed_per_figure": args.steps * args.repeats,
    }


def _warm(args, cache_dir) -> dict:
    """The warm path: a few scenes, all in memory before timing starts."""
    from policy.env import CuriosityEnv, EnvConfig
    from policy.scenes import SceneSupply

    n = args.warm_scenes
    env = CuriosityEnv(EnvConfig(n_train_scenes=n, memory_scenes=n, prefetch=False),
                       scenes=SceneSupply(84, memory_scenes=n, cache_dir=cache_dir))
    try:
        for seed in range(3 * n):
            env.reset(seed=seed)
        rates = [_steps_per_s(env, "heuristic", args.steps, 300 + r)[0] for r in range(args.repeats)]
    finally:
        env.close()
    return {"rate": statistics.median(rates)}
