"""``curiosity log summary``: a mission's figures from its ``/policy/step`` records.

| figure        | from the steps (sorted by index)                                       |
|---------------|------------------------------------------------------------------------|
| duration_s    | last step's ``t_elapsed_s`` (mission time)                              |
| steps         | number of steps                                                        |
| actions       | steps per action name (all six names)                                  |
| clicks        | last step's ``clicks`` (cumulative)                                    |
| ap_start      | first step's ``p0`` (AP before the first step)                         |
| ap_end        | last step's ``ap``                                                     |
| itb_t         | (ap_end − ap_start) / duration_s (paper eq. 3); null if duration is 0  |
| itb_u         | (ap_end − ap_start) / clicks (paper eq. 2); null with no click         |
| time_ratio    | per action name, median of t_i_s / t_model_s (null if none was taken)  |
| t_parts       | per action name, the medians of ``t_parts_s``' frame_wait, decide, act  |
|               | (null where no step of that name has them: a log from before them)      |
| channels      | messages per topic, every channel of the file                          |

``summarize_steps`` is pure; ``summarize_file`` reads a log (``logs.reader``) first, and says
whether it was complete; ``plot_ap`` draws AP against mission time (matplotlib, Agg).
"""
from __future__ import annotations

import math
import statistics
from dataclasses import dataclass, field
from pathlib import Path

from logs.files import atomic_write
from logs.reader import LogError, read_log
from logs.records import STEP_PARTS
from logs.schemas import ACTION_NAMES

JSON_KEYS = ("duration_s", "steps", "actions", "clicks", "ap_start", "ap_end", "itb_t", "itb_u",
             "time_ratio", "t_parts", "channels")
_STEP_FIELDS = ("index", "action_name", "t_i_s", "t_model_s", "t_elapsed_s", "ap", "p0", "clicks")


@dataclass
class MissionSummary:
    duration_s: float
    steps: int
    actions: dict[str, int]
    clicks: int
    ap_start: float | None
    ap_end: float | None
    itb_t: float | None
    itb_u: float | None
    time_ratio: dict[str, float | None]
    channels: dict[str, int]
    t_measured_median_s: dict[str, float | None] = field(default_factory=dict)
    t_model_median_s: dict[str, float | None] = field(default_factory=dict)
    t_parts: dict[str, dict[str, float] | None] = field(default_factory=dict)
    """Action name -> the medians of its steps' ``t_parts_s`` (frame_wait, decide, act), or None."""
    ap_trace: list[tuple[float, float]] = field(default_factory=list)
    """(t_elapsed_s, ap), starting with (0, ap_start)."""
    complete: bool = True
    note: str | None = None
    """Why the log was read only in part (None when it was complete)."""

    def as_json(self) -> dict:
        return {k: getattr(self, k) for k in JSON_KEYS}


def _median(values: list[float]) -> float | None:
    return statistics.median(values) if values else None


def _check_step(n: int, step) -> dict:
    if not isinstance(step, dict) or any(k not in step for k in _STEP_FIELDS):
        missing = [k for k in _STEP_FIELDS if not isinstance(step, dict) or k not in step]
        raise LogError(f"/policy/step message {n} lacks {missing}")
    bad = [k for k in _STEP_FIELDS[2:] if isinstance(step[k], bool)
           or not isinstance(step[k], (int, float)) or not math.isfinite(step[k])]
    if bad:
        raise LogError(f"/policy/step message {n} has fields that are not finite numbers: {bad}")
    if step["action_name"] not in ACTION_NAMES:
        raise LogError(f"/policy/step message {n} has an unknown action_name {step['action_name']!r}")
    return step


def summarize_steps(steps: list[dict], channels: dict[str, int]) -> MissionSummary:
    """The summary of ``steps`` (decoded ``/policy/step`` messages, any order)."""
    steps = sorted((_check_step(n, s) for n, s in enumerate(steps)), key=lambda s: s["index"])
    actions = {name: 0 for name in ACTION_NAMES}
    measured = {name: [] for name in ACTION_NAMES}
    model = {name: [] for name in ACTION_NAMES}
    ratio = {name: [] for name in ACTION_NAMES}
    parts = {name: [] for name in ACTION_NAMES}
    for s in steps:
        name = s["action_name"]
        actions[name] += 1
        measured[name].append(s["t_i_s"])
        model[name].append(s["t_model_s"])
        if s["t_model_s"] > 0:
            ratio[name].append(s["t_i_s"] / s["t_model_s"])
        if isinstance(s.get("t_parts_s"), dict):
            parts[name].append(s["t_parts_s"])
    if steps:
        duration_s, clicks = float(steps[-1]["t_elapsed_s"]), int(steps[-1]["clicks"])
        ap_start, ap_end = float(steps[0]["p0"]), float(steps[-1]["ap"])
        gain = ap_end - ap_start
        itb_t = gain / duration_s if duration_s > 0 else None
        itb_u = gain / clicks if clicks > 0 else None
        trace = [(0.0, ap_start)] + [(float(s["t_elapsed_s"]), float(s["ap"])) for s in steps]
    else:
        duration_s, clicks, ap_start, ap_end, itb_t, itb_u, trace = 0.0, 0, None, None, None, None, []
    return MissionSummary(
        duration_s=duration_s, steps=len(steps), actions=actions, clicks=clicks,
        ap_start=ap_start, ap_end=ap_end, itb_t=itb_t, itb_u=itb_u,
        time_ratio={n: _median(r) for n, r in ratio.items()}, channels=dict(channels),
        t_parts={n: {k: statistics.median(float(p[k]) for p in ps) for k in STEP_PARTS} if ps else None
                 for n, ps in parts.items()},
        t_measured_median_s={n: _median(v) for n, v in measured.items()},
        t_model_median_s={n: _median(v) for n, v in model.items()}, ap_trace=trace)


def summarize_file(path: str | Path) -> MissionSummary:
    """Read ``path`` and summarise it; a log cut short is summarised as far as it can be read."""
    contents = read_log(path, topics=("/policy/step",))
    summary = summarize_steps([m for _, m in contents.messages["/policy/step"]], contents.counts)
    summary.complete = contents.complete
    summary.note = contents.error
    return summary


def _fmt(value, spec: str = ".3f") -> str:
    return "-" if value is None else format(value, spec)


def format_text(summary: MissionSummary, path: str | Path) -> str:
    """The human summary, one figure per line, then a table of step times per action."""
    s = summary
    state = "complete" if s.complete else f"TRUNCATED, summary of what is readable ({s.note})"
    lines = [f"mission log   {path}  [{state}]",
             f"duration      {s.duration_s:.1f} s    steps {s.steps}    clicks {s.clicks}",
             f"AP            {_fmt(s.ap_start)} at start -> {_fmt(s.ap_end)} at end",
             f"ITB_t         {_fmt(s.itb_t, '.3e')} AP per second",
             f"ITB_u         {_fmt(s.itb_u, '.3e')} AP per click",
             "actions       " + "  ".join(f"{n} {c}" for n, c in s.actions.items()),
             "",
             f"{'action':<10}{'steps':>6}{'measured s':>12}{'model s':>10}{'measured/model':>16}"
             f"{'frame wait':>12}{'decide':>8}{'act':>8}  (medians; the last three: where t_i went)"]
    for name in ACTION_NAMES:
        p = s.t_parts.get(name) or {}
        lines.append(f"{name:<10}{s.actions[name]:>6}{_fmt(s.t_measured_median_s.get(name)):>12}"
                     f"{_fmt(s.t_model_median_s.get(name)):>10}{_fmt(s.time_ratio.get(name), '.2f'):>16}"
                     f"{_fmt(p.get('frame_wait')):>12}{_fmt(p.get('decide')):>8}{_fmt(p.get('act')):>8}")
    lines += ["", "channels      " + "  ".join(f"{t} {c}" for t, c in sorted(s.channels.items()))]
    return "\n".join(lines)


def plot_ap(summary: MissionSummary, png_path: str | Path, title: str = "") -> Path:
    """AP against mission time (a step line through every step), written atomically as PNG."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 3.6), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    if summary.ap_trace:
        t, ap = zip(*summary.ap_trace)
        ax.step(t, ap, where="post", color="tab:blue", label="AP")
    ax.set_xlabel("mission time (s)")
    ax.set_ylabel("trainee AP")
    ax.set_ylim(0.0, 1.0)
    ax.set_xlim(left=0.0, right=max(summary.duration_s, 1.0))
    extra = "" if summary.itb_t is None else f", ITB_t {summary.itb_t:.2e}/s"
    ax.set_title(f"{title}  {summary.steps} steps, {summary.clicks} clicks{extra}".strip(), fontsize=9)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return atomic_write(png_path, lambda f: fig.savefig(f, format="png"))
