"""Tune the heuristic baseline on VALIDATION seeds only (never evaluation seeds): prints one JSON
line per setting. Usage: MUJOCO_GL=egl .venv/bin/python scripts/tune_heuristic.py"""
import itertools, json, sys, time
import numpy as np
from perception.world import seeds
from policy.env import CuriosityEnv, EnvConfig
from policy.baselines import HeuristicPolicy, HeuristicConfig
from policy.rollout import run_episode
val = tuple(int(s) for s in seeds.VAL_SEEDS[:3])
env = CuriosityEnv(EnvConfig(mode="eval", eval_seconds=90.0, eval_seeds=val))
for rm, ms in itertools.product([1, 2, 4], [1, 3]):
    pol = HeuristicPolicy(HeuristicConfig(refresh_moves=rm, max_stays=ms))
    t0 = time.time(); res = []
    for s in val:
        tr = run_episode(env, pol, s)
        res.append((tr.ap_at(60.0) - tr.p0, tr.ap_at(90.0) - tr.p0, tr.clicks_until(90.0)))
    res = np.array(res)
    print(json.dumps({"refresh_moves": rm, "max_stays": ms, "gain60": res[:,0].mean(), "gain90": res[:,1].mean(), "clicks90": res[:,2].mean(), "s": time.time()-t0}), flush=True)
