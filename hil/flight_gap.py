"""Where a flight check's missions part from the environment: timing, actions or perception.

The flight check (:mod:`hil.flight_check`) sets each row's missions against the environment's
episodes on the same scenes. This splits a row's flight / environment ratio of ITB_t into three
factors, each the ratio of two traces that differ in one thing (means over the row's flown scenes,
as the flight check's; the three multiply to flight / environment):

* **timing** = *timed* / *env*. *env* is the environment's episode (on disk from the flight
  check); *timed* is the same policy in the environment with every step lengthened by the
  flight's mean excess over the time model for its kind of step (move, stay, request: the mean of
  ``t_i − t_model`` over the row's flown steps of that kind, ``EnvConfig.step_extra_s``). The
  policy still acts on the environment's observations.
* **actions** = *replay* / *timed*. *replay* is the flight's own action sequence stepped in the
  environment, each step placed at the flight's own elapsed time. *replay* and *timed* both see
  the environment's views and take flight-like time; only the actions differ (the flight's were
  chosen on the flight's observations).
* **perception** = *flight* / *replay*: the same actions at the same times, so only what the
  trainee trained on and was scored after differs (the SITL camera's frames and the tracker on
  them, against the environment's rendered views, and the daemon's timing of rounds).

The same replay at the environment's own step times (*replay_model*: the flight's actions under
the time model) splits the other way: *replay_model* / *env* is the actions at model time and
*replay* / *replay_model* the timing of the flight's own actions. It covers a window only where
the flight's actions fill it under the model (a flight's 300 s hold less model time), so its
five-minute figure is left out (None) where they do not.

Before any of it, the environment must still play each episode on disk bit for bit (same actions,
APs and times): otherwise the code or an agent changed since the flight check and the traces
would not be comparable, and :func:`run_flight_gap` stops, saying so.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from flight.timing import REQUEST
from hil.flight_compare import KINDS, FlightTrace, action_kind, ratio
from policy.metrics import Trace

TRACES = ("env", "timed", "replay_model", "replay", "flight")
"""The five traces of the module docstring, in the order the factors chain them."""
FACTORS = {"timing": ("timed", "env"), "actions": ("replay", "timed"), "perception": ("flight", "replay"),
           "total": ("flight", "env"), "actions_at_model_time": ("replay_model", "env"),
           "timing_of_flown_actions": ("replay", "replay_model")}
"""Each factor as (numerator, denominator) of :data:`TRACES`; timing × actions × perception = total."""


# ------------------------------------------------------------------------------------- pure

def step_extras(flights: list[FlightTrace]) -> dict[str, float]:
    """Per kind of :data:`hil.flight_compare.KINDS`: the mean of ``t_i − t_model`` over every flown
    step of that kind (vehicle seconds; 0 for a kind never flown)."""
    out = {}
    for kind in KINDS:
        d = [ti - tm for f in flights for a, ti, tm in zip(f.trace.action, f.t_i_s, f.t_model_s)
             if action_kind(a) == kind]
        out[kind] = float(np.mean(d)) if d else 0.0
    return out


def extra_tuple(extras: dict[str, float]) -> tuple[float, float, float]:
    """:func:`step_extras` as ``EnvConfig.step_extra_s`` (move, stay, request), a negative mean (a
    kind flown faster than the model) taken as 0: the environment only lengthens steps."""
    return tuple(max(0.0, extras[k]) for k in ("Motion", "Don't Move", "Request"))


def retimed(trace: Trace, t_elapsed_s) -> Trace:
    """``trace``'s steps (APs, actions, requests) placed at other elapsed times."""
    t = [float(v) for v in t_elapsed_s]
    if len(t) != len(trace.ap):
        raise ValueError(f"{len(t)} elapsed times for a trace of {len(trace.ap)} steps")
    return Trace(trace.scene_seed, trace.p0, t, list(trace.ap), list(trace.action), list(trace.request))


def with_step_extras(trace: Trace, extra_s: tuple[float, float, float], seconds: float) -> Trace:
    """An environment episode as the environment plays it with ``EnvConfig.step_extra_s = extra_s``
    (move, stay, request), for a policy that never reads the time (the agents, the heuristics,
    Random; not the oracle, whose lookahead prices gains per second): the same steps, each
    lengthened by its kind's extra, ended at the first step that reaches ``seconds`` as the
    environment ends an evaluation episode. Equal to the environment's to float rounding
    (``tests/hil/test_flight_gap.py`` plays both)."""
    step = np.diff(np.asarray(trace.t_elapsed_s, float), prepend=0.0)
    add = {"Motion": extra_s[0], "Don't Move": extra_s[1], "Request": extra_s[2]}
    t = np.cumsum(step + np.array([add[action_kind(a)] for a in trace.action]))
    n = int(np.searchsorted(t, seconds, side="left")) + 1           # through the first step with t ≥ seconds
    out = retimed(trace, t)
    return Trace(out.scene_seed, out.p0, out.t_elapsed_s[:n], out.ap[:n], out.action[:n], out.request[:n])


def timing_factor(env: list[Trace], extra_s: tuple[float, float, float], seconds: float, n_boot: int = 10_000) -> dict:
    """Over many scenes' environment episodes: per window, timed / env ITB_t (:func:`with_step_extras`)
    as the ratio of means with its 95 % paired bootstrap interval over scenes."""
    from policy.evaluate_report import paired_ratio

    timed = [with_step_extras(t, extra_s, seconds) for t in env]
    out = {"scenes": len(env)}
    for window, t_s in (("1min", min(60.0, seconds)), ("all", seconds)):
        r, lo, hi = paired_ratio([t.itb_t(t_s) for t in timed], [t.itb_t(t_s) for t in env], n_boot)
        out[window] = {"ratio": r, "lo": lo, "hi": hi}
    return out


def covers(trace: Trace, t_s: float) -> bool:
    """Whether the trace's steps reach ``t_s`` (its last step ends at or after it)."""
    return bool(trace.t_elapsed_s) and trace.t_elapsed_s[-1] >= t_s


def _mean_itb(traces: list[Trace], t_s: float, need_cover: bool) -> float | None:
    if not traces or (need_cover and not all(covers(t, t_s) for t in traces)):
        return None
    return float(np.mean([t.itb_t(t_s) for t in traces]))


def gap_row(traces: dict[str, list[Trace]], seconds: float) -> dict:
    """For one row, ``traces`` holding each name of :data:`TRACES` (one trace per flown scene, in
    the same scene order): per window (first minute, whole mission) the mean ITB_t of each trace,
    the factors of :data:`FACTORS` (None where a side is None or the ratio is not finite) and each
    trace's ITB_t per scene (``per_scene``, uncovered windows included, for a look at one scene)."""
    if set(traces) != set(TRACES):
        raise ValueError(f"gap_row needs the traces {TRACES}, got {sorted(traces)}")
    scenes = {name: [t.scene_seed for t in ts] for name, ts in traces.items()}
    if len({tuple(v) for v in scenes.values()}) != 1:
        raise ValueError(f"the traces are not of the same scenes: {scenes}")
    out = {"scenes": scenes["env"]}
    for window, t_s in (("1min", min(60.0, seconds)), ("all", seconds)):
        means = {name: _mean_itb(ts, t_s, need_cover=name == "replay_model") for name, ts in traces.items()}
        factors = {}
        for name, (num, den) in FACTORS.items():
            r = math.nan if means[num] is None or means[den] is None else ratio(means[num], means[den])
            factors[name] = r if math.isfinite(r) else None
        per_scene = {name: [t.itb_t(t_s) for t in ts] for name, ts in traces.items()}
        out[window] = {"itb_t": means, "factors": factors, "per_scene": per_scene}
    return out


def same_episode(a: Trace, b: Trace) -> bool:
    """Whether two traces are the same episode bit for bit (P_0, actions, APs, elapsed times)."""
    return (a.scene_seed, a.p0, a.action, a.ap, a.t_elapsed_s) == (b.scene_seed, b.p0, b.action, b.ap, b.t_elapsed_s)


def _x(v) -> str:
    return "—" if v is None else f"{v:.2f}×"


def _e(v) -> str:
    return "—" if v is None else f"{v:.2e}"


def gap_markdown(summary: dict) -> str:
    """``gap.md``: per row and window the five traces' mean ITB_t and the factors, each row's extras,
    the figures per scene, and the timing factor over the evaluation's episodes where there is one."""
    s = summary
    whole = "5 min" if s["seconds"] == 300 else f"{s['seconds']:g} s"
    lines = [f"### Where the flight parts from the environment: timing, actions, perception ({len(s['seeds'])} scenes, "
             f"speed ×{s['speed']:g})", "",
             "Mean ITB_t over the row's flown scenes. env: the environment's episode; timed: the same policy in the "
             "environment with each step lengthened by the flight's mean excess over the time model for its kind; "
             "replay: the flight's actions stepped in the environment at the flight's elapsed times; flight: the "
             "missions. timing = timed / env, actions = replay / timed, perception = flight / replay; their product "
             "is flight / env. replay at model time: the flight's actions at the environment's step times "
             "(— where they do not fill the window). hil.flight_gap explains.", "",
             "| platform | strategy | window | env | timed | replay at model time | replay | flight | timing | actions "
             "| perception | flight / env | actions at model time | timing of the flown actions |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for row in s["rows"].values():
        for window, name in (("1min", "first min"), ("all", whole)):
            m, f = row[window]["itb_t"], row[window]["factors"]
            lines.append("| " + " | ".join([row["platform"], row["label"], name] + [_e(m[t]) for t in TRACES]
                                           + [_x(f[k]) for k in FACTORS]) + " |")
    lines += ["", "The flight's mean excess over the time model per kind of step (vehicle s), which *timed* adds, and "
              "the mean steps per mission:", "",
              "| platform | strategy | move | stay | request | steps: env | timed | flight |", "|---|---|---|---|---|---|---|---|"]
    for row in s["rows"].values():
        x, n = row["step_extra_s"], row["steps"]
        lines.append("| " + " | ".join([row["platform"], row["label"]] + [f"{x[k]:+.3f}" for k in KINDS]
                                       + [f"{n[t]:.1f}" for t in ("env", "timed", "flight")]) + " |")
    lines += ["", "Per scene (ITB_t, ×1e-3; the scene whose factor is far from 1 is where to look):", "",
              "| platform | strategy | scene | window | env | timed | replay | flight |", "|---|---|---|---|---|---|---|---|"]
    for row in s["rows"].values():
        for i, seed in enumerate(row["scenes"]):
            for window, name in (("1min", "first min"), ("all", whole)):
                ps = row[window]["per_scene"]
                lines.append("| " + " | ".join([row["platform"], row["label"], str(seed), name]
                                               + [f"{1e3 * ps[t][i]:.2f}" for t in ("env", "timed", "replay", "flight")])
                             + " |")
    timed = {k: r for k, r in s["rows"].items() if r.get("timing_on_evaluation")}
    if timed:
        lines += ["", f"The timing factor alone on the evaluation's episodes ({s['evaluation']}/episodes): each episode "
                  "retimed with the row's extras above (exact for a policy that never reads the time), ratio of means "
                  "timed / env with its 95 % paired bootstrap interval over scenes:", "",
                  f"| platform | strategy | scenes | ITB_t first min | ITB_t {whole} |", "|---|---|---|---|---|"]
        for row in timed.values():
            t = row["timing_on_evaluation"]
            cell = lambda w: f"{t[w]['ratio']:.2f}× [{t[w]['lo']:.2f}, {t[w]['hi']:.2f}]"   # noqa: E731
            lines.append(f"| {row['platform']} | {row['label']} | {t['scenes']} | {cell('1min')} | {cell('all')} |")
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------- environment

def replay(env, flight: FlightTrace, each_step=None) -> tuple[Trace, Trace]:
    """The flight's actions stepped in ``env`` (an evaluation-mode :class:`policy.env.CuriosityEnv`
    whose ``eval_seconds`` the actions' model time does not reach) on the flight's scene: the trace
    at the environment's step times and the same steps at the flight's elapsed times.
    ``each_step(env, info)``, if given, is called after every step (to read the env's state there)."""
    s = flight.trace.scene_seed
    _, info = env.reset(seed=s, options={"scene_seed": s})
    model = Trace(scene_seed=s, p0=info["p0"])
    for a in flight.trace.action:
        _, _, terminated, truncated, info = env.step(int(a))
        if each_step is not None:
            each_step(env, info)
        model.add(info["t_elapsed"], info["ap"], a, a == REQUEST)
        if (terminated or truncated) and len(model.ap) < len(flight.trace.action):
            raise ValueError(f"scene {s}: the environment ended the replay after {len(model.ap)} of "
                             f"{len(flight.trace.action)} flown steps (its eval_seconds is too short)")
    return model, retimed(model, flight.trace.t_elapsed_s)


def _read(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise ValueError(f"{path}: cannot read it ({e}); run the flight check first "
                         "(curiosity evaluate --flight --out DIR)") from None


def _evaluation_episodes(folder: Path, row, seconds: float, ident_of) -> list[Trace]:
    """The episodes of ``row`` in an evaluation's folder (``curiosity evaluate``'s ``episodes/``)
    that today's code and agents would play (the same identity), in scene order."""
    from policy.evaluate import read_episode

    found = []
    for path in sorted((Path(folder) / "episodes" / row.key).glob("scene_*.json"),
                       key=lambda p: int(p.stem.split("_")[1])):
        saved = read_episode(path)
        if saved is not None and saved["config"] == ident_of(saved["config"]["scene_seed"], seconds):
            found.append(Trace.from_json(saved["trace"]))
    return found


def run_flight_gap(out: Path, rows: tuple[str, ...] | None = None, agents: Path = Path("policy/checkpoints"),
                   evaluation: Path | None = Path("docs/results"), progress: bool = True) -> dict:
    """The gap of every row (or ``rows``) of the flight check in ``out`` (its flight.json, flights/
    and env/episodes/, none flown again); with ``evaluation``, an evaluation's folder, also the
    timing factor over its episodes of the same rows (:func:`timing_factor`); writes ``gap.json``
    and ``gap.md`` into ``out``; the summary."""
    import torch
    from tqdm import tqdm

    from hil.flight_check import read_record, record_path
    from logs.files import atomic_write
    from policy.baselines import make_policy
    from policy.env import CuriosityEnv, EnvConfig
    from policy.evaluate import ROW_BY_KEY, episode_identity, episode_path, load_agents, read_episode
    from policy.reward import RewardConfig
    from policy.rollout import run_episode

    out = Path(out)
    check = _read(out / "flight.json")
    seeds, seconds = tuple(check["seeds"]), float(check["seconds"])
    keys = [k for k, r in check["rows"].items() if r["status"] == "ran"] if rows is None else list(rows)
    unknown = [k for k in keys if k not in check["rows"] or check["rows"][k]["status"] != "ran"]
    if unknown:
        raise ValueError(f"{out / 'flight.json'} has no flown row {unknown[0]!r}: it has "
                         f"{', '.join(k for k, r in check['rows'].items() if r['status'] == 'ran')}")
    agent_set = load_agents(agents, tool="curiosity evaluate --flight --gap", rows=[ROW_BY_KEY[k] for k in keys])
    torch.set_num_threads(1)                       # as the evaluation's workers (policy.evaluate.init_worker)
    bar = tqdm(total=3 * len(keys) * len(seeds), desc="gap episodes", unit="episode", disable=not progress)
    result = {}
    try:
        for key in keys:
            row = ROW_BY_KEY[key]
            recs = [read_record(out / record_path(Path(""), key, s)) for s in seeds]
            flights = [FlightTrace.from_json(r["flight"]) for r in recs if r and r["status"] == "flown"]
            if not flights:
                raise ValueError(f"{out}: row {key} has no flown mission on disk")
            def ident_of(s, secs, row=row):
                return episode_identity(row, s, secs, agent_set.sha256.get(row.policy), agent_set.world_version,
                                        agent_set.trainee_sha256, agent_set.epsilon.get(row.policy),
                                        agent_set.max_stays.get(row.policy, 0), agent_set.stay_break.get(row.policy, "any"))

            env_traces, idents = [], []
            for f in flights:
                s = f.trace.scene_seed
                ident = ident_of(s, seconds)
                saved = read_episode(episode_path(out / "env", key, s))
                if saved is None or saved["config"] != ident:
                    raise ValueError(f"{episode_path(out / 'env', key, s)}: not the episode today's code and agents "
                                     f"play (another agent, trainee or world): run `curiosity evaluate --flight --out {out}` "
                                     "again first, so that the environment's side is today's")
                env_traces.append(Trace.from_json(saved["trace"]))
                idents.append(ident)
            extras = step_extras(flights)
            kw = dict(platform=row.platform, mode="eval", eval_seeds=seeds, reward=RewardConfig(w_n=row.w_n),
                      prefetch=False, memory_scenes=2)
            plain = CuriosityEnv(EnvConfig(eval_seconds=seconds, **kw))
            timed_env = CuriosityEnv(EnvConfig(eval_seconds=seconds, step_extra_s=extra_tuple(extras), **kw))
            long_env = CuriosityEnv(EnvConfig(eval_seconds=100 * seconds, **kw))
            agent = None if row.agent_file is None else str(agent_set.present[row.policy])
            traces = {name: [] for name in TRACES}
            try:
                for f, ident, saved in zip(flights, idents, env_traces):
                    s = f.trace.scene_seed
                    policy = lambda env: make_policy(agent or ident["policy"], seed=ident["policy_seed"],  # noqa: E731
                                                     platform=row.platform, w_n=row.w_n, env=env,
                                                     **({} if agent is None else {"epsilon": ident["agent_epsilon"]}))
                    again = run_episode(plain, policy(plain), s)
                    if not same_episode(again, saved):
                        raise ValueError(f"scene {s}, row {key}: the environment no longer plays the episode on disk "
                                         "bit for bit; run `curiosity evaluate --flight` again first")
                    bar.update(1)
                    traces["env"].append(saved)
                    traces["timed"].append(run_episode(timed_env, policy(timed_env), s))
                    bar.update(1)
                    model, flown = replay(long_env, f)
                    traces["replay_model"].append(model)
                    traces["replay"].append(flown)
                    traces["flight"].append(f.trace)
                    bar.update(1)
            finally:
                for e in (plain, timed_env, long_env):
                    e.close()
            many = [] if evaluation is None or row.policy == "oracle" else \
                _evaluation_episodes(evaluation, row, seconds, ident_of)
            result[key] = {"label": row.label, "platform": row.platform, "step_extra_s": extras,
                           **gap_row(traces, seconds),
                           "timing_on_evaluation": timing_factor(many, extra_tuple(extras), seconds) if many else None,
                           "steps": {name: float(np.mean([len(t.ap) for t in ts])) for name, ts in traces.items()}}
    finally:
        bar.close()
    summary = {"folder": str(out), "seeds": list(seeds), "seconds": seconds, "speed": check["speed"],
               "evaluation": None if evaluation is None else str(evaluation), "rows": result}
    atomic_write(out / "gap.json", json.dumps(summary, indent=1).encode())
    atomic_write(out / "gap.md", gap_markdown(summary).encode())
    return summary
