"""``curiosity demo``: the project's main job, one whole SITL learning mission (hil.demo)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hil.cli import UsageError

WHY_HEURISTIC = ("the daemon flies the heuristic: no trained agent beats it on validation scenes yet over both the "
                 "first minute and 5 minutes (Agent A leads its first minute and ties its 5: docs/AGENTS.md); "
                 "--policy policy/checkpoints/agent_A_wn0.pt flies Agent A")
"""The one line that says why the main job flies the hand-written policy (issue 22, item 5)."""


def add_parser(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "demo", help="fly one whole SITL mission: vehicle + camera, automatic operator, daemon; print its summary",
        description="Start the SITL vehicle and camera (curiosity sitl --scene-seed), the automatic operator "
        "(curiosity operator --auto) and the flight daemon (curiosity fly) as processes on loopback (Zenoh "
        "peer mode, multicast scouting off, no router); fly one mission (take-off, the policy over the disk "
        "asking the operator for boxes, return and landing); stop every process; print the mission's "
        "summary and 'log: PATH'. Writes the MCAP log (open it in Foxglove with logs/foxglove_layout.json), "
        "ap.png, frame.png and each process's output to --out.")
    parser.add_argument("--seconds", type=float, default=300.0, metavar="S",
                        help="mission time in vehicle seconds (default 300, the paper's battery)")
    parser.add_argument("--speed", type=float, default=3.0, metavar="K",
                        help="SITL speed factor (default 3: a 300-s mission in under 6 minutes of wall time)")
    parser.add_argument("--platform", default="A", choices=("A", "B", "native"),
                        help="platform profile of the daemon (default A)")
    parser.add_argument("--policy", default="heuristic", metavar="heuristic|random|PATH",
                        help="the daemon's policy (default heuristic; an agent PATH plays ε-greedily at its card's "
                        "act_epsilon)")
    parser.add_argument("--full-time", action="store_true",
                        help="fly the whole mission time even after AP wins (default: end on the win)")
    parser.add_argument("--out", type=Path, default=Path("out/demo"), help="output folder (default out/demo)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from hil.cli.extras import require
    require("jsbsim", "pymavlink", "mujoco")     # the SITL half of the demo, before any process starts
    from hil.demo import DemoConfig, run_demo

    try:
        cfg = DemoConfig(seconds=args.seconds, speed=args.speed, platform=args.platform, policy=args.policy,
                         out_dir=args.out, end_on_win=not args.full_time)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    print("curiosity demo: the Zenoh link is OPEN (no keys) but bound to loopback (127.0.0.1) only; a vehicle "
          "on a network uses curiosity keys init and --keys (the systemd units do)", file=sys.stderr, flush=True)
    if args.policy == "heuristic":
        print(f"curiosity demo: {WHY_HEURISTIC}", file=sys.stderr, flush=True)
    result = run_demo(cfg)
    if result.leftover:
        print(f"curiosity demo: processes still running after the stop: {', '.join(result.leftover)}", file=sys.stderr)
        return 1
    if result.returncode != 0:
        print(f"curiosity demo: the daemon failed (exit {result.returncode}); see {cfg.out_dir}/daemon.log",
              file=sys.stderr)
        return result.returncode or 1
    for name, path in result.pictures.items():
        print(f"{name}: {path}")
    return 0
