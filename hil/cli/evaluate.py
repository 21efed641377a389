"""``curiosity evaluate``: the paper's experiments (Tables 1–2 and the figures), see policy.evaluate."""
from __future__ import annotations

import argparse
import json
from pathlib import Path


def add_parser(sub) -> None:
    p = sub.add_parser(
        "evaluate", help="the paper's Tables 1-2 and figures: every strategy on the same evaluation scenes",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Run evaluation-mode episodes (AP over all 180 views after every step, ended by "
        "elapsed time) of every strategy of the paper's Tables 1 and 2 on the same evaluation scenes: "
        "Agent A and Agent B on both platforms (matched and crossed), Random and the heuristic on both, "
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
        "examples:\n  curiosity evaluate --scenes 5 --out out/eval5          # a quick look\n"
        "  curiosity evaluate                                       # the paper's 50 scenes into docs/results\n"
        "  curiosity evaluate --ray                                 # as tasks of a local Ray instance\n"
        "  curiosity evaluate --ray HOST:6379                       # on a Ray cluster (curiosity installed on every node)")
    p.add_argument("--scenes", type=int, default=50, help="the first N evaluation seeds (default 50, the paper's)")
    p.add_argument("--seconds", type=float, default=300.0,
                   help="elapsed time per episode (default 300, the paper's 5 minutes; shorter for a smoke run)")
    p.add_argument("--out", type=Path, default=Path("docs/results"), help="output folder (default docs/results)")
    p.add_argument("--agents", type=Path, default=Path("policy/checkpoints"),
                   help="folder of the agent files (default policy/checkpoints)")
    p.add_argument("--jobs", type=int, default=None,
                   help="episodes run at once: worker processes, or Ray tasks in flight on a local instance "
                        "(default: the CPU count)")
    p.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                   help="run episodes as Ray tasks: alone, on a local Ray instance; with an address "
                        "(HOST:PORT or ray://...), on that cluster")
    p.add_argument("--rows", default=None,
                   help="comma-separated row keys to run (default all; see policy.evaluate.ROWS)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON on the last line")
    p.set_defaults(func=run)


def run(args) -> int:
    from hil.cli import UsageError
    from policy.evaluate import ROW_BY_KEY, EvaluateConfig, run_evaluation

    if args.jobs is not None and args.jobs < 1:
        raise UsageError(f"--jobs must be at least 1, got {args.jobs}")
    rows = None
    if args.rows:
        rows = tuple(k.strip() for k in args.rows.split(",") if k.strip())
        bad = [k for k in rows if k not in ROW_BY_KEY]
        if bad:
            raise UsageError(f"unknown row {bad[0]!r}: use some of {', '.join(ROW_BY_KEY)}")
    summary = run_evaluation(EvaluateConfig(scenes=args.scenes, seconds=args.seconds, out=args.out,
                                            agents=args.agents, jobs=args.jobs, ray=args.ray, rows=rows))
    for name in ("table1.md", "table2.md"):
        print((args.out / name).read_text())
    print(f"{summary['episodes_run']} episodes run, {summary['episodes_on_disk']} already on disk, "
          f"{summary['wall_s']:.0f} s wall time with {summary['jobs']} "
          f"{'Ray tasks' if args.ray else 'processes'}; outputs in {args.out}")
    if args.json:
        print(json.dumps(summary))
    return 0
