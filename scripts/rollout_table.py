"""Collect `curiosity rollout --out DIR` summaries into the table and plots of docs/BENCHMARKS.md.

Usage: .venv/bin/python scripts/rollout_table.py out/rollout_*   (writes docs/images/p_telapsed_{A,B}.png,
prints a Markdown table)
"""
import json
import sys
from pathlib import Path

import numpy as np

from policy.rollout import plot_p_telapsed

KEYS = ("itb_t_5min", "itb_u_5min", "itb_t_1min", "itb_u_1min", "clicks", "p0", "p0_median", "p_20s_median",
        "p_60s", "p_final")


def main(dirs: list[str]) -> None:
    runs = [json.loads((Path(d) / "summary.json").read_text()) for d in dirs if (Path(d) / "summary.json").exists()]
    runs.sort(key=lambda r: (r["platform"], r["policy"]))
    print("| policy | platform | episodes | " + " | ".join(KEYS) + " |")
    print("|---|---|---|" + "---|" * len(KEYS))
    for r in runs:
        cells = [f"{r[k]:.3g}" for k in KEYS]
        print(f"| {r['policy']} | {r['platform']} | {r['episodes']} | " + " | ".join(cells) + " |")
    for platform in sorted({r["platform"] for r in runs}):
        curves = {}
        for r in runs:
            if r["platform"] == platform:
                bins = np.array([np.nan if b is None else b for b in r["p_telapsed"]], float)
                curves[r["policy"]] = bins
        out = Path("docs/images") / f"p_telapsed_{platform}.png"
        plot_p_telapsed(curves, out, title=f"P_telapsed, platform {platform}, {runs[0]['episodes']} evaluation scenes")
        print(f"\nwrote {out}")


if __name__ == "__main__":
    main(sys.argv[1:])
