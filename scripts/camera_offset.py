"""Does the trainee learn less from frames taken off the grid point? The flight's capture offset, on
VALIDATION scenes only (``perception.world.seeds.VAL_SEEDS``).

In the flight check's missions the frame the daemon decides on after a move is taken a median
0.5 m (90th percentile 0.9–1.1 m) from the grid point: the vehicle stops inside its 1-m acceptance
radius (docs/RESULTS.md, "Where the flight parts from the environment"). The daemon trains on
those frames but scores AP on the scene's direct views. Here, per scene, the trainee is trained
on one seeded sequence of visible views (``study.oracle_schedule``) made four ways, each with its
own truth boxes, and scored after each round count on the **direct** views:

* **direct**: the environment's render (the environment's own case);
* **camera**: the SITL camera's path at the grid point (``SitlCamera.capture``, as
  ``scripts/camera_agreement.py``);
* **offset D**: the same camera path with the vehicle ``D`` metres from the grid point in a
  seeded random horizontal direction, one per view (``--offset`` may be given more than once);
* **jitter**: the direct views with ±1 grey level of seeded noise, the floor of what any change
  of the pixels does to these figures.

Prints one line per scene, then the mean of each path's AP minus direct's at each round count
with its 95 % bootstrap interval over scenes; ``--json`` adds one JSON object as the last line.

Usage: MUJOCO_GL=egl .venv/bin/python scripts/camera_offset.py [--scenes 10] [--rounds 10,30]
       [--offset 0.5 --offset 1.0] [--first 0] [--json]
"""
from __future__ import annotations

import argparse
import json
import math
import time
import types

import numpy as np

from flight.geometry import all_grid_points, grid_to_enu
from hil.sim.camera import CameraConfig, SitlCamera, decode_jpeg
from hil.sim.placement import DiskPlacement
from perception import study
from perception.trainee import Trainee
from perception.world import generate_scene, seeds
from perception.world.render import SceneRenderer
from policy.evaluate_report import bootstrap_mean

HOME = (47.397742, 8.545594, 488.0)   # PX4's SITL home, the vehicle's default (as camera_agreement.py)


def camera_path(camera: SitlCamera, placement: DiskPlacement, offset_m: float, rng) -> tuple[np.ndarray, np.ndarray]:
    """The camera's 84-px views of every grid point (study order) and their truth boxes, each taken
    ``offset_m`` metres from its grid point in a random horizontal direction (0: at the point)."""
    disk, g = camera.scene.disk, camera.geometry
    views, boxes = [], []
    for seq, (k, j) in enumerate(all_grid_points(disk)):
        e, n, u = grid_to_enu(disk, k, j)
        a = rng.uniform(0.0, 2.0 * math.pi)
        north, east, up = placement.home_relative_m((e + offset_m * math.sin(a), n + offset_m * math.cos(a), u))
        shot = camera.capture(types.SimpleNamespace(t_s=0.0, north_m=north, east_m=east, up_m=up), seq)
        views.append(g.view(decode_jpeg(shot.frame.jpeg)))
        box = None if shot.truth.box is None else g.box_to_view(shot.truth.box)
        boxes.append(np.full(4, np.nan, np.float32) if box is None else box)
    return np.stack(views), np.stack(boxes).astype(np.float32)


def trained_then_scored(trainee: Trainee, train: study.SceneData, score: study.SceneData, schedule, at) -> list[float]:
    """AP over every view of ``score`` after each round count in ``at`` of ``schedule`` trained on
    ``train``'s views with ``train``'s boxes (the trainee reset first)."""
    train_cache, score_cache = trainee.prepare_views(train.rgb), trainee.prepare_views(score.rgb)
    everything = np.arange(len(score.box))
    trainee.reset()
    out = {}
    for r in range(max(at) + 1):
        if r:
            view = int(schedule[r - 1])
            trainee.train_round_cached(train_cache, view, train.box[view])
        if r in at:
            out[r] = trainee.average_precision_cached(score_cache, everything, score.box)
    return [float(out[r]) for r in at]


def measure(seed: int, renderer: SceneRenderer, trainee: Trainee, offsets, at) -> dict:
    scene = generate_scene(seed)
    dv = renderer.render_disk(scene, sizes=(84,))[84]
    k, j = dv.box.shape[:2]
    paths = {"direct": (dv.rgb.reshape(k * j, 84, 84, 3), dv.box.reshape(k * j, 4).astype(np.float32))}
    rng = np.random.default_rng(seed)
    jitter = np.clip(paths["direct"][0].astype(np.int16) + rng.integers(-1, 2, paths["direct"][0].shape), 0, 255)
    paths["jitter"] = (jitter.astype(np.uint8), paths["direct"][1])
    placement = DiskPlacement.default(*HOME, scene.disk)
    camera = SitlCamera(scene, placement, renderer, CameraConfig())
    for d in (0.0, *offsets):
        paths["camera" if d == 0 else f"offset {d:g}"] = camera_path(camera, placement, d, np.random.default_rng([seed, 7]))
    data = {name: study.SceneData(seed, scene.subject.type, k, j, np.ascontiguousarray(rgb), box,
                                  np.zeros((k * j, 0, 4), np.float32)) for name, (rgb, box) in paths.items()}
    direct = data["direct"]
    both = np.logical_and.reduce([d.visible for d in data.values()])
    order = study.oracle_schedule(direct, k * j, seed=0)
    schedule = np.resize(order[both[order]], max(at))
    out = {"seed": seed, "subject": scene.subject.type, "visible": int(direct.visible.sum()), "ap": {}}
    for name, d in data.items():
        out["ap"][name] = trained_then_scored(trainee, d, direct, schedule, at) if len(schedule) else [math.nan] * len(at)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", type=int, default=10, help="validation scenes (default 10)")
    ap.add_argument("--first", type=int, default=0, help="the first of them, VAL_SEEDS[first:first+scenes] (default 0)")
    ap.add_argument("--rounds", default="10,30", help="round counts to score after, comma-separated (default 10,30)")
    ap.add_argument("--offset", type=float, action="append", default=None,
                    help="metres off the grid point (repeatable; default 0.5 and 1.0)")
    ap.add_argument("--json", action="store_true", help="one JSON object as the last line")
    args = ap.parse_args()
    at = [0] + [int(r) for r in args.rounds.split(",")]
    if min(at[1:]) < 1:
        ap.error("--rounds must be positive")
    offsets = args.offset or [0.5, 1.0]
    if any(not (d > 0 and math.isfinite(d)) for d in offsets):
        ap.error("--offset must be positive metres")
    trainee, rows, t0 = Trainee(), [], time.time()
    with SceneRenderer(sizes=(84,)) as renderer:
        for seed in seeds.VAL_SEEDS[args.first:args.first + args.scenes]:
            r = measure(int(seed), renderer, trainee, offsets, at)
            rows.append(r)
            print(f"scene {r['seed']} ({r['subject']:<7}) " + "  ".join(
                f"{p}: " + "/".join(f"{v:.3f}" for v in aps) for p, aps in r["ap"].items()), flush=True)
    names = list(rows[0]["ap"])
    summary = {"scenes": len(rows), "first": args.first, "rounds": at, "offsets_m": offsets,
               "seconds": round(time.time() - t0, 1), "minus_direct": {}}
    for name in names[1:]:
        per = {}
        for i, r_at in enumerate(at):
            diff = [r["ap"][name][i] - r["ap"]["direct"][i] for r in rows]
            m, lo, hi = bootstrap_mean(diff, 10_000)
            per[str(r_at)] = {"mean": m, "lo": lo, "hi": hi}
        summary["minus_direct"][name] = per
        print(f"{name:>10} − direct: " + "  ".join(f"after {r}: {v['mean']:+.3f} [{v['lo']:+.3f}, {v['hi']:+.3f}]"
                                                for r, v in per.items()))
    if args.json:
        print(json.dumps({"summary": summary, "scenes": rows}))


if __name__ == "__main__":
    main()
