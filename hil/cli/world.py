"""``curiosity world``: render generated scenes (perception.world) to files.

``curiosity world render --seed S --out DIR [--size N]`` writes DIR/views.npz, DIR/scene.json and
DIR/contact_sheet.png atomically; ``curiosity world gallery --out DIR`` writes one small contact
sheet per subject type (the README's pictures).
"""
from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

from hil.cli import UsageError
from logs.files import atomic_write

MIN_CLI_SIZE, MAX_CLI_SIZE = 32, 1024
GALLERY_ANGLES = tuple(range(0, 30, 3))


def add_parser(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "world", help="render generated scenes: all 180 disk views, boxes, contact sheets",
        description="Generate a scene from a seed and render it from every point of the flight disk "
        "(6 orbits x 30 angles) with MuJoCo (headless, MUJOCO_GL=egl).")
    cmds = parser.add_subparsers(dest="world_command", metavar="ACTION")
    cmds.required = True
    p = cmds.add_parser("render", help="render one scene to DIR/views.npz, scene.json, contact_sheet.png",
                        description="Render all disk views of one scene. Files are written atomically: "
                        "on any error nothing is left in DIR. Seeds: see perception/world/seeds.py "
                        "(0..9999 are evaluation scenes).")
    p.add_argument("--seed", type=int, required=True, help="scene seed, a non-negative integer")
    p.add_argument("--out", type=Path, required=True, help="output folder (created; existing files replaced)")
    p.add_argument("--size", type=int, default=84, help=f"view side in pixels, {MIN_CLI_SIZE}..{MAX_CLI_SIZE} (default 84)")
    p.add_argument("--n-obs", type=int, default=None, help="number of obstructions (default: drawn from 20..25)")
    p.set_defaults(func=run_render)
    g = cmds.add_parser("gallery", help="one small contact sheet per subject type (README images)",
                        description="For each of the 7 subject types, render the first scene of that type "
                        "with seed >= DEMO_SEED (outside every training/evaluation split) and write "
                        "DIR/scene_<type>.png: all 6 orbits, every third angle, palette PNG.")
    g.add_argument("--out", type=Path, default=Path("docs/images"), help="output folder (default docs/images)")
    g.add_argument("--tile", type=int, default=64, help="tile side in the image, pixels (default 64)")
    g.set_defaults(func=run_gallery)


def check_out_dir(out: Path) -> None:
    """UsageError unless ``out`` can be created or written (checked before any rendering)."""
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out} exists and is not a folder; choose another path")
    probe = out
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise UsageError(f"--out {out}: {probe} is not a folder; choose another path")
    try:
        shutil.rmtree(tempfile.mkdtemp(prefix=".probe.", dir=probe))
    except OSError as exc:
        raise UsageError(f"--out {out}: cannot write in {probe} ({exc.strerror}); choose a writable folder") from exc


def _check_seed_size(seed: int, size: int) -> None:
    if seed < 0:
        raise UsageError(f"--seed must be a non-negative integer, got {seed}")
    if not MIN_CLI_SIZE <= size <= MAX_CLI_SIZE:
        raise UsageError(f"--size must be in {MIN_CLI_SIZE}..{MAX_CLI_SIZE} pixels, got {size}")


def render_to(seed: int, out: Path, size: int = 84, n_obs: int | None = None, status=None) -> dict:
    """Render scene ``seed`` at ``size`` and write it to ``out``; returns the written paths."""
    _check_seed_size(seed, size)
    check_out_dir(out)
    from perception.world.export import write_views
    from perception.world.generate import generate_scene
    from perception.world.render import SceneRenderer
    try:
        scene = generate_scene(seed, n_obs=n_obs)
    except ValueError as exc:
        raise UsageError(str(exc)) from exc
    print(f"rendering scene {seed} ({scene.subject.type}, {len(scene.obstructions)} obstructions): "
          f"{scene.disk.n_views} views at {size}x{size} ...", file=status or sys.stderr, flush=True)
    with SceneRenderer(sizes=(size,)) as renderer:
        views = renderer.render_disk(scene)[size]
    try:
        return write_views(views, out)
    except OSError as exc:
        raise UsageError(f"--out {out}: cannot write ({exc}); nothing was written") from exc


def run_render(args: argparse.Namespace) -> int:
    paths = render_to(args.seed, args.out, args.size, args.n_obs)
    for p in paths.values():
        print(p)
    return 0


def gallery_seeds(start: int | None = None) -> dict[str, int]:
    """The first seed >= ``start`` (default DEMO_SEED) of each subject type, in SUBJECT_TYPES order."""
    from perception.world.generate import generate_scene
    from perception.world.seeds import DEMO_SEED
    from perception.world.shapes import SUBJECT_TYPES
    seed, found = DEMO_SEED if start is None else start, {}
    while len(found) < len(SUBJECT_TYPES):
        found.setdefault(generate_scene(seed, n_obs=0).subject.type, seed)
        seed += 1
    return {t: found[t] for t in SUBJECT_TYPES}


def run_gallery(args: argparse.Namespace) -> int:
    if not 16 <= args.tile <= 256:
        raise UsageError(f"--tile must be in 16..256 pixels, got {args.tile}")
    check_out_dir(args.out)
    from tqdm import tqdm

    from perception.world.generate import generate_scene
    from perception.world.render import SceneRenderer
    from perception.world.sheet import contact_sheet, encode_png
    seeds = gallery_seeds()
    args.out.mkdir(parents=True, exist_ok=True)
    with SceneRenderer(sizes=(84,)) as renderer:
        for type_name, seed in tqdm(seeds.items(), desc="gallery", unit="scene"):
            views = renderer.render_disk(generate_scene(seed))[84]
            png = encode_png(contact_sheet(views, angles=GALLERY_ANGLES, tile_px=args.tile), colours=128)
            path = args.out / f"scene_{type_name}.png"
            atomic_write(path, png)
            print(f"{path} (seed {seed}, {len(png) // 1024} KiB)")
    return 0
