"""``curiosity operator``: an operator for the flight daemon (today: ``--auto``, the simulated human)."""
from __future__ import annotations

import argparse
import signal
import threading

from hil.cli import UsageError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "operator", help="answer the daemon's annotation requests over Zenoh (--auto: from SITL truth)",
        description="Join the vehicle's Zenoh link as an operator. --auto is the SITL harness's simulated "
        "human: it answers each annotation request after the click time with the subject's box from "
        "curiosity/VEHICLE/sim/truth (optionally with noise), or 'no target' when the subject is not in "
        "view. Peer mode, multicast scouting off: give the daemon's endpoint with --connect (default "
        "tcp/127.0.0.1:7447) or let the daemon connect to --listen. Ctrl-C stops it.")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--auto", action="store_true", help="the automatic operator (answers from sim/truth)")
    mode.add_argument("--web", action="store_true", help="the web operator (not built yet)")
    p.add_argument("--vehicle", default="sitl", metavar="ID", help="vehicle name in the keys (default sitl)")
    p.add_argument("--name", default="auto", help="operator name, unique per vehicle (default auto)")
    p.add_argument("--click-s", type=float, default=0.9, metavar="S",
                   help="vehicle seconds per annotation, the paper's t_click (default 0.9)")
    p.add_argument("--speed", type=float, default=1.0, metavar="K",
                   help="SITL speed factor: the wall click time is click-s / K (default 1)")
    p.add_argument("--noise-px", type=float, default=0.0, metavar="N",
                   help="Gaussian noise on each box coordinate, pixels (default 0)")
    p.add_argument("--seed", type=int, default=0, help="seed of the noise (default 0)")
    p.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                   help="Zenoh endpoint to listen on, e.g. tcp/127.0.0.1:7447 (repeatable)")
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="Zenoh endpoint to connect to (repeatable; default tcp/127.0.0.1:7447 "
                   "when neither --listen nor --connect is given)")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="stop after S wall seconds (default: run until Ctrl-C or SIGTERM)")
    p.add_argument("--status-every", type=float, default=5.0, metavar="S",
                   help="wall seconds between status lines (default 5; 0 = none)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.web:
        raise UsageError("the web operator (--web) is not built yet (a later issue); use --auto")
    if not args.auto:
        raise UsageError("choose an operator: --auto (the simulated human; --web comes later)")
    from hil.link.session import DEFAULT_ENDPOINT, check_endpoint
    from hil.operator.auto import AutoOperatorConfig, serve

    config = AutoOperatorConfig(vehicle=args.vehicle, name=args.name, click_s=args.click_s,
                                noise_px=args.noise_px, speed=args.speed, seed=args.seed)
    listen = [check_endpoint(e) for e in args.listen]
    connect = [check_endpoint(e) for e in args.connect] or ([] if listen else [DEFAULT_ENDPOINT])
    stop = threading.Event()
    previous = signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        stats = serve(config, listen, connect, stop=stop, duration_s=args.duration,
                      status_every_s=args.status_every)
    except KeyboardInterrupt:
        return 0
    finally:
        signal.signal(signal.SIGTERM, previous)
    print(f"operator {config.name}: done, {stats.requests} requests, {stats.boxes} boxes, "
          f"{stats.no_target} no target")
    return 0
