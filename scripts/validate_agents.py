"""Compare agent files with Random and the heuristic on VALIDATION seeds only (never evaluation
seeds): the decision of which checkpoint of a run ships. Uses validation seeds after those a run
picks its best.pt on (TrainConfig.eval_scenes = 4), so the choice is not scored on the scenes that
made it. Prints one JSON line per policy: the paper's figures over the whole episode and its
first minute (policy.metrics), means over the scenes.

Usage: MUJOCO_GL=egl .venv/bin/python scripts/validate_agents.py PLATFORM FIRST:LAST SECONDS [W_N] AGENT.pt ...
e.g.   scripts/validate_agents.py A 4:14 300 0 out/train/A0_small/best.pt out/train/A0_small/agent.pt
"""
import json
import sys
import time

from perception.world import seeds
from policy.agent import AgentPolicy
from policy.baselines import make_policy
from policy.env import CuriosityEnv, EnvConfig
from policy.reward import RewardConfig
from policy.rollout import run_episode
from policy.train.evaluation import _summary

platform, span, seconds = sys.argv[1], sys.argv[2], float(sys.argv[3])
rest = sys.argv[4:]
w_n = float(rest.pop(0)) if rest and not rest[0].endswith(".pt") else 0.0
lo, hi = (int(x) for x in span.split(":"))
val = tuple(int(s) for s in seeds.VAL_SEEDS[lo:hi])
env = CuriosityEnv(EnvConfig(platform=platform, mode="eval", eval_seconds=seconds, eval_seeds=val,
                             reward=RewardConfig(w_n=w_n)))
policies = {"random": make_policy("random", seed=0, platform=platform),
            "heuristic": make_policy("heuristic", seed=0, platform=platform)}
policies.update({path: AgentPolicy.from_checkpoint(path, w_n=w_n) for path in rest})
for name, policy in policies.items():
    t0 = time.time()
    summary = _summary([run_episode(env, policy, s) for s in val], seconds)
    print(json.dumps({"policy": name, "platform": platform, "w_n": w_n, "seeds": f"VAL_SEEDS[{lo}:{hi}]",
                      **summary, "wall_s": round(time.time() - t0, 1)}), flush=True)
env.close()
