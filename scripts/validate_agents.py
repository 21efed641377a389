"""Compare agent files with Random and the heuristic (at w_n > 0 also the heuristic priced at w_n,
their demonstrator, plain and stepping inward sooner; at w_n 0 the stepping heuristic, the retrained w_n 0 agents') on VALIDATION seeds only (never evaluation seeds): the decision of which
checkpoint of a run ships. Uses validation seeds after those a run picks its best.pt on
(TrainConfig.eval_scenes), so the choice is not scored on the scenes that made it. Prints one JSON
line per policy: the paper's figures over the whole episode and its first minute
(policy.metrics), means over the scenes.

Each line also has ``objective``: what the reward makes an agent trained at w_n maximise over an
episode of fixed length, up to constants (policy.reward: w_p·10·ΔP − (1 − w_p)·w_n·clicks, the time
term being the same for every policy), i.e. ``5·(P_final − P_0) − 0.5·w_n·clicks`` at w_p = 0.5; at
w_n = 0 it ranks as 5-minute ITB_t does. The snapshot with the highest objective ships.

Usage: MUJOCO_GL=egl .venv/bin/python scripts/validate_agents.py [--no-baselines] [--epsilon E] PLATFORM FIRST:LAST SECONDS [W_N] AGENT.pt ...
e.g.   scripts/validate_agents.py A 4:14 300 0 out/train/A0_small/best.pt out/train/A0_small/agent.pt
"""
import json
import sys
import time

from perception.world import seeds
from policy.agent import AgentPolicy
from policy.baselines import STEPPING_ORBIT_STEPS, make_policy
from policy.env import CuriosityEnv, EnvConfig
from policy.reward import RewardConfig
from policy.rollout import run_episode
from policy.train.evaluation import _summary

argv = sys.argv[1:]
baselines = "--no-baselines" not in argv
argv = [a for a in argv if a != "--no-baselines"]
epsilon = 0.0
if "--epsilon" in argv:                 # ε-greedy agents (AgentPolicy's epsilon), e.g. --epsilon 0.05
    i = argv.index("--epsilon")
    epsilon = float(argv[i + 1])
    del argv[i:i + 2]
platform, span, seconds = argv[0], argv[1], float(argv[2])
rest = argv[3:]
w_n = float(rest.pop(0)) if rest and not rest[0].endswith(".pt") else 0.0
lo, hi = (int(x) for x in span.split(":"))
val = tuple(int(s) for s in seeds.VAL_SEEDS[lo:hi])
env = CuriosityEnv(EnvConfig(platform=platform, mode="eval", eval_seconds=seconds, eval_seeds=val,
                             reward=RewardConfig(w_n=w_n)))
reward = RewardConfig(w_n=w_n)
policies = {"random": make_policy("random", seed=0, platform=platform),
            "heuristic": make_policy("heuristic", seed=0, platform=platform)} if baselines else {}
if baselines and w_n > 0:               # the demonstrator of the w_n > 0 agents, at this w_n
    policies["priced"] = make_policy("priced", platform=platform, w_n=w_n)
    policies["priced_stepping"] = make_policy("priced", platform=platform, w_n=w_n, orbit_steps=STEPPING_ORBIT_STEPS)
elif baselines:                         # the w_n 0 agents' demonstrator (TrainConfig.demo_orbit_steps)
    policies["stepping"] = make_policy("stepping", platform=platform)
policies.update({path: AgentPolicy.from_checkpoint(path, w_n=w_n, epsilon=epsilon) for path in rest})
for name, policy in policies.items():
    t0 = time.time()
    summary = _summary([run_episode(env, policy, s) for s in val], seconds)
    gain = summary["itb_t"] * seconds                        # mean P_final − P_0
    objective = reward.w_p * reward.learn_scale * gain - (1 - reward.w_p) * w_n * summary["clicks"]
    print(json.dumps({"policy": name, "platform": platform, "w_n": w_n, "epsilon": epsilon, "seeds": f"VAL_SEEDS[{lo}:{hi}]",
                      **summary, "objective": round(objective, 4), "wall_s": round(time.time() - t0, 1)}), flush=True)
env.close()
