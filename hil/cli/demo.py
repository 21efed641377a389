"""``curiosity demo``: the project's main job (for now: one rendered scene and its contact sheet).

Until the SITL mission exists, the demo renders the demo scene (``perception.world.seeds.DEMO_SEED``,
outside every training and evaluation split) from all 180 disk points and writes
``out/demo/{views.npz, scene.json, contact_sheet.png}``, printing the contact sheet's path.
"""
from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "demo", help="the demo: render the demo scene and write its contact sheet to out/demo/",
        description="Render the demo scene (seed DEMO_SEED = 500000) from every disk view and write its "
        "views, parameters and contact sheet to --out (default out/demo).")
    parser.add_argument("--out", type=Path, default=Path("out/demo"), help="output folder (default out/demo)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from hil.cli.world import render_to
    from perception.world.seeds import DEMO_SEED
    paths = render_to(DEMO_SEED, args.out, size=84)
    print(f"contact sheet: {paths['contact_sheet.png']}")
    return 0
