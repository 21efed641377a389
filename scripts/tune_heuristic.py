"""Tune the heuristic baseline on VALIDATION seeds only (never evaluation seeds): prints one JSON
line per setting (median AP gain over P_0 at 20 s, 60 s and 90 s, the share of episodes above P_0
at 20 s, clicks in 90 s, over the first N validation seeds).

Usage: MUJOCO_GL=egl .venv/bin/python scripts/tune_heuristic.py [A|B] [N_SCENES (default 10)]
"""
import itertools
import json
import sys
import time

import numpy as np

from perception.world import seeds
from policy.baselines import HeuristicConfig, HeuristicPolicy
from policy.env import CuriosityEnv, EnvConfig
from policy.rollout import run_episode

platform = sys.argv[1] if len(sys.argv) > 1 else "A"
n_scenes = int(sys.argv[2]) if len(sys.argv) > 2 else 10
val = tuple(int(s) for s in seeds.VAL_SEEDS[:n_scenes])
env = CuriosityEnv(EnvConfig(platform=platform, mode="eval", eval_seconds=90.0, eval_seeds=val))
for rm, ms in itertools.product([1, 2], [0, 1, 3]):
    pol = HeuristicPolicy(HeuristicConfig(refresh_moves=rm, max_stays=ms))
    t0 = time.time()
    res = []
    for s in val:
        tr = run_episode(env, pol, s)
        res.append([tr.ap_at(t) - tr.p0 for t in (20.0, 60.0, 90.0)] + [tr.clicks_until(90.0)])
    res = np.array(res)
    med = np.median(res, axis=0)
    print(json.dumps({"platform": platform, "refresh_moves": rm, "max_stays": ms,
                      "gain20": round(med[0], 3), "above20": round(float((res[:, 0] > 0).mean()), 2),
                      "gain60": round(med[1], 3), "gain90": round(med[2], 3), "clicks90": round(res[:, 3].mean(), 1),
                      "s": round(time.time() - t0, 1)}), flush=True)
env.close()
