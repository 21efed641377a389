"""Tune the heuristic baseline on VALIDATION seeds only (never evaluation seeds): prints one JSON
line per setting (mean AP gain at 60 s and 90 s, clicks in 90 s, over VAL_SEEDS[:3]).

Usage: MUJOCO_GL=egl .venv/bin/python scripts/tune_heuristic.py [A|B]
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
val = tuple(int(s) for s in seeds.VAL_SEEDS[:3])
env = CuriosityEnv(EnvConfig(platform=platform, mode="eval", eval_seconds=90.0, eval_seeds=val))
for rm, ms in itertools.product([1, 2, 4], [0, 1, 3]):
    pol = HeuristicPolicy(HeuristicConfig(refresh_moves=rm, max_stays=ms))
    t0 = time.time()
    res = []
    for s in val:
        tr = run_episode(env, pol, s)
        res.append((tr.ap_at(60.0) - tr.p0, tr.ap_at(90.0) - tr.p0, tr.clicks_until(90.0)))
    res = np.array(res)
    print(json.dumps({"platform": platform, "refresh_moves": rm, "max_stays": ms, "gain60": round(res[:, 0].mean(), 3),
                      "gain90": round(res[:, 1].mean(), 3), "clicks90": round(res[:, 2].mean(), 1),
                      "s": round(time.time() - t0, 1)}), flush=True)
