"""``curiosity service install``: put the systemd units and a default config in place (hil.service)."""
from __future__ import annotations

import argparse
from pathlib import Path

from hil.cli import UsageError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("service", help="install the systemd units (companion daemon, SITL host, operator)",
                       description="Write the systemd units of systemd/ to ROOT/etc/systemd/system with this "
                       "checkout as their prefix, and a commented default config to ROOT/etc/curiosity/daemon.toml "
                       "unless one exists; then print the commands that create the service user and enable "
                       "the units (nothing is enabled or started here).")
    actions = p.add_subparsers(dest="action", metavar="ACTION")
    actions.required = True
    inst = actions.add_parser("install", help="write the units and the default config")
    inst.add_argument("--prefix", type=Path, default=Path(__file__).resolve().parents[2],
                      help="project root holding .venv (default: this checkout)")
    inst.add_argument("--root", type=Path, default=Path("/"), help="file system root to install under (default /)")
    inst.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from hil.service import NEXT_STEPS, install_units

    try:
        written = install_units(args.prefix, args.root)
    except (ValueError, PermissionError) as exc:
        raise UsageError(str(exc)) from None
    for path in written:
        print(f"wrote {path}")
    print(NEXT_STEPS)
    return 0
