"""Scene generation plus rendering of all disk views with ground truth, seconds per scene.

Figures (medians over ``--seeds`` scenes, TRAIN_SEEDS from the start, after one warm-up scene
that is not counted): ``scene_s_84`` = generate + build the MuJoCo model and render context +
render the 180 views (RGB, instance mask, subject alone) + boxes at 84×84; ``scene_s_trainee``
the same at the trainee's resolution ``TRAINEE_SIZE`` (measured even when it is 84); the parts
(``generate_ms``, ``load_ms``, ``render_ms_per_view``); ``peak_rss_mb`` of the process.
"""
from __future__ import annotations

import argparse
import os
import resource
import statistics
import time

TARGET_SCENE_S_84 = 0.5
"""Issue #2's target: a whole scene at 84×84 in at most 0.5 s (median) on the 2 development cores."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seeds", type=int, default=7, help="scenes to time (at least 5; default 7)")
    parser.add_argument("--trainee-size", type=int, default=None,
                        help="time this size as scene_s_trainee instead of TRAINEE_SIZE (a what-if)")


def _time_scenes(renderer, seeds, size: int) -> dict[str, list[float]]:
    from perception.world.generate import generate_scene
    out: dict[str, list[float]] = {"scene": [], "generate": [], "load": [], "render": []}
    for seed in seeds:
        t0 = time.perf_counter()
        scene = generate_scene(seed)
        t1 = time.perf_counter()
        renderer.load(scene)
        t2 = time.perf_counter()
        views = renderer.render_disk(scene, sizes=(size,))[size]
        t3 = time.perf_counter()
        if views.rgb.shape[2] != size:
            raise RuntimeError("renderer returned views of the wrong size")
        for key, value in zip(out, (t3 - t0, t1 - t0, t2 - t1, t3 - t2)):
            out[key].append(value)
    return out


def run(args: argparse.Namespace) -> dict:
    if args.seeds < 5:
        raise ValueError(f"--seeds must be at least 5 (medians over >= 5 scenes), got {args.seeds}")
    from tqdm import tqdm

    from perception.world import TRAINEE_SIZE
    from perception.world.generate import generate_scene
    from perception.world.render import SceneRenderer
    from perception.world.seeds import TRAIN_SEEDS

    trainee_size = TRAINEE_SIZE if getattr(args, "trainee_size", None) is None else int(args.trainee_size)
    if not 16 <= trainee_size <= 1024:
        raise ValueError(f"--trainee-size must be in 16..1024, got {trainee_size}")
    load_before = os.getloadavg()[0]
    seeds = list(TRAIN_SEEDS[1:1 + args.seeds])
    t0 = time.perf_counter()
    renderer = SceneRenderer(sizes=tuple(dict.fromkeys((84, trainee_size))))
    init_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    renderer.render_disk(generate_scene(TRAIN_SEEDS[0]))      # warm-up: first context, shader set-up
    first_s = time.perf_counter() - t0
    with tqdm(total=2, desc="bench world", unit="pass", leave=False) as bar:
        at84 = _time_scenes(renderer, seeds, 84)
        bar.update()
        trainee = _time_scenes(renderer, seeds, trainee_size)
        bar.update()
    renderer.close()
    med = statistics.median
    n_views = generate_scene(seeds[0], n_obs=0).disk.n_views
    return {
        "scene_s_84": med(at84["scene"]),
        "scene_s_trainee": med(trainee["scene"]),
        "trainee_size": trainee_size,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "n_seeds": len(seeds),
        "n_views": n_views,
        "scene_s_84_min": min(at84["scene"]),
        "scene_s_84_max": max(at84["scene"]),
        "generate_ms": 1000.0 * med(at84["generate"]),
        "load_ms": 1000.0 * med(at84["load"]),
        "render_ms_per_view": 1000.0 * med(at84["render"]) / n_views,
        "renderer_init_s": init_s,
        "first_scene_s": first_s,
        "meets_target_0_5_s": med(at84["scene"]) <= TARGET_SCENE_S_84,
        "loadavg_1min_before": load_before,
    }
