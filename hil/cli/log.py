"""``curiosity log summary FILE.mcap [--json] [--plot PNG]``: what a mission log says.

Prints duration, steps, actions by type, clicks, AP at start and end, ITB_t, ITB_u and, per
action type, the median measured step time against the paper's time model (``logs.summary``).
``--json`` prints one JSON object (keys ``logs.summary.JSON_KEYS``) as the last line; ``--plot``
writes AP against mission time as a PNG. A log cut short (its writer killed) is summarised as
far as it can be read, with a warning on stderr; a file that is not a readable MCAP log exits 1,
a missing one 2.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from hil.cli import UsageError


def add_parser(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("log", help="read mission logs (MCAP): summary",
                            description="Read the MCAP log of a mission.")
    cmds = parser.add_subparsers(dest="log_command", metavar="ACTION")
    cmds.required = True
    p = cmds.add_parser("summary", help="duration, steps, actions, clicks, AP, ITB_t, ITB_u, step times",
                        description="Summarise a mission log: duration, steps, actions by type, clicks, "
                        "AP at start and end, ITB_t = (AP_end - AP_start)/duration, ITB_u = "
                        "(AP_end - AP_start)/clicks, and per action type the median measured step "
                        "time against the paper's time model.")
    p.add_argument("file", type=Path, metavar="FILE.mcap", help="the mission log")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    p.add_argument("--plot", type=Path, metavar="PNG", help="also write AP against mission time to PNG")
    p.set_defaults(func=run_summary)


def run_summary(args: argparse.Namespace) -> int:
    from logs.reader import LogError
    from logs.summary import format_text, plot_ap, summarize_file

    if not args.file.is_file():
        raise UsageError(f"{args.file}: no such file" if not args.file.exists() else f"{args.file} is not a file")
    try:
        summary = summarize_file(args.file)
    except (LogError, OSError) as exc:
        print(f"curiosity log summary: error: {exc}", file=sys.stderr)
        return 1
    if not summary.complete:
        print(f"curiosity log summary: warning: {args.file} is truncated ({summary.note}); "
              "the summary covers what is readable", file=sys.stderr)
    if args.plot is not None:
        plot_ap(summary, args.plot, title=args.file.name)
    if args.json:
        print(json.dumps(summary.as_json(), allow_nan=False))
    else:
        print(format_text(summary, args.file))
        if args.plot is not None:
            print(f"plot: {args.plot}")
    return 0
