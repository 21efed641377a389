"""How far from its grid point each decision frame of a flown mission was taken, from the mission logs.

For every step after the first, the frame the step decided on is taken as the first camera pose
(``/tf``, the camera in the disk's frame) stamped at or after the end of the step before, and set
against the grid point the step reports (``/policy/step``'s ``grid``): the horizontal distance in
metres, split by what the step before did (a move, or a stay or request). Prints per log folder
pattern the median, 90th percentile and largest distance; ``--json`` one JSON object per pattern.

Usage: .venv/bin/python scripts/capture_offset.py [--json] 'OUT/missions/ROW/scene_*/mission-*.mcap' ...
e.g.   .venv/bin/python scripts/capture_offset.py 'out/flight_B_1t/missions/agent_B_on_B/scene_*/mission-*.mcap'
"""
from __future__ import annotations

import glob
import json
import math
import sys

import numpy as np

from flight.geometry import DEFAULT_DISK, grid_to_enu
from logs.reader import read_log


def offsets(path: str) -> list[tuple[float, int]]:
    """``(metres from the grid point, the action of the step before)`` for each step after the first."""
    log = read_log(path, topics=("/policy/step", "/tf"))
    steps = sorted(log.messages["/policy/step"], key=lambda x: x[1]["index"])
    poses = sorted(log.messages["/tf"], key=lambda x: x[0])
    stamps = np.array([t for t, _ in poses])
    out = []
    for (t_prev, prev), (_, step) in zip(steps[:-1], steps[1:]):
        i = int(np.searchsorted(stamps, t_prev, side="left"))
        if i >= len(poses):
            break
        m = poses[i][1]["translation"]
        e, n, _ = grid_to_enu(DEFAULT_DISK, step["grid"]["orbit"], step["grid"]["angle"])
        out.append((math.hypot(m["x"] - e, m["y"] - n), int(prev["action"])))
    return out


def summary(distances: list[float]) -> dict:
    d = np.asarray(distances, float)
    return {"n": int(d.size), "median_m": float(np.median(d)), "p90_m": float(np.percentile(d, 90)),
            "max_m": float(d.max())} if d.size else {"n": 0}


def main(argv: list[str]) -> int:
    as_json = "--json" in argv
    patterns = [a for a in argv if a != "--json"]
    if not patterns or any(a.startswith("-") for a in patterns):
        print(__doc__)
        return 2
    for pattern in patterns:
        paths = sorted(glob.glob(pattern))
        if not paths:
            print(f"capture_offset: no log matches {pattern!r}", file=sys.stderr)
            return 2
        got = [o for p in paths for o in offsets(p)]
        row = {"pattern": pattern, "logs": len(paths), "after_move": summary([d for d, a in got if a >= 2]),
               "after_stay_or_request": summary([d for d, a in got if a < 2])}
        if as_json:
            print(json.dumps(row))
        else:
            m, s = row["after_move"], row["after_stay_or_request"]
            print(f"{pattern}: {len(paths)} logs; after a move median {m['median_m']:.2f} m, 90th percentile "
                  f"{m['p90_m']:.2f}, largest {m['max_m']:.2f} ({m['n']} steps); after a stay or request median "
                  f"{s.get('median_m', math.nan):.2f} m")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
