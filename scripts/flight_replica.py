"""The daemon's training rounds of a flown mission, made again offline from its log, and the same
rounds with the environment's frames or boxes in their place: which of the two the flight's AP
hangs on.

From the mission log (MCAP): each step's decision frame (``/camera/annotations`` is stamped with
it; its JPEG is in ``/camera/image``) and the box the daemon trained on there: the operator's box
for a request (``/annotation/reply``), else the tracked box logged at the decision (no round when
there was none). A fresh trainee trains one round per such step and is scored after it on the
scene's 180 direct views, as the daemon scores: **flight** (its frames, its boxes) gives the
logged AP (``max_abs_diff_logged``). The flight's actions are then stepped in the environment,
whose rounds (view and box) are recorded, and round for round:

* **env**: the environment's views and boxes;
* **flight frames, env boxes**: the daemon's frames with the environment's boxes;
* **env views, flight boxes**: the environment's views with the daemon's boxes.

Where the two mixed rows part from **env**, frames or boxes carry the difference. Also the IoU of
the two boxes of each round. An evaluation scene's log diagnoses a flight here; it decides nothing.

Usage: MUJOCO_GL=egl .venv/bin/python scripts/flight_replica.py [--rounds 25] [--json] MISSION.mcap PLATFORM SCENE_SEED
e.g.   scripts/flight_replica.py out/flight_hB_again/missions/heuristic_B/scene_3/mission-*.mcap B 3
"""
from __future__ import annotations

import argparse
import base64
import json

import cv2
import numpy as np

from flight.timing import REQUEST
from hil.flight_compare import flight_trace
from hil.flight_gap import replay
from logs.reader import read_log
from logs.records import annotation_boxes
from perception.frames import FrameGeometry
from policy.teacher import iou

ROWS = ("flight", "env", "flight frames, env boxes", "env views, flight boxes")


def flight_rounds(path: str, view_size: int = 84) -> tuple[list[dict], list[tuple[np.ndarray, np.ndarray]]]:
    """The log's steps (``/policy/step``, in order) and the daemon's rounds: ``(step index, view,
    box)`` per step that trained, the view as the daemon made it from the decision frame."""
    log = read_log(path, topics=("/policy/step", "/camera/annotations", "/camera/image", "/annotation/request",
                                 "/annotation/reply"))
    steps = sorted((m for _, m in log.messages["/policy/step"]), key=lambda m: m["index"])
    decisions = sorted(log.messages["/camera/annotations"], key=lambda x: x[0])
    if len(decisions) < len(steps):
        raise ValueError(f"{path}: {len(steps)} steps but {len(decisions)} decisions logged")
    jpeg = {t: m["data"] for t, m in log.messages["/camera/image"]}
    frame_of = {m["request_id"]: int(m["frame_t_ns"]) for _, m in log.messages["/annotation/request"]}
    reply = {frame_of[m["request_id"]]: m for _, m in log.messages["/annotation/reply"] if m["request_id"] in frame_of}
    geometry, rounds = None, []
    for index, (step, (t, annotation)) in enumerate(zip(steps, decisions)):
        raw = base64.b64decode(jpeg[t]) if isinstance(jpeg[t], str) else bytes(jpeg[t])
        bgr = cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_COLOR)
        if geometry is None:
            geometry = FrameGeometry(bgr.shape[1], bgr.shape[0], view_size)
        box = None
        if step["action"] == REQUEST:
            got = reply.get(t)
            if got is not None and got.get("box_px") is not None:
                box = geometry.box_to_view(np.asarray(got["box_px"], float))
        else:
            box = annotation_boxes(annotation).get("tracked")
            box = None if box is None else geometry.box_to_view(np.asarray(box, float))
        if box is not None:
            rounds.append((index, geometry.view(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)), np.asarray(box, np.float32)))
    return steps, rounds


def env_rounds(env, flight) -> list[tuple[int, np.ndarray]]:
    """The flight's actions stepped in ``env`` (:func:`hil.flight_gap.replay`): the (view index,
    box) of each of the environment's rounds."""
    got, real = [], env.trainee.train_round_cached

    def recorded(cache, view, box):
        got.append((int(view), np.asarray(box, np.float32).copy()))
        return real(cache, view, box)
    env.trainee.train_round_cached = recorded
    try:
        replay(env, flight)
    finally:
        env.trainee.train_round_cached = real
    return got


def replicate(path: str, platform: str, scene_seed: int, n_rounds: int) -> dict:
    from perception.trainee import Trainee
    from policy.env import CuriosityEnv, EnvConfig

    steps, flown = flight_rounds(path)
    env = CuriosityEnv(EnvConfig(platform=platform, mode="eval", eval_seconds=1e6, eval_seeds=(scene_seed,),
                                 prefetch=False, memory_scenes=1))
    try:
        envs = env_rounds(env, flight_trace(steps, scene_seed))
        views, boxes = env.views.rgb.reshape(-1, *env.views.rgb.shape[-3:]), env.views.box.reshape(-1, 4)
        trainee = Trainee(env.trainee.cfg)
    finally:
        env.close()
    cache, every = trainee.prepare_views(views), np.arange(len(boxes))
    n = min(n_rounds, len(flown), len(envs))
    inputs = {"flight": [(v, b) for _, v, b in flown[:n]],
              "env": [(views[i], b) for i, b in envs[:n]],
              "flight frames, env boxes": [(v, b) for (_, v, _), (_, b) in zip(flown[:n], envs[:n])],
              "env views, flight boxes": [(views[i], b) for (i, _), (_, _, b) in zip(envs[:n], flown[:n])]}
    ap = {}
    for name in ROWS:
        trainee.reset()
        ap[name] = []
        for view, box in inputs[name]:
            trainee.train_round(view, box)
            ap[name].append(float(trainee.average_precision_cached(cache, every, boxes)))
    logged = [float(steps[i]["ap"]) for i, _, _ in flown[:n]]
    return {"log": str(path), "scene_seed": scene_seed, "rounds": n, "flight_rounds": len(flown),
            "env_rounds": len(envs), "ap": ap, "logged_ap": logged,
            "max_abs_diff_logged": float(np.max(np.abs(np.subtract(ap["flight"], logged)))) if n else 0.0,
            "box_iou": [iou(f, e) for (_, _, f), (_, e) in zip(flown[:n], envs[:n])]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__.split("\n\n", 1)[1])
    ap.add_argument("log", help="a mission's MCAP log (curiosity evaluate --flight keeps them under OUT/missions)")
    ap.add_argument("platform", choices=("A", "B"))
    ap.add_argument("scene_seed", type=int, help="the scene the mission flew (its flight record's scene_seed)")
    ap.add_argument("--rounds", type=int, default=25, help="rounds to make again (default 25)")
    ap.add_argument("--json", action="store_true", help="one JSON object as the last line")
    args = ap.parse_args(argv)
    if args.rounds < 1:
        ap.error("--rounds must be at least 1")
    r = replicate(args.log, args.platform, args.scene_seed, args.rounds)
    print(f"{r['rounds']} rounds (flight {r['flight_rounds']}, environment {r['env_rounds']}); the flight made "
          f"again gives the logged AP to {r['max_abs_diff_logged']:.1e}")
    print(f"{'logged in flight':26s} " + " ".join(f"{a:.2f}" for a in r["logged_ap"]))
    for name in ROWS:
        print(f"{name:26s} " + " ".join(f"{a:.2f}" for a in r["ap"][name]))
    print(f"{'IoU of the two boxes':26s} " + " ".join(f"{v:.2f}" for v in r["box_iou"]))
    if args.json:
        print(json.dumps(r))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
