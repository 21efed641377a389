"""``curiosity evaluate``: the paper's experiments (Tables 1–2 and the figures), see policy.evaluate;
``curiosity evaluate --flight``: the flight check, see hil.flight_check."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def add_parser(sub) -> None:
    p = sub.add_parser(
        "evaluate", help="the paper's Tables 1-2 and figures: every strategy on the same evaluation scenes",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Run evaluation-mode episodes (AP over all 180 views after every step, ended by "
        "elapsed time) of every strategy of the paper's Tables 1 and 2 on the same evaluation scenes: "
        "Agent A and Agent B on both platforms (matched and crossed), Random, the heuristic and the privileged "
        "teacher (oracle: a lookahead on the simulation that reads true AP, a ceiling, sim only) on both, "
        "Agent A trained at w_n 0, 0.3, 0.6 and the w_n-conditioned agent at the same values. Writes the "
        "tables with the paper's values beside ours (95 % bootstrap intervals over scenes), the traces as "
        "CSV, and the figures. Resumable: a rerun skips the episodes already under --out with the same "
        "configuration.",
        epilog="agents read from --agents: agent_A_wn0.pt, agent_B_wn0.pt, agent_A_wn0.3.pt, "
        "agent_A_wn0.6.pt, agent_A_cond.pt (each with its .json card, as 'curiosity train' exports them);\n"
        "a missing one is named and its rows say 'not shipped'.\n\n"
        "outputs under --out: table1.md, table2.md, traces.csv, p_telapsed.csv, p_telapsed_A.png, "
        "p_telapsed_B.png,\n  p_telapsed_wn.png, actions.png, itb_tradeoff.png, summary.json, "
        "episodes/ROW/scene_SEED.json (one per episode)\n\n"
        "the flight check (--flight): the rows' policies (default Agent A on A, Agent B on B and the heuristic "
        "on both,\n  a control) fly the first --scenes evaluation scenes (default 5) as whole SITL missions of "
        "--seconds vehicle\n  seconds (curiosity sitl + curiosity operator --auto + curiosity fly, the whole "
        "time flown) at --speed\n  (default 3), and play the same scenes in the environment; the page compares "
        "ITB_t, P_telapsed and the\n  step times per action kind (Motion, Don't Move, Request), flight against "
        "environment, per platform.\n  About 2.5 min of wall time per 300-s mission at speed 3; resumable per "
        "mission (a failed one is flown\n  again). Outputs under --out (default docs/results/flight): flight.md, "
        "flight.json, flight_p_telapsed.png,\n  flights/ROW/scene_SEED.json (a record per mission), "
        "env/episodes/..., and missions/ROW/scene_SEED/\n  (each mission's MCAP log and process logs: large; "
        "commit without them: git add DIR ':!DIR/missions')\n\n"
        "the gap (written after every --flight; --flight --gap writes it alone and flies nothing): each flown "
        "row's\n  flight / environment ITB_t split into timing (the environment with the flight's step times), "
        "actions (the\n  flight's actions replayed in the environment) and perception (the flight against that "
        "replay): gap.md,\n  gap.json under --out (hil.flight_gap)\n\n"
        "examples:\n  curiosity evaluate --scenes 5 --out out/eval5          # a quick look\n"
        "  curiosity evaluate                                       # the paper's 50 scenes into docs/results\n"
        "  curiosity evaluate --ray                                 # as tasks of a local Ray instance\n"
        "  curiosity evaluate --ray HOST:6379                       # on a Ray cluster (curiosity installed on every node)\n"
        "  curiosity evaluate --flight --scenes 1 --out out/flight1 # the flight check on one scene (about 8 min)\n"
        "  curiosity evaluate --flight --rows heuristic_A --seconds 30 --speed 6   # a smoke run of the machinery\n"
        "  curiosity evaluate --flight --gap --out docs/results/flight   # where those missions part from the environment")
    p.add_argument("--scenes", type=int, default=None,
                   help="the first N evaluation seeds (default 50, the paper's; 5 with --flight)")
    p.add_argument("--seconds", type=float, default=300.0,
                   help="elapsed time per episode (default 300, the paper's 5 minutes; shorter for a smoke run)")
    p.add_argument("--out", type=Path, default=None,
                   help="output folder (default docs/results; docs/results/flight with --flight)")
    p.add_argument("--agents", type=Path, default=Path("policy/checkpoints"),
                   help="folder of the agent files (default policy/checkpoints)")
    p.add_argument("--jobs", type=int, default=None,
                   help="episodes run at once: worker processes, or Ray tasks in flight on a local instance "
                        "(default: the CPU count)")
    p.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                   help="run episodes as Ray tasks: alone, on a local Ray instance; with an address "
                        "(HOST:PORT or ray://...), on that cluster")
    p.add_argument("--rows", default=None,
                   help="comma-separated row keys to run (default all; see policy.evaluate.ROWS; with --flight "
                        "agent_A_on_A,agent_B_on_B,heuristic_A,heuristic_B)")
    p.add_argument("--flight", action="store_true",
                   help="the flight check: fly the rows as SITL missions and compare them with the environment")
    p.add_argument("--gap", action="store_true",
                   help="with --flight: fly nothing; split the flight / environment ratios of the missions in --out "
                        "into timing, actions and perception (gap.md, gap.json)")
    p.add_argument("--speed", type=float, default=None,
                   help="with --flight: the SITL speed factor, vehicle seconds per wall second (default 3; "
                        "a faster one inflates the flight's step times on a loaded machine)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON on the last line")
    p.set_defaults(func=run)


def _rows(text: str | None, known) -> tuple[str, ...] | None:
    from hil.cli import UsageError
    if not text:
        return None
    rows = tuple(k.strip() for k in text.split(",") if k.strip())
    bad = [k for k in rows if k not in known]
    if bad:
        raise UsageError(f"unknown row {bad[0]!r}: use some of {', '.join(known)}")
    return rows


def run(args) -> int:
    from hil.cli import UsageError
    from policy.evaluate import ROW_BY_KEY, EvaluateConfig, run_evaluation

    if args.gap and not args.flight:
        raise UsageError("--gap reads a flight check's missions: use it with --flight")
    if args.flight:
        return run_flight_gap(args) if args.gap else run_flight(args)
    if args.speed is not None:
        raise UsageError("--speed is the flight check's: use it with --flight")
    if args.jobs is not None and args.jobs < 1:
        raise UsageError(f"--jobs must be at least 1, got {args.jobs}")
    rows = _rows(args.rows, ROW_BY_KEY)
    out = args.out or Path("docs/results")
    summary = run_evaluation(EvaluateConfig(scenes=50 if args.scenes is None else args.scenes, seconds=args.seconds,
                                            out=out, agents=args.agents, jobs=args.jobs, ray=args.ray, rows=rows))
    for name in ("table1.md", "table2.md"):
        print((out / name).read_text())
    print(f"{summary['episodes_run']} episodes run, {summary['episodes_on_disk']} already on disk, "
          f"{summary['wall_s']:.0f} s wall time with {summary['jobs']} "
          f"{'Ray tasks' if args.ray else 'processes'}; outputs in {out}")
    if args.json:
        print(json.dumps(summary))
    return 0


def run_flight(args) -> int:
    from hil.cli import UsageError
    from hil.flight_check import DEFAULT_ROWS, DEFAULT_SPEED, FlightCheckConfig, run_flight_check
    from policy.evaluate import ROW_BY_KEY

    if args.jobs is not None or args.ray is not None:
        raise UsageError("--flight flies one mission at a time (their timing is what it measures): "
                         "--jobs and --ray are not for it")
    out = args.out or Path("docs/results/flight")
    summary = run_flight_check(FlightCheckConfig(
        scenes=5 if args.scenes is None else args.scenes, seconds=args.seconds,
        speed=DEFAULT_SPEED if args.speed is None else args.speed, out=out, agents=args.agents,
        rows=_rows(args.rows, ROW_BY_KEY) or DEFAULT_ROWS))
    print((out / "flight.md").read_text())
    flown = tuple(k for k, r in summary["rows"].items() if r["status"] == "ran" and r["missions_flown"])
    if flown:                                      # where the flight parts from the environment (flies nothing)
        from hil.flight_gap import run_flight_gap as gap
        try:
            summary["gap"] = gap(out, rows=flown, agents=args.agents)
            print(f"where the flight parts from the environment (timing, actions, perception): {out / 'gap.md'}")
        except ValueError as e:
            print(f"curiosity evaluate --flight: no gap page: {e}", file=sys.stderr)
    failed = [m for m in summary["missions"] if m["status"] != "flown"]
    print(f"{summary['missions_flown_now']} missions flown now ({len(failed)} failed), "
          f"{summary['missions_on_disk']} already on disk, {summary['flight_wall_s']:.0f} s wall time in flight, "
          f"{summary['env_episodes_run']} environment episodes run; outputs in {out} (mission logs in "
          f"{out / 'missions'})")
    if args.json:
        print(json.dumps(summary))
    return 1 if failed else 0


def run_flight_gap(args) -> int:
    from hil.cli import UsageError
    from hil.flight_gap import run_flight_gap as gap
    from policy.evaluate import ROW_BY_KEY

    if args.jobs is not None or args.ray is not None or args.speed is not None or args.scenes is not None:
        raise UsageError("--gap reads the missions already in --out: --jobs, --ray, --speed and --scenes are not for it")
    out = args.out or Path("docs/results/flight")
    try:
        summary = gap(out, rows=_rows(args.rows, ROW_BY_KEY), agents=args.agents)   # and docs/results' episodes
    except ValueError as e:
        raise UsageError(str(e)) from None
    print((out / "gap.md").read_text())
    if args.json:
        print(json.dumps(summary))
    return 0
