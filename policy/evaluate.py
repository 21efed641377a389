"""The paper's experiments (§Experiments, Tables 1–2): ``curiosity evaluate``.

Every strategy of the paper's two tables, plus the heuristic and the w_n-conditioned agent, plays
the same evaluation scenes (``EVAL_SEEDS[:scenes]``; the paper's 50 have n_obs 20–25) in
evaluation mode: AP over all 180 views after every action-step, the episode ended by elapsed time
(the paper's 5 minutes). :data:`ROWS` is the plan: Agent A and Agent B on both platforms (matched
and crossed), Random and the heuristic on both, Agent A trained at w_n 0, 0.3 and 0.6, and the
conditioned agent run at the same three values. Agents are read from ``agents/`` under the names
of :data:`AGENT_FILES` (what ``curiosity train`` exports, each with its JSON card); a missing one
is named, and its rows are reported as "not shipped", never filled in. The privileged teacher
("oracle (privileged, sim only)", :mod:`policy.teacher`) plays on both platforms as a ceiling.

Each episode is one task, run by :func:`run_episode_task` in a worker: a process pool (``jobs``
processes, spawned) or Ray tasks (a local Ray instance or a cluster's address). Whatever ran it,
an episode's trace is written atomically to ``out/episodes/<row>/scene_<seed>.json`` as soon as
it ends, together with the configuration that made it (:func:`episode_identity`: the policy and
its file's sha256, platform, w_n, scene, length, the world's version, the trainee's base
weights and its online settings); a rerun skips every episode already on disk with the same
configuration, so an interrupted evaluation resumes where it stopped. Episodes are independent of each other and of
the order they run in (Random's generator is seeded with the scene seed), so any number of
workers gives the same traces. The tables and figures (:mod:`policy.evaluate_report`) are
computed from the traces at the end. :func:`load_agents` and :func:`run_env_episodes` are the
parts the flight check (:mod:`hil.flight_check`) plays its environment side with.
"""
from __future__ import annotations

import hashlib
import os
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from logs.files import atomic_write

AGENT_FILES = {
    "A": "agent_A_wn0.pt",
    "B": "agent_B_wn0.pt",
    "A_wn0.3": "agent_A_wn0.3.pt",
    "A_wn0.6": "agent_A_wn0.6.pt",
    "A_cond": "agent_A_cond.pt",
}
"""The agents an evaluation reads from its ``agents`` folder (issue #13), each with its card
(``agent_A_wn0.json`` ...) beside it, as ``policy.train.export`` writes them."""


@dataclass(frozen=True)
class Row:
    """One strategy of the tables: a policy on a platform at a w_n."""

    key: str
    """File-safe name (episode folders, CSV columns)."""
    label: str
    """The paper's wording where the paper has the row."""
    policy: str
    """"random", "heuristic", "stepping", "priced", "oracle", or a key of :data:`AGENT_FILES`."""
    platform: str
    w_n: float = 0.0
    """The reward's w_n; the w_n the conditioned agent is run at (a separately trained agent has its own)."""

    @property
    def agent_file(self) -> str | None:
        return AGENT_FILES.get(self.policy)


ROWS = (
    Row("agent_A_on_A", "Agent A", "A", "A"),
    Row("agent_B_on_A", "Agent B w/ A's params", "B", "A"),
    Row("random_A", "Random w/ A's params", "random", "A"),
    Row("heuristic_A", "Heuristic w/ A's params", "heuristic", "A"),
    Row("oracle_A", "oracle (privileged, sim only) w/ A's params", "oracle", "A"),
    Row("stepping_A", "Heuristic stepping inward sooner w/ A's params", "stepping", "A"),
    Row("agent_B_on_B", "Agent B", "B", "B"),
    Row("agent_A_on_B", "Agent A w/ B's params", "A", "B"),
    Row("random_B", "Random w/ B's params", "random", "B"),
    Row("heuristic_B", "Heuristic w/ B's params", "heuristic", "B"),
    Row("oracle_B", "oracle (privileged, sim only) w/ B's params", "oracle", "B"),
    Row("stepping_B", "Heuristic stepping inward sooner w/ B's params", "stepping", "B"),
    Row("agent_A_wn0.3_on_A", "Agent A, w_n = 0.3", "A_wn0.3", "A", 0.3),
    Row("agent_A_wn0.6_on_A", "Agent A, w_n = 0.6", "A_wn0.6", "A", 0.6),
    Row("agent_A_cond_wn0_on_A", "Conditioned agent A, w_n = 0", "A_cond", "A", 0.0),
    Row("agent_A_cond_wn0.3_on_A", "Conditioned agent A, w_n = 0.3", "A_cond", "A", 0.3),
    Row("agent_A_cond_wn0.6_on_A", "Conditioned agent A, w_n = 0.6", "A_cond", "A", 0.6),
    Row("priced_wn0.3_A", "Heuristic priced at w_n = 0.3", "priced", "A", 0.3),
    Row("priced_wn0.6_A", "Heuristic priced at w_n = 0.6", "priced", "A", 0.6),
)
"""Every strategy evaluated. Table 2's "Agent A, w_n = 0" is the row ``agent_A_on_A`` (the same
episodes). The oracle rows are the privileged teacher (:mod:`policy.teacher`: a lookahead on the
simulation that reads true AP), a ceiling beside the agents, never a strategy that could fly. The
priced rows are the heuristic that demonstrates to the w_n > 0 agents, at their w_n
(``HeuristicConfig.priced``); the stepping rows the heuristic with a radial step after every 2
orbital steps (``policy.baselines.STEPPING_ORBIT_STEPS``), the w_n 0 agents' demonstrator."""
ROW_BY_KEY = {r.key: r for r in ROWS}


@dataclass
class EvaluateConfig:
    scenes: int = 50
    """Evaluation scenes, ``EVAL_SEEDS[:scenes]`` (paper §Experiments: 50)."""
    seconds: float = 300.0
    """Elapsed time per episode (paper: 5 minutes, the battery)."""
    out: Path = Path("docs/results")
    """Traces (episodes/, traces.csv), tables (table1.md, table2.md), figures, summary.json."""
    agents: Path = Path("policy/checkpoints")
    """Where the agents of :data:`AGENT_FILES` are read from (where trained agents ship)."""
    jobs: int | None = None
    """Worker processes (or Ray tasks in flight); None = the CPU count."""
    ray: str | None = None
    """None: a local process pool; "local": a local Ray instance; else a Ray cluster's address."""
    rows: tuple[str, ...] | None = None
    """Keys of :data:`ROWS` to run; None = all."""
    bootstrap: int = 10_000
    """Bootstrap resamples (over scenes) for the 95 % intervals and bands (ours: 10,000 gives the
    interval's ends to about 1 % of its width)."""
    progress: bool = True


# ----------------------------------------------------------------------------- the plan (pure)

def _sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def find_agents(agents: Path) -> tuple[dict[str, Path], list[str]]:
    """The agent files present (key -> path) and the file names missing."""
    present, missing = {}, []
    for key, name in AGENT_FILES.items():
        path = Path(agents) / name
        (present.__setitem__(key, path) if path.is_file() else missing.append(name))
    return present, missing


def check_agents(present: dict[str, Path]) -> list[str]:
    """Load every present agent (a damaged file raises, naming it) and compare its card with the
    row it plays; what does not match is returned as warnings (it still runs)."""
    from policy.agent import load_agent, read_card
    warnings = []
    for key, path in present.items():
        net, _ = load_agent(path)
        card = read_card(path)
        platform = key[0]
        if key == "A_cond" and not net.cfg.wn_input:
            raise ValueError(f"{path} must be a w_n-conditioned network (trained with a w_n range), "
                             "but it takes no w_n input")
        if card.get("platform", platform) != platform:
            warnings.append(f"{path.name}: its card says platform {card['platform']}, the file name {platform}")
        want_wn = {"A_wn0.3": 0.3, "A_wn0.6": 0.6}.get(key, 0.0)
        if key != "A_cond" and float(card.get("w_n", want_wn) or 0.0) != want_wn:
            warnings.append(f"{path.name}: its card says w_n {card['w_n']}, the file name {want_wn:g}")
    return warnings


def episode_identity(row: Row, scene_seed: int, seconds: float, agent_sha256: str | None,
                     world_version: str, trainee_sha256: str, agent_epsilon: float | None = None,
                     agent_max_stays: int = 0, agent_stay_break: str = "any") -> dict:
    """Everything an episode's trace depends on: an episode on disk with the same identity is not
    run again. An agent's stay cap (its card's ``act_max_stays``) is named only when it has one, so
    the episodes of an uncapped agent keep the identity they had before caps existed."""
    return {"row": row.key, "policy": row.agent_file or row.policy, "agent_sha256": agent_sha256,
            "agent_epsilon": agent_epsilon, **max_stays_field(agent_max_stays, agent_stay_break),
            "platform": row.platform, "w_n": row.w_n, "scene_seed": int(scene_seed), "seconds": float(seconds),
            "policy_seed": int(scene_seed), "world_version": world_version, "trainee_sha256": trainee_sha256,
            "trainee": trainee_settings(),
            **({"teacher_sha256": teacher_sha256()} if row.policy == "oracle" else {})}


def max_stays_field(agent_max_stays: int, agent_stay_break: str = "any") -> dict:
    """The identity's ``agent_max_stays``, present only for a capped agent (0: none), and its
    ``agent_stay_break`` only when the cap breaks with a move (not the first cap's "any"), so that
    what was run before either existed keeps its identity (episodes here, missions in hil.flight_check)."""
    if not agent_max_stays:
        return {}
    return {"agent_max_stays": int(agent_max_stays), **({"agent_stay_break": agent_stay_break}
                                                        if agent_stay_break != "any" else {})}


def trainee_settings() -> dict:
    """The online settings of the trainee the episodes train (``TraineeConfig``'s defaults, as
    ``EnvConfig`` and the daemon build it: averaging, replay, step size...), so that an episode
    run with an earlier trainee is run again, not mixed with today's in one table."""
    from perception.trainee import TraineeConfig
    return TraineeConfig().describe()


def teacher_sha256() -> str:
    """sha256 of the teacher's code (policy/teacher.py): a changed rule runs the oracle rows again."""
    return _sha256(Path(__file__).with_name("teacher.py"))


def episode_path(out: Path, row_key: str, scene_seed: int) -> Path:
    return Path(out) / "episodes" / row_key / f"scene_{scene_seed}.json"


# ----------------------------------------------------------------------------- the worker side

_ENVS: dict = {}
_AGENTS: dict = {}


def init_worker() -> None:
    """One thread per worker: the workers are the parallelism (and the trainee's BLAS is one thread)."""
    import torch
    torch.set_num_threads(1)


def _policy(ident: dict, agent_path: str | None, agent_blob: bytes | None, env=None):
    from policy.baselines import make_policy
    if ident["agent_sha256"] is None:         # a baseline, or the oracle (which looks ahead on ``env``)
        return make_policy(ident["policy"], seed=ident["policy_seed"], platform=ident["platform"], w_n=ident["w_n"],
                           env=env)
    epsilon = ident.get("agent_epsilon") or 0.0     # explicit: a Ray task carries the file, not its card
    max_stays, stay_break = ident.get("agent_max_stays", 0), ident.get("agent_stay_break", "any")
    key = (ident["agent_sha256"], ident["w_n"], epsilon, max_stays, stay_break)
    if key not in _AGENTS:
        if agent_blob is not None:          # a Ray worker, perhaps on another machine: the file came with the task
            agent_path = os.path.join(tempfile.gettempdir(), f"curiosity-agent-{ident['agent_sha256']}.pt")
            if not os.path.exists(agent_path):
                atomic_write(agent_path, agent_blob)
        _AGENTS[key] = make_policy(str(agent_path), platform=ident["platform"], w_n=ident["w_n"], epsilon=epsilon,
                                   agent_max_stays=max_stays, agent_stay_break=stay_break)
    return _AGENTS[key]


def run_episode_task(ident: dict, seeds: tuple[int, ...], agent_path: str | None = None,
                     agent_blob: bytes | None = None) -> dict:
    """Play one episode (``ident`` from :func:`episode_identity`); its trace as JSON. Envs and
    agents are kept per worker process, so each is built once."""
    from policy.env import CuriosityEnv, EnvConfig
    from policy.reward import RewardConfig
    from policy.rollout import run_episode

    init_worker()
    env_key = (ident["platform"], ident["w_n"], ident["seconds"], seeds)
    if env_key not in _ENVS:
        _ENVS[env_key] = CuriosityEnv(EnvConfig(platform=ident["platform"], mode="eval", eval_seconds=ident["seconds"],
                                                eval_seeds=seeds, reward=RewardConfig(w_n=ident["w_n"]),
                                                prefetch=False, memory_scenes=2))
    env = _ENVS[env_key]
    trace = run_episode(env, _policy(ident, agent_path, agent_blob, env), ident["scene_seed"])
    return trace.to_json()


# ----------------------------------------------------------------------------- running

def _run_pool(tasks: list, jobs: int, done, task=None) -> None:
    """Run ``task(ident, seeds, path)`` (default :func:`run_episode_task`, a module-level function)
    for each of ``tasks`` over ``jobs`` spawned processes, handing each result to ``done`` as soon
    as its episode ends, so that an interrupted run keeps every episode that finished."""
    task = task or run_episode_task
    if jobs == 1:                               # in this process: its thread setting and memory restored after
        import torch
        threads = torch.get_num_threads()
        try:
            for ident, seeds, path in tasks:
                done(ident, task(ident, seeds, path))
        finally:
            torch.set_num_threads(threads)
            _ENVS.clear()
            _AGENTS.clear()
        return
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    pool = ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn"), initializer=init_worker)
    try:
        futures = {pool.submit(task, ident, seeds, path): ident for ident, seeds, path in tasks}
        pending = set(futures)
        while pending:                          # (FIRST_EXCEPTION would wait for every task unless one fails)
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in sorted(finished, key=lambda f: f.exception() is not None):
                done(futures[f], f.result())        # the episodes that ended are kept before an error is raised
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _run_ray(tasks: list, jobs: int, address: str, done) -> None:
    try:
        import ray
    except ImportError as exc:
        raise ValueError("--ray needs Ray: pip install -e '.[ray]'") from exc
    started = not ray.is_initialized()
    if started:
        kw = {"num_cpus": jobs} if address == "local" else {"address": address}
        ray.init(include_dashboard=False, log_to_driver=False, **kw)
    try:
        remote = ray.remote(num_cpus=1)(run_episode_task)
        blobs = {}
        refs = {}
        for ident, seeds, path in tasks:
            blob = None
            if path is not None:
                if path not in blobs:
                    blobs[path] = ray.put(Path(path).read_bytes())
                blob = blobs[path]
            refs[remote.remote(ident, seeds, None, blob)] = ident
        pending = list(refs)
        while pending:
            finished, pending = ray.wait(pending, num_returns=1)
            for ref in finished:
                done(refs[ref], ray.get(ref))
    finally:
        if started:
            ray.shutdown()


@dataclass
class AgentSet:
    """The agents of an ``agents`` folder and the versions every episode's identity carries."""

    present: dict[str, Path]
    """Key of :data:`AGENT_FILES` -> file, for the files there."""
    missing: list[str]
    """File names of :data:`AGENT_FILES` not there."""
    warnings: list[str]
    """Cards that do not match the rows they play (:func:`check_agents`)."""
    sha256: dict[str, str]
    """Key -> the file's sha256."""
    epsilon: dict[str, float]
    """Key -> the ε the agent acts with (its card's ``act_epsilon``, policy.agent.act_epsilon)."""
    world_version: str
    trainee_sha256: str
    """sha256 of the trainee's base weights."""
    max_stays: dict[str, int] = field(default_factory=dict)
    """Key -> the agent's stay cap (its card's ``act_max_stays``, policy.agent.act_max_stays; 0: none)."""
    stay_break: dict[str, str] = field(default_factory=dict)
    """Key -> what its cap does when it binds (its card's ``act_stay_break``; "any" when absent)."""


def load_agents(agents: Path, tool: str = "curiosity evaluate", rows=ROWS) -> AgentSet:
    """Find and check the agents of ``agents`` (a damaged file raises, naming it); the warnings, and
    the missing agents that ``rows`` play, are said on stderr as ``tool``."""
    from perception.weights import BASE_WEIGHTS
    from perception.world.version import world_version

    present, missing = find_agents(agents)
    named = [name for name in missing if any(r.agent_file == name for r in rows)]
    if named:
        print(f"{tool}: not shipped in {agents}: {', '.join(named)}; their rows are "
              "reported as 'not shipped' (train and export them with curiosity train)", file=sys.stderr)
    warnings = check_agents(present)
    for w in warnings:
        print(f"{tool}: warning: {w}", file=sys.stderr)
    from policy.agent import act_epsilon, act_max_stays, act_stay_break
    return AgentSet(present, missing, warnings, {key: _sha256(path) for key, path in present.items()},
                    {key: act_epsilon(path) for key, path in present.items()}, world_version(), _sha256(BASE_WEIGHTS),
                    {key: act_max_stays(path) for key, path in present.items()},
                    {key: act_stay_break(path) for key, path in present.items()})


@dataclass
class EpisodeRun:
    """What :func:`run_env_episodes` did: every trace (row key -> scene seed -> trace) and the counts."""

    traces: dict
    run: int
    on_disk: int
    jobs: int
    wall_s: float


def run_env_episodes(out: Path, rows, seeds: tuple[int, ...], seconds: float, agents: AgentSet,
                     jobs: int | None = None, ray: str | None = None, progress: bool = True,
                     desc: str = "evaluation episodes") -> EpisodeRun:
    """Run (or find on disk under ``out/episodes``) the episodes of ``rows`` on ``seeds``; rows
    whose agent is not shipped are left out (their trace dict stays empty)."""
    import json

    from tqdm import tqdm

    from policy.metrics import Trace

    traces: dict[str, dict[int, Trace]] = {r.key: {} for r in rows}
    tasks = []
    for row in rows:
        if row.agent_file is not None and row.policy not in agents.present:
            continue
        for seed in seeds:
            ident = episode_identity(row, seed, seconds, agents.sha256.get(row.policy), agents.world_version,
                                     agents.trainee_sha256, agents.epsilon.get(row.policy),
                                     agents.max_stays.get(row.policy, 0), agents.stay_break.get(row.policy, "any"))
            saved = read_episode(episode_path(out, row.key, seed))
            if saved is not None and saved["config"] == ident:
                traces[row.key][seed] = Trace.from_json(saved["trace"])
            else:
                tasks.append((ident, seeds, None if row.agent_file is None else str(agents.present[row.policy])))
    n_total = len(tasks) + sum(len(v) for v in traces.values())
    jobs = max(1, min(jobs or os.cpu_count() or 1, max(len(tasks), 1)))
    bar = tqdm(total=n_total, initial=n_total - len(tasks), desc=desc, unit="episode", disable=not progress)

    def done(ident: dict, trace_json: dict) -> None:
        atomic_write(episode_path(out, ident["row"], ident["scene_seed"]),
                     json.dumps({"config": ident, "trace": trace_json}).encode())
        traces[ident["row"]][ident["scene_seed"]] = Trace.from_json(trace_json)
        bar.update(1)

    t0 = time.monotonic()
    try:
        if tasks and ray is not None:
            _run_ray(tasks, jobs, ray, done)
        elif tasks:
            _run_pool(tasks, jobs, done)
    finally:
        bar.close()
    return EpisodeRun(traces, len(tasks), n_total - len(tasks), jobs, time.monotonic() - t0)


def run_evaluation(cfg: EvaluateConfig) -> dict:
    """Run (or resume) the evaluation and write its outputs; the summary (also ``summary.json``)."""
    import json

    from perception.world import seeds as world_seeds
    from policy.evaluate_report import write_report
    from policy.train.loop import json_safe

    if not 1 <= cfg.scenes <= len(world_seeds.EVAL_SEEDS):
        raise ValueError(f"scenes must be in 1..{len(world_seeds.EVAL_SEEDS)}, got {cfg.scenes}")
    if not cfg.seconds > 0:
        raise ValueError(f"seconds must be positive, got {cfg.seconds}")
    rows = ROWS if cfg.rows is None else tuple(ROW_BY_KEY[k] for k in cfg.rows)
    seeds = tuple(int(s) for s in world_seeds.EVAL_SEEDS[:cfg.scenes])
    agents = load_agents(cfg.agents, rows=rows)
    done = run_env_episodes(cfg.out, rows, seeds, cfg.seconds, agents, cfg.jobs, cfg.ray, cfg.progress)
    ordered = {k: [v[s] for s in seeds if s in v] for k, v in done.traces.items()}
    summary = write_report(cfg.out, rows, ordered, cfg.seconds, missing=agents.missing, n_boot=cfg.bootstrap)
    summary.update({"scenes": len(seeds), "seconds": cfg.seconds, "episodes_run": done.run,
                    "episodes_on_disk": done.on_disk, "wall_s": round(done.wall_s, 1),
                    "jobs": done.jobs, "ray": cfg.ray, "missing_agents": agents.missing, "warnings": agents.warnings,
                    "world_version": agents.world_version,
                    "agents": {AGENT_FILES[k]: v for k, v in agents.sha256.items()}})
    summary = json_safe(summary)
    atomic_write(Path(cfg.out) / "summary.json", (json.dumps(summary, indent=1) + "\n").encode())
    return summary


def read_episode(path: Path) -> dict | None:
    import json
    try:
        got = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return got if isinstance(got, dict) and "config" in got and "trace" in got else None

