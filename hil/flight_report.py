"""What the flight check writes from its comparisons (:mod:`hil.flight_compare`): ``flight.md``,
``flight.json`` and ``flight_p_telapsed.png``.

``flight.md`` holds two tables: per platform and row, the missions flown and failed, ITB_t over
the whole mission and the first minute (flight, environment, flight / environment), the
P_telapsed gap and the steps per mission; then per row and action kind the mean step time in
flight, in the environment, their ratio, and the time model on the flight's own steps. The figure
draws, per platform, each row's P_telapsed in flight (solid) and in the environment (dashed).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from hil.flight_compare import KINDS
from logs.files import atomic_write
from policy.evaluate_report import fmt


def _num(v: float | None, spec: str) -> str:
    return "n/a" if v is None or not math.isfinite(v) else format(v, spec)


def _minus(a: float | None, b: float | None) -> float | None:
    """``a − b``; None where either is missing (a kind with no step: null in flight.json)."""
    return None if a is None or b is None else a - b


def _triple(d: dict, spec: str | None = None) -> list[str]:
    show = fmt if spec is None else (lambda v: _num(v, spec))
    return [show(d["flight"]), show(d["env"]), _num(d["ratio"], ".2f")]


def flight_markdown(summary: dict) -> str:
    """The two tables of the module docstring, from :func:`hil.flight_check.run_flight_check`'s summary."""
    s = summary
    whole = "5 min" if s["seconds"] == 300 else f"{s['seconds']:g} s"
    minute = "1 min" if s["seconds"] >= 60 else f"{s['seconds']:g} s"
    lines = [f"### The flight check: SITL missions against the environment, {s['scenes']} evaluation scenes", "",
             f"Each row's policy flies EVAL_SEEDS[:{s['scenes']}] as SITL missions of {s['seconds']:g} vehicle "
             f"seconds (the whole time flown, no end on the win), at speed ×{s['speed']:g} (`curiosity sitl`, "
             "`curiosity operator --auto`, `curiosity fly`), and plays the same scenes in the environment's "
             "evaluation mode. Means over the scenes flown (a failed mission's scene is left out of both "
             "sides); ratio = flight / environment; P_telapsed gap = mean over the 1-s bins both sides have "
             "steps in of flight − environment (negative: flight's AP is lower at the same elapsed time).", "",
             f"| platform | strategy | missions flown | failures | ITB_t {whole} flight | ITB_t {whole} env | ratio "
             f"| ITB_t first {minute} flight | ITB_t first {minute} env | ratio | P_telapsed gap "
             "| final AP flight | final AP env | steps per mission flight | steps env |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for key, row in s["rows"].items():
        head = [row["platform"], row["label"]]
        if row["status"] != "ran":
            lines.append("| " + " | ".join(head + [row["status"]] + ["—"] * 12) + " |")
            continue
        c = row["comparison"]
        cells = [str(row["missions_flown"]), str(row["failures"])]
        if c is None:
            cells += ["n/a"] * 11
        else:
            cells += (_triple(c["itb_t_all"]) + _triple(c["itb_t_1min"]) + [_num(c["p_telapsed"]["gap"], "+.3f")]
                      + _triple(c["p_final"], ".3f")[:2] + _triple(c["steps_per_mission"], ".1f")[:2])
        lines.append("| " + " | ".join(head + cells) + " |")
    lines += ["", "### Step times per action kind (vehicle seconds per action-step)", "",
              "Mean over every step of the kind (by the policy's choice: Motion = left/right/forward/backward, "
              "Don't Move = stay, Request); the environment's are its time model's; the last two columns put "
              "the flight's steps against the time model for what those same steps did.", "",
              "| platform | strategy | kind | flight steps | flight s | env steps | env s | flight/env "
              "| model s (flight's steps) | flight/model |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    for key, row in s["rows"].items():
        c = row.get("comparison")
        if row["status"] != "ran" or c is None:
            continue
        for kind in KINDS:
            t = c["step_time_s"][kind]
            lines.append(f"| {row['platform']} | {row['label']} | {kind} | {t['flight_steps']} | "
                         f"{_num(t['flight_mean_s'], '.3f')} | {t['env_steps']} | {_num(t['env_mean_s'], '.3f')} | "
                         f"{_num(t['ratio'], '.2f')} | {_num(t['flight_model_mean_s'], '.3f')} | "
                         f"{_num(t['flight_over_model'], '.2f')} |")
    parted = [(row, row["comparison"]) for row in s["rows"].values()
              if row["status"] == "ran" and row.get("comparison") is not None
              and all(c.get("parts_mean_s") for c in row["comparison"]["step_time_s"].values())]
    if parted:
        lines += ["", "### Where the flight's step time went (vehicle seconds per action-step)", "",
                  "Means over the flight's steps of each kind, from each step's `t_parts_s`: the wait for a frame "
                  "to decide on (after a move: one taken at the new grid point), the decision, and the command "
                  "less the time model's t_i for it; the three add up to flight s − model s above.", "",
                  "| platform | strategy | kind | frame wait s | decision s | command − model s |",
                  "|---|---|---|---|---|---|"]
        for row, c in parted:
            for kind in KINDS:
                t = c["step_time_s"][kind]
                p = t["parts_mean_s"]
                lines.append(f"| {row['platform']} | {row['label']} | {kind} | {_num(p['frame_wait'], '.3f')} | "
                             f"{_num(p['decide'], '.3f')} | {_num(_minus(p['act'], t['flight_model_mean_s']), '+.3f')} |")
    failed = [m for m in s["missions"] if m["status"] != "flown"]
    if failed:
        lines += ["", "Failed missions:", ""]
        lines += [f"- {m['row']}, scene {m['scene_seed']}: {m['error']}" for m in failed]
    if s["missing_agents"]:
        lines += ["", f"Not shipped in the agents folder: {', '.join(s['missing_agents'])}."]
    return "\n".join(lines) + "\n"


def _jsonable(obj):
    """NaN as null, arrays and tuples as lists, recursively (JSON has no NaN)."""
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    return obj


def plot_flight(summary: dict, path: Path) -> Path:
    """Per platform, each row's P_telapsed in flight (solid) and in the environment (dashed)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    platforms = ("A", "B")
    fig = Figure(figsize=(10.4, 4.0), dpi=100)
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(platforms))
    seconds = summary["seconds"]
    for ax, platform in zip(axes, platforms):
        rows = [r for r in summary["rows"].values() if r["platform"] == platform]
        for i, row in enumerate(rows):
            c = row.get("comparison")
            if row["status"] != "ran" or c is None:
                continue
            gap = c["p_telapsed"]["gap"]
            for side, ls, name in (("flight", "-", "flight"), ("env", "--", "environment")):
                bins = np.asarray(c["p_telapsed"][side], float)          # null (no step in the bin) -> NaN
                t = np.arange(len(bins)) + 0.5
                ok = np.isfinite(bins)
                extra = f" (gap {gap:+.3f})" if side == "flight" and gap is not None else ""
                ax.plot(t[ok], bins[ok], ls=ls, color=f"C{i}", lw=1.3, label=f"{row['label']}, {name}{extra}")
        absent = [f"{r['label']} ({r['policy']} not shipped)" for r in rows if r["status"] != "ran"]
        absent += [f"{r['label']}: every mission failed" for r in rows if r["status"] == "ran" and r["comparison"] is None]
        if absent or not rows:
            ax.text(0.01, 0.99, "\n".join(absent) or "no row on this platform", transform=ax.transAxes, va="top",
                    fontsize=7, color="0.35")
        ax.set_xlim(0, seconds)
        ax.set_ylim(0, 1)
        ax.set_xlabel("elapsed (mission) time, s")
        ax.set_title(f"platform {platform}", fontsize=9)
        ax.grid(alpha=0.3)
        if ax.lines:
            ax.legend(loc="best", fontsize=6)
    axes[0].set_ylabel("P_telapsed (AP, 180 views)")
    fig.suptitle(f"P_telapsed in SITL flight (solid) and in the environment (dashed): {summary['scenes']} "
                 f"evaluation scenes, {summary['seconds']:g}-s missions at speed ×{summary['speed']:g}", fontsize=9)
    fig.tight_layout()
    return atomic_write(path, lambda f: fig.savefig(f, format="png"))


def write_flight_report(out: Path, summary: dict) -> dict:
    """``flight.md``, ``flight.json`` and ``flight_p_telapsed.png`` under ``out``; the summary as written."""
    out = Path(out)
    summary = _jsonable(summary)
    atomic_write(out / "flight.md", flight_markdown(summary).encode())
    atomic_write(out / "flight.json", (json.dumps(summary, indent=1) + "\n").encode())
    plot_flight(summary, out / "flight_p_telapsed.png")
    return summary
