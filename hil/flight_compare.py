"""The flight check's comparison (pure): missions flown in SITL against the environment's episodes.

A flown mission leaves one ``/policy/step`` record per action-step in its MCAP log;
:func:`flight_trace` turns them into the environment's :class:`policy.metrics.Trace` (P_0, and per
step the mission time at its end, the AP over the scene's 180 views after it, the action, whether
it was a request) plus each step's measured time ``t_i_s`` (vehicle seconds) and the time model's
``t_model_s`` for what the step actually did. An environment episode's step times are the
differences of its elapsed times: by construction the time model's (:mod:`flight.timing`).

:func:`compare_row` compares, for one row (a policy on a platform), the missions flown with the
environment's episodes on the same scenes (only the scenes flown, so a failed mission takes its
scene out of both sides):

* ITB_t over the whole mission and over the first minute (eq. 3, means over scenes as the
  paper's tables), flight, environment and flight / environment;
* ``P_telapsed`` of each side exactly as :func:`policy.metrics.p_telapsed` bins it (every step in
  the 1-second bin of its elapsed time, the mean of all steps in a bin) and the gap: the mean over
  the bins both sides have steps in of flight − environment (negative: flight learns less by then);
* step times per action kind (Motion = left/right/forward/backward, Don't Move = stay, Request,
  by the policy's choice, as the environment's action shares count them): the mean over every step
  of that kind, flight against environment, and flight against the time model on the flight's own
  steps (the same steps, so only the timing differs); and, where the log says where each step's
  time went (``t_parts_s``, logs since 2026-12-25), the means of its parts per kind: the wait for a
  frame, the decision, and the command less the time model;
* the action shares and steps per mission of each side.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from flight.timing import REQUEST, STAY
from logs.records import STEP_PARTS
from policy.evaluate_report import action_shares
from policy.metrics import Trace, p_telapsed

KINDS = ("Motion", "Don't Move", "Request")
"""Action kinds, as the paper's action distributions (and :func:`action_shares`) group them."""


def action_kind(action: int) -> str:
    """``Motion`` (left, right, forward, backward), ``Don't Move`` (stay) or ``Request``."""
    return "Don't Move" if action == STAY else "Request" if action == REQUEST else "Motion"


@dataclass
class FlightTrace:
    """One flown mission: its trace as the environment's, and each step's measured and model time."""

    trace: Trace
    t_i_s: list[float] = field(default_factory=list)
    """Measured step time on the vehicle clock, s (the log's ``t_i_s``)."""
    t_model_s: list[float] = field(default_factory=list)
    """The time model's t_i for what the step did, s (the log's ``t_model_s``)."""
    t_parts_s: list[dict] | None = None
    """Each step's ``t_parts_s`` (frame_wait, decide, act), or None for a log without them."""

    def to_json(self) -> dict:
        return {**self.trace.to_json(), "t_i_s": self.t_i_s, "t_model_s": self.t_model_s,
                **({"t_parts_s": self.t_parts_s} if self.t_parts_s is not None else {})}

    @staticmethod
    def from_json(d: dict) -> "FlightTrace":
        return FlightTrace(Trace.from_json(d), [float(v) for v in d["t_i_s"]], [float(v) for v in d["t_model_s"]],
                           d.get("t_parts_s"))


def flight_trace(steps: list[dict], scene_seed: int) -> FlightTrace:
    """A mission's trace from its decoded ``/policy/step`` messages (any order; sorted by index)."""
    steps = sorted(steps, key=lambda s: s["index"])
    if not steps:
        raise ValueError("the mission log has no /policy/step record")
    out = FlightTrace(Trace(scene_seed=int(scene_seed), p0=float(steps[0]["p0"])))
    for s in steps:
        out.trace.add(s["t_elapsed_s"], s["ap"], s["action"], s["action"] == REQUEST)
        out.t_i_s.append(float(s["t_i_s"]))
        out.t_model_s.append(float(s["t_model_s"]))
    if all(isinstance(s.get("t_parts_s"), dict) for s in steps):
        out.t_parts_s = [{k: float(s["t_parts_s"][k]) for k in STEP_PARTS} for s in steps]
    return out


def env_step_times_s(trace: Trace) -> np.ndarray:
    """An environment episode's step times: the differences of its elapsed times (from 0)."""
    return np.diff(np.asarray(trace.t_elapsed_s, float), prepend=0.0)


def mean_by_kind(actions, times_s) -> dict[str, dict]:
    """Per kind of :data:`KINDS`: the steps and the mean of their times (NaN without steps)."""
    kinds = np.array([action_kind(int(a)) for a in actions], dtype=object)
    times_s = np.asarray(times_s, float)
    if kinds.shape != times_s.shape:
        raise ValueError(f"{kinds.size} actions but {times_s.size} step times")
    out = {}
    for kind in KINDS:
        sel = times_s[kinds == kind]
        out[kind] = {"steps": int(sel.size), "mean_s": float(sel.mean()) if sel.size else math.nan}
    return out


def ratio(a: float, b: float) -> float:
    """``a / b``; NaN when either is not finite or ``b`` is 0."""
    return a / b if math.isfinite(a) and math.isfinite(b) and b != 0 else math.nan


def p_telapsed_gap(flight_bins: np.ndarray, env_bins: np.ndarray) -> float:
    """Mean of flight − environment over the bins both have steps in; NaN if they share none."""
    both = np.isfinite(flight_bins) & np.isfinite(env_bins)
    return float(np.mean(flight_bins[both] - env_bins[both])) if both.any() else math.nan


def _mean(values) -> float:
    return float(np.mean(values)) if len(values) else math.nan


def _side_by_side(flight: float, env: float) -> dict:
    return {"flight": flight, "env": env, "ratio": ratio(flight, env)}


def compare_row(flights: list[FlightTrace], env: dict[int, Trace], seconds: float) -> dict:
    """The comparison of the module docstring; ``env`` by scene seed must hold every flown scene."""
    missing = [f.trace.scene_seed for f in flights if f.trace.scene_seed not in env]
    if missing:
        raise ValueError(f"no environment episode for the flown scenes {missing}")
    fl = [f.trace for f in flights]
    ev = [env[t.scene_seed] for t in fl]
    minute = min(60.0, seconds)
    bins_f, bins_e = p_telapsed(fl, seconds), p_telapsed(ev, seconds)
    actions_f = [a for t in fl for a in t.action]
    times_f = mean_by_kind(actions_f, [x for f in flights for x in f.t_i_s])
    model_f = mean_by_kind(actions_f, [x for f in flights for x in f.t_model_s])
    times_e = mean_by_kind([a for t in ev for a in t.action], np.concatenate([env_step_times_s(t) for t in ev])
                           if ev else [])
    parted = all(f.t_parts_s is not None for f in flights)
    parts_f = {p: mean_by_kind(actions_f, [x[p] for f in flights for x in f.t_parts_s]) if parted else None
               for p in STEP_PARTS}
    steps = {}
    for kind in KINDS:
        f, e, m = times_f[kind]["mean_s"], times_e[kind]["mean_s"], model_f[kind]["mean_s"]
        steps[kind] = {"flight_steps": times_f[kind]["steps"], "flight_mean_s": f, "env_steps": times_e[kind]["steps"],
                       "env_mean_s": e, "ratio": ratio(f, e), "flight_model_mean_s": m,
                       "flight_over_model": ratio(f, m),
                       "parts_mean_s": {p: parts_f[p][kind]["mean_s"] for p in STEP_PARTS} if parted else None}
    return {
        "missions": len(flights), "scenes": [t.scene_seed for t in fl],
        "itb_t_all": _side_by_side(_mean([t.itb_t(seconds) for t in fl]), _mean([t.itb_t(seconds) for t in ev])),
        "itb_t_1min": _side_by_side(_mean([t.itb_t(minute) for t in fl]), _mean([t.itb_t(minute) for t in ev])),
        "p_final": _side_by_side(_mean([t.ap_at(seconds) for t in fl]), _mean([t.ap_at(seconds) for t in ev])),
        "p_telapsed": {"flight": bins_f, "env": bins_e, "gap": p_telapsed_gap(bins_f, bins_e)},
        "step_time_s": steps,
        "actions": {"flight": action_shares(fl), "env": action_shares(ev)},
        "steps_per_mission": _side_by_side(_mean([len(t.ap) for t in fl]), _mean([len(t.ap) for t in ev])),
    }
