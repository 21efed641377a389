"""The privileged teacher against the heuristic and Random on VALIDATION scenes (never evaluation
scenes): every policy plays the same scenes in one env, so all use the same trainee.

Prints one JSON line per episode, then one summary line per policy: mean ITB_t over the first
minute and the whole episode (policy.metrics), the ratio of means to the heuristic's with the
scenes it wins, clicks, steps, the share of stays and requests, and (the teacher) the time per
decision in ms.

Usage: MUJOCO_GL=egl .venv/bin/python scripts/validate_teacher.py PLATFORM FIRST:LAST [SECONDS]
       [POLICY ...]   (policies: teacher, heuristic, random, teacher:horizon=1;chain_from=1+0 ...,
       handover:SECONDS (the teacher, then the heuristic), heuristic:refresh_moves=4;max_stays=1
       (the heuristic with settings other than its platform's); default the first three)
e.g.   scripts/validate_teacher.py A 4:14 300        (VAL_SEEDS[4:14], 5-min episodes)
"""
import json
import sys
import time

import numpy as np

from flight.timing import REQUEST, STAY
from perception.world import seeds
from policy.baselines import make_policy
from policy.env import CuriosityEnv, EnvConfig
from policy.rollout import run_episode
from policy.teacher import HandoverPolicy, TeacherConfig, TeacherPolicy


def build(spec: str, env, platform: str, scene: int):
    name, _, opts = spec.partition(":")
    if name == "handover":                       # the teacher for SECONDS (default 60), then the heuristic
        return HandoverPolicy(env, make_policy("heuristic", platform=platform), float(opts or 60.0))
    if name == "teacher":
        kw = {}
        for k, v in (o.split("=") for o in opts.split(";") if o):
            default = getattr(TeacherConfig, k)
            if isinstance(default, tuple):
                kw[k] = tuple(int(x) for x in v.split("+"))
            else:
                kw[k] = v if isinstance(default, str) else type(default)(float(v))
        return TeacherPolicy(env, TeacherConfig(**kw))
    if name == "heuristic" and opts:
        kw = {k: int(v) if k != "confident" else float(v) for k, v in (o.split("=") for o in opts.split(";"))}
        return make_policy(name, platform=platform, **kw)
    return make_policy(name, seed=scene, platform=platform)


def main(argv) -> None:
    platform, span = argv[0], argv[1]
    seconds = float(argv[2]) if len(argv) > 2 else 300.0
    specs = argv[3:] or ["teacher", "heuristic", "random"]
    a, b = (int(x) for x in span.split(":"))
    val = tuple(int(s) for s in seeds.VAL_SEEDS[a:b])
    env = CuriosityEnv(EnvConfig(platform=platform, mode="eval", eval_seconds=seconds, eval_seeds=val, prefetch=False))
    rows = {s: [] for s in specs}
    for scene in val:
        for spec in specs:
            policy = build(spec, env, platform, scene)
            t0 = time.perf_counter()
            tr = run_episode(env, policy, scene)
            acts = np.asarray(tr.action)
            rec = {"platform": platform, "policy": spec, "scene": scene, "itb_t_1min": tr.itb_t(60.0),
                   "itb_t_all": tr.itb_t(seconds), "itb_u_all": tr.itb_u(seconds), "p0": tr.p0, "p_60s": tr.ap_at(60.0), "p_final": tr.ap_at(seconds),
                   "clicks": tr.clicks_until(seconds), "steps": len(acts), "stays": float(np.mean(acts == STAY)),
                   "requests": float(np.mean(acts == REQUEST)), "wall_s": round(time.perf_counter() - t0, 1)}
            if isinstance(policy, (TeacherPolicy, HandoverPolicy)):
                ms = 1e3 * np.asarray(policy.decision_s)
                rec.update(decision_ms_mean=float(ms.mean()), decision_ms_p50=float(np.median(ms)),
                           decision_ms_p99=float(np.percentile(ms, 99)))
            rows[spec].append(rec)
            print(json.dumps(rec), flush=True)
    trainee = env.trainee.describe()
    env.close()
    base = rows.get("heuristic")
    for spec, rs in rows.items():
        out = {"summary": spec, "platform": platform, "scenes": span, "seconds": seconds,
               "trainee": {k: v for k, v in trainee.items() if k != "base_model"}}
        for key in ("itb_t_1min", "itb_t_all", "itb_u_all", "clicks", "steps", "stays", "requests"):
            out[key] = float(np.nanmean([r[key] for r in rs]))
        if base is not None:
            for key in ("itb_t_1min", "itb_t_all", "itb_u_all"):
                h = np.array([r[key] for r in base])
                x = np.array([r[key] for r in rs])
                out[f"{key}_vs_heuristic"] = float(np.nanmean(x) / np.nanmean(h)) if np.nanmean(h) else float("nan")
                out[f"{key}_wins"] = int(np.sum(x > h))
        if "decision_ms_mean" in rs[0]:
            out["decision_ms_mean"] = float(np.mean([r["decision_ms_mean"] for r in rs]))
            out["decision_ms_p99"] = float(np.max([r["decision_ms_p99"] for r in rs]))
        print(json.dumps(out), flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
