"""The flight check (issue #13 item 3): ``curiosity evaluate --flight``.

    summary = run_flight_check(FlightCheckConfig(scenes=5))

Does what an agent learned in the fast environment survive real flight timing? For each row (a
policy on a platform: by default Agent A on A and Agent B on B, the matched agents, and the
heuristic on both as a control that needs no training), the policy flies the first ``scenes``
evaluation scenes (``EVAL_SEEDS[:scenes]``, those ``curiosity evaluate`` plays) as whole SITL
missions: :func:`hil.demo.run_demo`'s three real processes (``curiosity sitl`` with the camera
over the scene, ``curiosity operator --auto``, ``curiosity fly``) for the evaluation's
``seconds`` of vehicle time (300, the paper's 5 minutes), the whole time flown
(``end_on_win=False``), at a speed factor. The same row plays the same scenes in the environment's
evaluation mode (:func:`policy.evaluate.run_env_episodes`, the same w_n = 0). Then
:mod:`hil.flight_compare` puts each row's flight against its environment: ITB_t, P_telapsed and
the step times per action kind; :mod:`hil.flight_report` writes the page.

**Files** under ``out`` (default ``docs/results/flight``):

* ``flight.md``, ``flight.json``, ``flight_p_telapsed.png``: the results (small, to commit);
* ``flights/ROW/scene_SEED.json``: one record per mission: the configuration that flew it, whether
  it was flown or failed (and why), its wall time, and its trace with every step's measured and
  model time as read back from the log (small, to commit);
* ``env/episodes/ROW/scene_SEED.json``: the environment's episodes (``curiosity evaluate``'s format);
* ``missions/ROW/scene_SEED/``: each mission's MCAP log (about 80 MB for 300 s), ``sitl.log``,
  ``operator-auto.log``, ``daemon.log``, ``stats.json``, ``ap.png``, ``frame.png``: large, never to
  commit (``git add docs/results/flight ':!docs/results/flight/missions'``).

**Resumable per mission.** A mission whose record says it was flown with the same configuration
(:func:`mission_identity`: the row, the policy and its file's sha256, platform, scene, seconds,
speed, click time, the world's version, the trainee's base weights and online settings) is not
flown again; a failed one is. The environment's episodes resume the same way.

**Speed.** The SITL runs the vehicle clock at ``speed`` × wall time, so every wall-clock cost of
the daemon (a decision, a training round waiting for a core) costs ``speed`` times as much
vehicle time: a faster check inflates the flight's step times on a loaded machine. The default,
:data:`DEFAULT_SPEED` = 3 (the demo's), was measured on this project's two cores with a training
run beside it: 60-s heuristic missions on platform A at speed 2, 3, 4 and 6 all flew, with median
stays of 0.48, 0.44, 0.52 and 0.66 s (model 0.305 s) and requests of 1.38, 1.40, 1.71 and 1.90 s
(model 1.205 s): 3 inflates no more than 2 and costs a third less wall time, 4 and above
inflate more. A 300-s mission then takes about 2.4 minutes of wall time with start-up.
"""
from __future__ import annotations

import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from logs.files import atomic_write

DEFAULT_SPEED = 3.0
"""SITL speed factor of the flight check (module docstring, **Speed**)."""
DEFAULT_ROWS = ("agent_A_on_A", "agent_B_on_B", "heuristic_A", "heuristic_B")
"""The matched agents and the heuristic, the control, on both platforms."""


@dataclass
class FlightCheckConfig:
    scenes: int = 5
    """Evaluation scenes flown, ``EVAL_SEEDS[:scenes]`` (issue #13: the first 5)."""
    seconds: float = 300.0
    """Mission time and episode length, vehicle seconds (the evaluation's 5 minutes)."""
    speed: float = DEFAULT_SPEED
    """SITL speed factor (vehicle seconds per wall second)."""
    out: Path = Path("docs/results/flight")
    agents: Path = Path("policy/checkpoints")
    """Where the agents of :data:`policy.evaluate.AGENT_FILES` are read from."""
    rows: tuple[str, ...] = DEFAULT_ROWS
    """Keys of :data:`policy.evaluate.ROWS`; any but the w_n-conditioned agent's (the daemon runs a
    conditioned agent at its card's w_n only)."""
    click_s: float = 0.9
    """The automatic operator's click time, vehicle seconds (paper: t_click = 0.9 s)."""
    progress: bool = True


def flyable_rows() -> tuple[str, ...]:
    """Row keys the flight check can fly: every row of :data:`policy.evaluate.ROWS` but the conditioned
    agent's, the oracle's (the privileged teacher looks ahead on the simulation; it cannot fly), the
    priced heuristic's (the daemon runs no w_n) and the stepping heuristic's (a demonstrator beside
    the tables; the daemon flies the platform's own heuristic)."""
    from policy.evaluate import ROWS
    return tuple(r.key for r in ROWS if r.policy not in ("A_cond", "oracle", "priced", "stepping"))


# ----------------------------------------------------------------------------- the plan (pure)

def mission_identity(row, scene_seed: int, seconds: float, speed: float, click_s: float,
                     agent_sha256: str | None, world_version: str, trainee_sha256: str,
                     agent_epsilon: float | None = None, agent_max_stays: int = 0,
                     agent_stay_break: str = "any") -> dict:
    """Everything a flown mission depends on: a mission on disk with the same identity is not flown
    again. The daemon acts with the ε and the stay cap of the agent's card (``agent_epsilon``;
    ``agent_max_stays`` and ``agent_stay_break``, named only when there is a cap, as in
    policy.evaluate.episode_identity)."""
    from policy.evaluate import max_stays_field, trainee_settings
    return {"row": row.key, "policy": row.agent_file or row.policy, "agent_sha256": agent_sha256,
            "agent_epsilon": agent_epsilon, **max_stays_field(agent_max_stays, agent_stay_break),
            "platform": row.platform, "scene_seed": int(scene_seed), "seconds": float(seconds),
            "speed": float(speed), "click_s": float(click_s), "end_on_win": False,
            "world_version": world_version, "trainee_sha256": trainee_sha256, "trainee": trainee_settings()}


def record_path(out: Path, row_key: str, scene_seed: int) -> Path:
    return Path(out) / "flights" / row_key / f"scene_{scene_seed}.json"


def mission_dir(out: Path, row_key: str, scene_seed: int) -> Path:
    return Path(out) / "missions" / row_key / f"scene_{scene_seed}"


def judge_mission(returncode: int, leftover: list[str], complete: bool, steps: int, t_end_s: float,
                  seconds: float) -> str | None:
    """Why a mission does not count (None when it does): the daemon failed, a process was left
    running, the log was not closed, or the mission ended before its time."""
    if returncode != 0:
        return f"the daemon exited {returncode}"
    if leftover:
        return f"processes still running after the stop: {', '.join(leftover)}"
    if not complete:
        return "the log was not closed properly"
    if steps == 0:
        return "the log has no /policy/step record"
    if t_end_s < seconds:
        return f"the mission ended early, at {t_end_s:.1f} of {seconds:g} s"
    return None


# ----------------------------------------------------------------------------- one mission (I/O)

def fly_mission(ident: dict, agent_path: Path | None, folder: Path) -> dict:
    """Fly one mission into ``folder`` (emptied first) and read it back: its record (module docstring)."""
    import json

    from hil.demo import DemoConfig, run_demo
    from hil.flight_compare import flight_trace
    from logs.reader import LogError, read_log

    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True)
    t0 = time.monotonic()
    record = {"config": ident, "status": "failed", "error": None, "log": None, "wall_s": None,
              "daemon": None, "flight": None}
    try:
        result = run_demo(DemoConfig(seconds=ident["seconds"], speed=ident["speed"], platform=ident["platform"],
                                     policy=str(agent_path) if agent_path else ident["policy"],
                                     scene_seed=ident["scene_seed"], out_dir=folder, click_s=ident["click_s"],
                                     end_on_win=False), echo=False, stats_path=folder / "stats.json")
    except Exception as exc:        # a process that did not start: named, the next mission flies
        record.update(error=f"{type(exc).__name__}: {exc}", wall_s=round(time.monotonic() - t0, 1))
        return record
    record["wall_s"] = round(time.monotonic() - t0, 1)
    record["log"] = str(result.log_path.relative_to(folder.parents[2]))    # relative to out
    see = f"; see {folder}/daemon.log"
    if not result.log_path.exists():
        record["error"] = f"no mission log (the daemon exited {result.returncode}){see}"
        return record
    try:
        log = read_log(result.log_path, topics=("/policy/step",))
    except LogError as exc:
        record["error"] = f"the mission log cannot be read ({exc}){see}"
        return record
    steps = [m for _, m in log.messages["/policy/step"]]
    t_end = max((s["t_elapsed_s"] for s in steps), default=0.0)
    error = judge_mission(result.returncode, result.leftover, log.complete, len(steps), t_end, ident["seconds"])
    if steps:
        record["flight"] = flight_trace(steps, ident["scene_seed"]).to_json()
    stats_file = folder / "stats.json"
    if stats_file.exists():
        stats = json.loads(stats_file.read_text())
        record["daemon"] = {k: stats.get(k) for k in ("wall_s", "requests_sent", "rejections", "frames_received",
                                                      "frames_dropped", "link_losses", "log_errors")}
    record.update(status="failed" if error else "flown", error=error and error + see)
    return record


def read_record(path: Path) -> dict | None:
    import json
    try:
        got = json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None
    return got if isinstance(got, dict) and "config" in got and "status" in got else None


# ----------------------------------------------------------------------------- the check

def plan_missions(cfg: FlightCheckConfig, rows, seeds: tuple[int, ...], agents) -> tuple[dict, list]:
    """The records of missions already flown with this configuration, by (row key, seed), and the
    missions still to fly, ``(row, seed, identity)``: those never flown, flown with another
    configuration, or failed."""
    records, todo = {}, []
    for row in rows:
        for seed in seeds:
            ident = mission_identity(row, seed, cfg.seconds, cfg.speed, cfg.click_s, agents.sha256.get(row.policy),
                                     agents.world_version, agents.trainee_sha256, agents.epsilon.get(row.policy),
                                     agents.max_stays.get(row.policy, 0), agents.stay_break.get(row.policy, "any"))
            saved = read_record(record_path(cfg.out, row.key, seed))
            if saved is not None and saved["config"] == ident and saved["status"] == "flown":
                records[(row.key, seed)] = saved
            else:
                todo.append((row, seed, ident))
    return records, todo


def _check(cfg: FlightCheckConfig):
    from hil.demo import DemoConfig
    from perception.world import seeds as world_seeds
    from policy.evaluate import ROW_BY_KEY

    if not 1 <= cfg.scenes <= len(world_seeds.EVAL_SEEDS):
        raise ValueError(f"--scenes must be in 1..{len(world_seeds.EVAL_SEEDS)}, got {cfg.scenes}")
    DemoConfig(seconds=cfg.seconds, speed=cfg.speed)            # its checks of --seconds and --speed
    if not cfg.rows:
        raise ValueError("no rows to fly")
    bad = [k for k in cfg.rows if k not in flyable_rows()]
    if bad:
        raise ValueError(f"row {bad[0]!r} cannot be flown: use some of {', '.join(flyable_rows())}")
    if not cfg.click_s > 0:
        raise ValueError(f"the click time must be positive, got {cfg.click_s}")
    return tuple(ROW_BY_KEY[k] for k in dict.fromkeys(cfg.rows)), tuple(int(s) for s in world_seeds.EVAL_SEEDS[:cfg.scenes])


def run_flight_check(cfg: FlightCheckConfig) -> dict:
    """Fly (or find on disk) every mission, run the environment's episodes, write the page; the summary."""
    import json

    from tqdm import tqdm

    from hil.flight_compare import FlightTrace, compare_row
    from hil.flight_report import write_flight_report
    from policy.evaluate import load_agents, run_env_episodes

    rows, seeds = _check(cfg)
    out = Path(cfg.out)
    agents = load_agents(cfg.agents, tool="curiosity evaluate --flight", rows=rows)
    runnable = [r for r in rows if r.agent_file is None or r.policy in agents.present]
    missing = sorted({r.agent_file for r in rows if r not in runnable})
    env = run_env_episodes(out / "env", runnable, seeds, cfg.seconds, agents, jobs=1, progress=cfg.progress,
                           desc="environment episodes")

    records, todo = plan_missions(cfg, runnable, seeds, agents)
    n_total = len(todo) + len(records)
    bar = tqdm(total=n_total, initial=len(records), desc="flight missions", unit="mission", disable=not cfg.progress)
    t0 = time.monotonic()
    try:
        for row, seed, ident in todo:
            bar.set_postfix_str(f"{row.key} scene {seed}")
            rec = fly_mission(ident, agents.present.get(row.policy) if row.agent_file else None,
                              mission_dir(out, row.key, seed))
            atomic_write(record_path(out, row.key, seed), json.dumps(rec).encode())
            records[(row.key, seed)] = rec
            if rec["status"] != "flown":
                tqdm.write(f"curiosity evaluate --flight: {row.key} scene {seed} failed: {rec['error']}", file=sys.stderr)
            bar.update(1)
    finally:
        bar.close()
    wall_s = time.monotonic() - t0

    summary_rows = {}
    for row in rows:
        entry = {"label": row.label, "platform": row.platform, "policy": row.agent_file or row.policy}
        if row not in runnable:
            summary_rows[row.key] = {**entry, "status": "not shipped"}
            continue
        mine = [records[(row.key, s)] for s in seeds]
        flown = [FlightTrace.from_json(r["flight"]) for r in mine if r["status"] == "flown"]
        summary_rows[row.key] = {**entry, "status": "ran", "missions_flown": len(flown),
                                 "failures": len(mine) - len(flown),
                                 "comparison": compare_row(flown, env.traces[row.key], cfg.seconds) if flown else None}
    missions = [{"row": k, "scene_seed": s, "status": r["status"], "error": r["error"], "wall_s": r["wall_s"],
                 "record": str(record_path(Path(""), k, s))} for (k, s), r in records.items()]
    summary = {"scenes": len(seeds), "seeds": list(seeds), "seconds": cfg.seconds, "speed": cfg.speed,
               "click_s": cfg.click_s, "rows": summary_rows, "missions": missions,
               "missions_flown_now": len(todo), "missions_on_disk": n_total - len(todo),
               "flight_wall_s": round(wall_s, 1), "env_episodes_run": env.run, "env_wall_s": round(env.wall_s, 1),
               "missing_agents": missing, "warnings": agents.warnings, "world_version": agents.world_version,
               "agents": {row.agent_file: agents.sha256[row.policy] for row in runnable if row.agent_file}}
    return write_flight_report(out, summary)
