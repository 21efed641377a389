"""The flight daemon during a whole SITL mission: decision latency, annotation overhead, log cost.

Flies one mission as ``curiosity demo`` does (SITL vehicle + camera, automatic operator, daemon,
three processes on loopback) and reads the daemon's own figures (``curiosity fly --stats``):

====================================  ===============================================================
figure                                meaning
====================================  ===============================================================
decision_ms_p50, decision_ms_p99      wall ms from a frame being there for the daemon (its arrival,
                                      or the previous step's end if it came during that step) to the
                                      command it decided on (JPEG decode, view, detections, policy)
loop_wait/view/decide_compute/         the decision's parts, p50 and p99: the event loop reaching the
decide_await_ms_p50, _p99             frame, JPEG decode + view, the decision's compute in its thread,
                                      and its await in all (compute + handing work to the thread)
frame_age_ms_p50                      how long the step's frame had already waited when the daemon
                                      became free (the camera's rate, not the daemon, sets it)
annotation_overhead_ms_p50            a request's round trip over Zenoh less the operator's click
                                      (click_s / speed): publishing, the operator's matching, reply
mcap_bytes_per_step, mcap_ms_per_step the log's size and the daemon's time in the writer, per step
cpu_share                             the daemon's CPU seconds (all its threads) / its wall seconds
peak_rss_mb                           the daemon's peak resident memory
frames_dropped_share                  frames replaced by a newer one before any use / frames received
====================================  ===============================================================

Cold path: a fresh set of processes (imports, the scene's render, the trainee's base model) each
run. One mission per run; quote medians over runs in docs/BENCHMARKS.md.
"""
from __future__ import annotations

import argparse
import json
import statistics
import tempfile
from pathlib import Path

import numpy as np


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seconds", type=float, default=60.0, help="mission time, vehicle seconds (default 60)")
    p.add_argument("--speed", type=float, default=3.0, help="SITL speed factor (default 3, the demo's)")
    p.add_argument("--platform", default="A", choices=("A", "B", "native"), help="platform profile (default A)")
    p.add_argument("--out", type=Path, default=None, help="keep the logs here (default: a temporary folder)")


def _parts(parts: list) -> dict:
    """p50/p99 of each part of the decision latency (the step with the slowest decision, too)."""
    if not parts:
        return {}
    a = np.asarray(parts, float)
    names = ("loop_wait", "view", "decide_compute", "decide_await")
    out = {}
    for i, name in enumerate(names):
        out[f"{name}_ms_p50"] = float(np.percentile(a[:, i], 50))
        out[f"{name}_ms_p99"] = float(np.percentile(a[:, i], 99))
    return out


def figures_from(stats: dict, speed: float, click_s: float) -> dict:
    decision = np.asarray(stats["decision_ms"], float)
    overhead = [(t - click_s / speed) * 1e3 for t in stats["annotation_round_trip_s"]]
    steps = max(stats["steps"], 1)
    size = Path(stats["log_path"]).stat().st_size
    return {
        "steps": stats["steps"], "requests": stats["requests_sent"], "ap_start": stats["p0"], "ap_end": stats["ap"],
        "decision_ms_p50": float(np.percentile(decision, 50)) if decision.size else None,
        "decision_ms_p99": float(np.percentile(decision, 99)) if decision.size else None,
        **_parts(stats.get("decision_parts_ms", [])),
        "frame_age_ms_p50": float(np.percentile(stats["frame_age_ms"], 50)) if stats["frame_age_ms"] else None,
        "annotation_overhead_ms_p50": statistics.median(overhead) if overhead else None,
        "mcap_bytes_per_step": size / steps,
        "mcap_ms_per_step": stats["log_write_s"] / steps * 1e3,
        "cpu_share": stats["cpu_s"] / stats["wall_s"] if stats["wall_s"] > 0 else None,
        "peak_rss_mb": stats["peak_rss_mb"],
        "frames_dropped_share": stats["frames_dropped"] / stats["frames_received"] if stats["frames_received"] else None,
        "mission_wall_s": stats["wall_s"], "log_errors": stats["log_errors"],
    }


def run(args: argparse.Namespace) -> dict:
    from hil.demo import DemoConfig, run_demo

    with tempfile.TemporaryDirectory(prefix="curiosity-bench-daemon-") as tmp:
        out = Path(args.out) if args.out else Path(tmp)
        cfg = DemoConfig(seconds=args.seconds, speed=args.speed, platform=args.platform, out_dir=out)
        stats_path = out / "daemon-stats.json"
        result = run_demo(cfg, echo=False, stats_path=stats_path)
        if result.returncode != 0 or not stats_path.exists():
            raise RuntimeError(f"the mission failed (daemon exit {result.returncode}); see {out}/daemon.log")
        figures = figures_from(json.loads(stats_path.read_text()), cfg.speed, cfg.click_s)
    figures["speed"] = args.speed
    figures["platform"] = args.platform
    return figures
