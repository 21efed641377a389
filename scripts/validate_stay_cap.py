"""The stay cap K of an agent (policy.agent.AgentPolicy's max_stays) on VALIDATION scenes only:
docs/AGENTS.md, "A cap on stays in a row". K = 0 (no cap) on every scene; each K > 0 only where
K = 0 made more than K stays in a row (elsewhere the capped episode is K = 0's: checked on one
scene). Prints one JSON line per (agent, w_n, K, scene) episode: the paper's figures over 5 min,
its first minute, the stays and the longest run of them. Episodes already in out/staycap.jsonl
(the same agent path and w_n) are not run again, so an interrupted run resumes.

With ``--move`` a binding cap takes the best of the four moves instead of the best other action
(``AgentPolicy``'s ``break_with``: "move" rather than "any"); each line names its ``break``.

Usage: MUJOCO_GL=egl .venv/bin/python scripts/validate_stay_cap.py [--move] AGENT.pt PLATFORM W_N FIRST LAST K1,K2 >> out/staycap.jsonl
e.g.   scripts/validate_stay_cap.py policy/checkpoints/agent_A_wn0.3.pt A 0.3 34 84 3,10 >> out/staycap.jsonl
       scripts/validate_stay_cap.py --summary out/staycap.jsonl [84:134]   (the rule's figures, per agent and K,
                                                             on VAL_SEEDS[84:134] only)
"""
import json
import os
import sys
import time

import numpy as np
import torch

from perception.world import seeds
from policy.agent import AgentPolicy
from policy.env import CuriosityEnv, EnvConfig
from policy.reward import RewardConfig
from policy.rollout import run_episode


def summary(lines_path: str, scenes: set | None = None) -> None:
    """Per agent and w_n: K = 0's means and loops (a run of 10 stays or more), and for each K > 0
    the mean paired gain in the rule's score (5·(P_final − P_0) − 0.5·w_n·clicks) over K = 0 with
    its 95 % bootstrap interval over scenes, and the ratios of the means."""
    rows = [json.loads(line) for line in open(lines_path)]
    if scenes is not None:                           # one rule's scenes (seeds.VAL_SEEDS[FIRST:LAST])
        rows = [r for r in rows if r["scene"] in scenes]
    score = lambda r: 5 * r["itb_t"] * 300 - 0.5 * r["w_n"] * r["clicks"]          # noqa: E731
    for r in rows:
        r.setdefault("break", "any")                 # lines written before --move existed
    for agent, wn in sorted({(r["agent"], r["w_n"]) for r in rows}, key=str):
        rs = [r for r in rows if (r["agent"], r["w_n"]) == (agent, wn)]
        k0 = {r["scene"]: r for r in rs if r["K"] == 0}
        loops = sorted(s for s, r in k0.items() if r["longest_stay"] >= 10)
        mean = lambda key, d: float(np.mean([d[s][key] for s in k0]))               # noqa: E731
        print(json.dumps({"agent": agent, "w_n": wn, "K": 0, "scenes": len(k0), "itb_t": mean("itb_t", k0),
                          "itb_u": mean("itb_u", k0), "clicks": mean("clicks", k0), "loops": loops}))
        for k, how in sorted({(r["K"], r["break"]) for r in rs if r["K"] != 0}):
            got = {r["scene"]: r for r in rs if (r["K"], r["break"]) == (k, how)}
            full = {s: got[s] if k0[s]["longest_stay"] > k and s in got else k0[s] for s in k0}
            gain = np.array([score(full[s]) - score(k0[s]) for s in k0])
            boot = gain[np.random.default_rng(0).integers(0, len(gain), (10_000, len(gain)))].mean(1)
            lo_, hi_ = np.percentile(boot, [2.5, 97.5])
            print(json.dumps({"agent": agent, "w_n": wn, "K": k, "break": how, "changed": sum(k0[s]["longest_stay"] > k for s in k0),
                              "gain": float(gain.mean()), "gain_lo": float(lo_), "gain_hi": float(hi_),
                              "itb_t_ratio": mean("itb_t", full) / mean("itb_t", k0),
                              "itb_u_ratio": mean("itb_u", full) / mean("itb_u", k0)}))


if sys.argv[1] == "--summary":
    span = [int(v) for v in sys.argv[3].split(":")] if len(sys.argv) > 3 else None
    summary(sys.argv[2], None if span is None else {int(s) for s in seeds.VAL_SEEDS[span[0]:span[1]]})
    sys.exit(0)
args = sys.argv[1:]
how = "move" if args[:1] == ["--move"] else "any"
args = args[1:] if how == "move" else args
path, platform, w_n, lo, hi = args[0], args[1], float(args[2]), int(args[3]), int(args[4])
caps = [int(k) for k in args[5].split(",")]
val = [int(s) for s in seeds.VAL_SEEDS[lo:hi]]
env = CuriosityEnv(EnvConfig(platform=platform, mode="eval", eval_seconds=300.0, eval_seeds=tuple(val),
                             reward=RewardConfig(w_n=w_n)))

def longest_stay(actions):
    best = run = 0
    for a in actions:
        run = run + 1 if a == 0 else 0
        best = max(best, run)
    return best

def rec(tr, k, s, t0):
    sm = tr.summary(300.0)
    acts = list(np.asarray(tr.action, int))
    out = {"agent": path, "w_n": w_n, "K": k, **({"break": how} if k else {}), "scene": s, "itb_t": sm["itb_t_5min"], "itb_u": sm["itb_u_5min"],
           "itb_t_1min": sm["itb_t_1min"], "clicks": sm["clicks"], "p_final": sm["p_final"],
           "steps": len(acts), "stays": acts.count(0), "longest_stay": longest_stay(acts), "wall_s": round(time.time() - t0, 1)}
    print(json.dumps(out), flush=True)
    return out

torch.set_num_threads(1)              # one episode at a time, one thread: beside a training run
done = {}
if os.path.exists("out/staycap.jsonl"):          # resume: the episodes already written
    for line in open("out/staycap.jsonl"):
        r = json.loads(line)
        if r["agent"] == path and r["w_n"] == w_n:
            done[(r["K"], r.get("break", "any") if r["K"] else None, r["scene"])] = r
base = {}
for s in val:
    t0 = time.time()
    base[s] = done.get((0, None, s)) or rec(run_episode(env, AgentPolicy.from_checkpoint(path, w_n=w_n, max_stays=0), s), 0, s, t0)
checked = False
for k in caps:
    for s in val:
        if base[s]["longest_stay"] > k and (k, how, s) in done:
            continue
        if base[s]["longest_stay"] > k:
            t0 = time.time()
            rec(run_episode(env, AgentPolicy.from_checkpoint(path, w_n=w_n, max_stays=k, break_with=how), s), k, s, t0)
        elif not checked:         # the cap never binds here: the episode must be the same
            t0 = time.time()
            r = rec(run_episode(env, AgentPolicy.from_checkpoint(path, w_n=w_n, max_stays=k, break_with=how), s), k, s, t0)
            assert (r["itb_t"], r["clicks"], r["steps"]) == (base[s]["itb_t"], base[s]["clicks"], base[s]["steps"]), (r, base[s])
            checked = True
env.close()
