"""Does the trainee see in flight what it was built for? SITL camera frames against direct renders.

On VALIDATION scenes only (``perception.world.seeds.VAL_SEEDS``, never evaluation seeds), every
one of a scene's 180 grid views is made in these ways:

* **direct**: the environment's render, ``SceneRenderer.render_disk(scene, sizes=(84,))``, with its
  ground-truth boxes;
* **camera**: the SITL camera's path, ``hil.sim.camera.SitlCamera`` at the vehicle state of that
  grid point (748 × 420 ``render_camera`` → JPEG at the camera's quality → decode →
  ``FrameGeometry.view``), with the camera's truth box mapped to the view (``box_to_view``);
  also **raw**, the same without the JPEG step, to tell the JPEG from the render;
* **jitter**: the direct views with ±1 grey level of seeded noise on every channel, the floor of
  what any change of the pixels, however small, does to the figures (training rounds amplify
  small differences).

For each path: P_0 (the base trainee's AP@0.5 over the 180 views; ``study.ap_at`` runs the
cached path, bit-identical to ``Trainee.average_precision``) and the AP after ``--rounds``
training rounds on one seeded sequence of views (``study.oracle_schedule`` of the direct path's
visible views, kept to views visible in every path) with that path's boxes.
Also the mean absolute pixel difference of the views against the direct ones, and how many views'
visible flags and boxes differ. Prints one line per scene, the medians, and with ``--json`` one
JSON object as the last line.

Usage: MUJOCO_GL=egl .venv/bin/python scripts/camera_agreement.py [--scenes 10] [--rounds 10]
       [--quality Q] [--chroma 420|444] [--no-texture-match] [--json]
"""
from __future__ import annotations

import argparse
import json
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

PATHS = ("direct", "jitter", "raw", "camera")
HOME = (47.397742, 8.545594, 488.0)   # PX4's SITL home, the vehicle's default


def camera_views(camera: SitlCamera, placement: DiskPlacement, times: list, sizes: list) -> dict[str, tuple]:
    """The raw and JPEG camera views of every grid point (flattened, study order) and their boxes;
    appends each frame's capture time (render + truth + JPEG, seconds) and JPEG bytes."""
    disk, g = camera.scene.disk, camera.geometry
    raw, jpeg, boxes = [], [], []
    for seq, (k, j) in enumerate(all_grid_points(disk)):
        north, east, up = placement.home_relative_m(grid_to_enu(disk, k, j))
        t0 = time.perf_counter()
        shot = camera.capture(types.SimpleNamespace(t_s=0.0, north_m=north, east_m=east, up_m=up), seq)
        times.append(time.perf_counter() - t0)
        sizes.append(len(shot.frame.jpeg))
        raw.append(g.view(shot.rgb))
        jpeg.append(g.view(decode_jpeg(shot.frame.jpeg)))
        box = None if shot.truth.box is None else g.box_to_view(shot.truth.box)
        boxes.append(np.full(4, np.nan, np.float32) if box is None else box)
    box = np.stack(boxes).astype(np.float32)
    return {"raw": (np.stack(raw), box), "camera": (np.stack(jpeg), box)}


def measure(seed: int, renderer: SceneRenderer, trainee: Trainee, cfg: CameraConfig, rounds: int) -> dict:
    scene = generate_scene(seed)
    dv = renderer.render_disk(scene, sizes=(84,))[84]
    k, j = dv.box.shape[:2]
    paths = {"direct": (dv.rgb.reshape(k * j, 84, 84, 3), dv.box.reshape(k * j, 4).astype(np.float32))}
    placement = DiskPlacement.default(*HOME, scene.disk)
    rng = np.random.default_rng(seed)              # ±1 grey level on every channel: the sensitivity floor
    jitter = np.clip(paths["direct"][0].astype(np.int16) + rng.integers(-1, 2, paths["direct"][0].shape), 0, 255)
    paths["jitter"] = (jitter.astype(np.uint8), paths["direct"][1])
    times, sizes = [], []
    paths.update(camera_views(SitlCamera(scene, placement, renderer, cfg), placement, times, sizes))
    data = {name: study.SceneData(seed, scene.subject.type, k, j, np.ascontiguousarray(rgb), box,
                                  np.zeros((k * j, 0, 4), np.float32)) for name, (rgb, box) in paths.items()}
    direct = data["direct"]
    both = np.logical_and.reduce([d.visible for d in data.values()])
    order = study.oracle_schedule(direct, k * j, seed=0)
    schedule = np.resize(order[both[order]], rounds)
    out = {"seed": seed, "subject": scene.subject.type, "visible": int(direct.visible.sum()),
           "visible_differs": int(sum((d.visible != direct.visible).sum() for d in data.values())),
           "box_max_diff_px": float(np.nanmax(np.abs(data["camera"].box - direct.box)[both])) if both.any() else 0.0,
           "capture_ms": 1e3 * float(np.median(times)), "jpeg_kb": float(np.mean(sizes)) / 1024}
    for name, d in data.items():
        cache = trainee.prepare_views(d.rgb)
        p0, pr = study.ap_at(trainee, cache, d, schedule, [0, rounds]) if len(schedule) else (np.nan, np.nan)
        out[f"p0_{name}"], out[f"ap{rounds}_{name}"] = float(p0), float(pr)
        out[f"pixel_diff_{name}"] = float(np.abs(d.rgb.astype(np.int16) - direct.rgb).mean())
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", type=int, default=10, help="the first N validation seeds (default 10)")
    ap.add_argument("--rounds", type=int, default=10, help="training rounds (default 10)")
    ap.add_argument("--quality", type=int, default=CameraConfig().jpeg_quality,
                    help="JPEG quality (default the camera's)")
    ap.add_argument("--chroma", choices=("420", "444"), default=CameraConfig().jpeg_chroma,
                    help="JPEG chroma sampling (default the camera's)")
    ap.add_argument("--no-texture-match", action="store_true",
                    help="filter the ground at the frame's own mipmaps (CameraConfig.match_view_texture=False)")
    ap.add_argument("--json", action="store_true", help="one JSON object as the last line")
    args = ap.parse_args()
    cfg = CameraConfig(jpeg_quality=args.quality, jpeg_chroma=args.chroma, match_view_texture=not args.no_texture_match)
    trainee = Trainee()
    rows = []
    t0 = time.time()
    with SceneRenderer(sizes=(84,)) as renderer:
        for seed in seeds.VAL_SEEDS[:args.scenes]:
            r = measure(int(seed), renderer, trainee, cfg, args.rounds)
            rows.append(r)
            print(f"scene {r['seed']} ({r['subject']:<7}) visible {r['visible']:3d}  "
                  + "  ".join(f"{p}: P0 {r[f'p0_{p}']:.3f} AP{args.rounds} {r[f'ap{args.rounds}_{p}']:.3f} "
                              f"diff {r[f'pixel_diff_{p}']:.2f}" for p in PATHS)
                  + f"  flags differ {r['visible_differs']}  box diff ≤ {r['box_max_diff_px']:.1f} px", flush=True)
    summary = {"scenes": len(rows), "rounds": args.rounds, "jpeg_quality": args.quality, "jpeg_chroma": args.chroma,
               "match_view_texture": cfg.match_view_texture, "seconds": round(time.time() - t0, 1)}
    for metric in ("p0", f"ap{args.rounds}"):
        for p in PATHS:
            summary[f"median_{metric}_{p}"] = round(float(np.median([r[f"{metric}_{p}"] for r in rows])), 4)
        for p in PATHS[1:]:
            d = [r[f"{metric}_{p}"] - r[f"{metric}_direct"] for r in rows]
            summary[f"median_{metric}_diff_{p}"] = round(float(np.median(d)), 4)
            summary[f"max_abs_{metric}_diff_{p}"] = round(float(np.max(np.abs(d))), 4)
    for p in PATHS[1:]:
        summary[f"mean_pixel_diff_{p}"] = round(float(np.mean([r[f"pixel_diff_{p}"] for r in rows])), 3)
    summary["median_capture_ms"] = round(float(np.median([r["capture_ms"] for r in rows])), 1)
    summary["mean_jpeg_kb"] = round(float(np.mean([r["jpeg_kb"] for r in rows])), 1)
    print("medians: " + ", ".join(f"{k} {v}" for k, v in summary.items() if k.startswith("median")))
    if args.json:
        print(json.dumps({"summary": summary, "scenes": rows}))


if __name__ == "__main__":
    main()
