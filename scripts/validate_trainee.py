"""Choose the trainee's steady-round settings by what the policies reach, on VALIDATION seeds only.

    MUJOCO_GL=egl .venv/bin/python scripts/validate_trainee.py [--scenes 20] [--seconds 300] \
        [--setting 0:3 --setting 0.85:7 ...] [--platform A --platform B] [--policy random ...]

For each trainee setting, ``EMA_DECAY:REPLAY_SIZE`` (TraineeConfig.ema_decay, replay_size) or
``FIELD=VALUE[,FIELD=VALUE...]`` over TraineeConfig's number and word fields (e.g. ``lr=0.02,replay_size=11``), each
platform and each policy (Random, the heuristic), plays evaluation-mode episodes (AP over the 180
views) on the first N validation seeds and prints one JSON line: the mean ITB_t over the whole
episode (``itb_t``, over --seconds) and over the first minute, ITB_u, clicks, and the median P_0, P at 20 s and the final P.
`curiosity bench trainee --split val` says whether a setting's rounds are steady; this says what a
policy gets out of it (docs/BENCHMARKS.md, "trainee: steady rounds").
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time


def _setting(text: str) -> dict:
    """``D:R`` or ``FIELD=VALUE,...`` as the TraineeConfig fields it changes."""
    from perception.trainee_config import TraineeConfig
    try:
        if "=" not in text:
            decay, replay = text.split(":")
            return {"ema_decay": float(decay), "replay_size": int(replay)}
        fields, defaults = {f.name for f in dataclasses.fields(TraineeConfig)}, TraineeConfig()
        out = {}
        for item in text.split(","):
            key, value = item.split("=")
            default = getattr(defaults, key, None)
            if key not in fields or not isinstance(default, (int, float, str, type(None))) or isinstance(default, bool):
                raise argparse.ArgumentTypeError(f"--setting: {key!r} is not a number or word of TraineeConfig")
            out[key] = value if isinstance(default, str) else int(value) if isinstance(default, int) else float(value)
        return out
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--setting takes EMA_DECAY:REPLAY_SIZE (e.g. 0.85:7) or FIELD=VALUE,... (e.g. lr=0.02), got {text!r}")


def play(setting: dict, platforms, policies, scenes: int, seconds: float, prepare=None, label=None) -> None:
    """Play ``policies`` on the first ``scenes`` validation seeds of each platform with the trainee
    changed by ``setting`` (TraineeConfig fields), printing one JSON line each; ``prepare(env)``
    may change the env's trainee first (scripts/probe_context_sync.py), ``label`` is added to the line."""
    from perception.world import seeds
    from policy.env import CuriosityEnv, EnvConfig
    from policy.rollout import RolloutConfig, run_rollout

    val = tuple(int(s) for s in seeds.VAL_SEEDS[:scenes])
    for platform in platforms:
        base = EnvConfig(platform=platform, mode="eval", eval_seconds=seconds, eval_seeds=val)
        trainee = dataclasses.replace(base.trainee_config, **setting)
        env = CuriosityEnv(dataclasses.replace(base, trainee_config=trainee))
        if prepare is not None:
            prepare(env)
        try:
            for policy in policies:
                t0 = time.monotonic()
                s = run_rollout(RolloutConfig(policy=policy, platform=platform, seeds=val, seconds=seconds,
                                              progress=False), env)
                print(json.dumps({**(label or {}), "ema_decay": trainee.ema_decay, "replay_size": trainee.replay_size,
                                  "setting": setting, "platform": platform, "policy": policy, "scenes": len(val),
                                  "itb_t": round(s["itb_t_5min"], 6), "itb_u": round(s["itb_u_5min"], 6),
                                  **{k: round(s[k], 6) for k in ("itb_t_1min", "clicks", "p0_median", "p_20s_median",
                                                                 "p_final", "p_final_median")},
                                  "wall_s": round(time.monotonic() - t0, 1)}), flush=True)
        finally:
            env.close()


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=20, help="the first N validation seeds (default 20)")
    parser.add_argument("--seconds", type=float, default=300.0, help="elapsed time per episode (default 300)")
    parser.add_argument("--setting", type=_setting, action="append", default=None,
                        help="EMA_DECAY:REPLAY_SIZE or FIELD=VALUE,..., repeatable (default: 0:3 0.8:7 0.85:7 0.9:7)")
    parser.add_argument("--platform", action="append", choices=("A", "B"), default=None, help="default: A and B")
    parser.add_argument("--policy", action="append", choices=("random", "heuristic"), default=None,
                        help="default: random and heuristic")
    args = parser.parse_args(argv)

    for setting in args.setting or [_setting(t) for t in ("0:3", "0.8:7", "0.85:7", "0.9:7")]:
        play(setting, args.platform or ["A", "B"], args.policy or ["random", "heuristic"], args.scenes, args.seconds)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
