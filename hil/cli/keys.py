"""``curiosity keys init``: the CA and certificates of the locked-down operator link (hil.link.pki)."""
from __future__ import annotations

import argparse
from pathlib import Path

from hil.cli import UsageError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("keys", help="make the CA and certificates for Zenoh over TLS (--keys DIR elsewhere)",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="Make the certificates that lock the operator link down: Zenoh over TLS with "
                       "mutual authentication, and access rules with default deny (an operator may only answer "
                       "requests and declare its own presence for its own vehicle, and watch that vehicle's "
                       "requests, frames and status). Give the same DIR to every process as --keys DIR (the daemon: "
                       "[zenoh] keys in its config).\n\n"
                       "DIR/ca.pem, ca.key                       the CA (keep ca.key where you run keys init)\n"
                       "DIR/VEHICLE/vehicle.pem, .key            daemon, camera and SITL of VEHICLE\n"
                       "DIR/VEHICLE/operators/NAME.pem, .key     one operator\n\n"
                       "Copy to the vehicle: ca.pem, VEHICLE/vehicle.*, VEHICLE/operators/*.pem (certificates "
                       "only: they are the list of operators let in). Copy to an operator's laptop: ca.pem and "
                       "VEHICLE/operators/NAME.*. Private keys are written 0600.")
    actions = p.add_subparsers(dest="action", metavar="ACTION")
    actions.required = True
    init = actions.add_parser("init", help="make a CA (unless DIR has one) and the vehicle's and operators' certificates",
                              description="Make DIR/ca.pem and ca.key unless they exist, then the certificate of "
                              "--vehicle and one per --operator, signed by that CA. Run it again with another "
                              "--vehicle, or new --operator names, to add to the same DIR; existing keys are "
                              "never replaced without --force.")
    init.add_argument("dir", type=Path, metavar="DIR", help="the keys directory (made if missing)")
    init.add_argument("--vehicle", default="sitl", metavar="ID", help="vehicle name, as in the Zenoh keys (default sitl)")
    init.add_argument("--operator", action="append", default=[], metavar="NAME",
                      help="an operator of that vehicle (repeatable)")
    init.add_argument("--host", action="append", default=[], metavar="NAME|IP",
                      help="a DNS name or address the vehicle is reached at, e.g. 192.168.1.10 (repeatable; "
                      "localhost, 127.0.0.1 and ::1 always): peers check the name they connect to against it")
    init.add_argument("--days", type=int, default=730, help="validity of the certificates in days (default 730)")
    init.add_argument("--force", action="store_true", help="replace the named certificates and keys if they exist")
    init.add_argument("--new-ca", action="store_true",
                      help="with --force: replace the CA too (every certificate it signed stops working)")
    init.set_defaults(func=run_init)


def run_init(args: argparse.Namespace) -> int:
    from hil.link.pki import KeysError, KeysPlan, init_keys

    try:
        plan = KeysPlan(vehicle=args.vehicle, operators=tuple(args.operator), hosts=tuple(args.host),
                        days=args.days, force=args.force, new_ca=args.new_ca)
        report = init_keys(args.dir, plan)
    except KeysError as exc:
        raise UsageError(str(exc)) from None
    for path in report.written:
        print(f"wrote {path}")
    for path in report.kept:
        print(f"kept  {path}")
    d, v = args.dir, args.vehicle
    print(f"vehicle: copy {d}/ca.pem, {d}/{v}/vehicle.pem, {d}/{v}/vehicle.key and {d}/{v}/operators/*.pem; "
          f"run with --keys {d} (daemon: [zenoh] keys = \"{d}\")")
    for name in args.operator:
        print(f"operator {name}: copy {d}/ca.pem and {d}/{v}/operators/{name}.pem, .key to the same paths "
              f"on the laptop; run curiosity operator --keys {d} --vehicle {v} --name {name} ...")
    return 0
