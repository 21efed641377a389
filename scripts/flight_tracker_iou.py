"""How well the tracker held the subject in flight, against the environment on the same actions.

For each mission of a flight check's row: every decision's tracked box against the SITL's true
box in the same frame (``/camera/annotations``: the boxes labelled "tracked" and "truth"; IoU 0
where the subject is not in view), and the flight's actions replayed in the environment
(``hil.flight_gap.replay``) with the environment's tracked box after each step against
the view's true box. Prints per scene the decisions with a tracked box, their mean IoU and the
share under 0.5, both ways; ``--json`` one JSON object per scene.

Usage: MUJOCO_GL=egl .venv/bin/python scripts/flight_tracker_iou.py [--json] FLIGHT_CHECK_DIR ROW
e.g.   scripts/flight_tracker_iou.py out/flight_hB_again heuristic_B      (the mission logs must be there)
"""
from __future__ import annotations

import glob
import json
import sys
from pathlib import Path

import numpy as np

from hil.flight_compare import FlightTrace
from hil.flight_gap import replay
from logs.reader import read_log
from logs.records import annotation_boxes
from policy.teacher import iou      # 0 where either box is missing or NaN (the subject out of view)


def flight_ious(log_path: str) -> list[float]:
    """Per decision with a tracked box, its IoU with the true box of that frame."""
    log = read_log(log_path, topics=("/camera/annotations",))
    out = []
    for _, m in log.messages["/camera/annotations"]:
        boxes = annotation_boxes(m)
        if "tracked" in boxes:
            out.append(iou(boxes["tracked"], boxes.get("truth")))
    return out


def env_ious(env, flight: FlightTrace) -> list[float]:
    """The flight's actions stepped in ``env``: per step with a tracked box, its IoU with the view's true box."""
    out = []

    def tracked(env, _info):
        if env.track_box is not None:
            out.append(iou(list(env.track_box), env.views.box.reshape(-1, 4)[env.view_index]))
    replay(env, flight, each_step=tracked)
    return out


def main(argv: list[str]) -> int:
    as_json = "--json" in argv
    args = [a for a in argv if a != "--json"]
    if len(args) != 2:
        print(__doc__)
        return 2
    folder, row = Path(args[0]), args[1]
    check = json.loads((folder / "flight.json").read_text())
    from policy.env import CuriosityEnv, EnvConfig
    env = CuriosityEnv(EnvConfig(platform=check["rows"][row]["platform"], mode="eval", eval_seconds=1e6,
                                 eval_seeds=tuple(check["seeds"]), prefetch=False, memory_scenes=2))
    try:
        for s in check["seeds"]:
            logs = glob.glob(str(folder / "missions" / row / f"scene_{s}" / "mission-*.mcap"))
            if not logs:
                print(f"flight_tracker_iou: no mission log for {row} scene {s} under {folder}/missions", file=sys.stderr)
                return 2
            flight = FlightTrace.from_json(json.loads((folder / "flights" / row / f"scene_{s}.json").read_text())["flight"])
            fl, ev = np.array(flight_ious(logs[0])), np.array(env_ious(env, flight))
            got = {"scene": s, "flight": {"tracked": len(fl), "mean_iou": float(fl.mean()), "under_0.5": float(np.mean(fl < 0.5))},
                   "env": {"tracked": len(ev), "mean_iou": float(ev.mean()), "under_0.5": float(np.mean(ev < 0.5))}}
            if as_json:
                print(json.dumps(got))
            else:
                f, e = got["flight"], got["env"]
                print(f"scene {s}: flight {f['tracked']} tracked, IoU {f['mean_iou']:.3f}, under 0.5 {f['under_0.5']:.2f}"
                      f" | environment {e['tracked']} tracked, IoU {e['mean_iou']:.3f}, under 0.5 {e['under_0.5']:.2f}")
    finally:
        env.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
