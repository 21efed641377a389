"""Episode figures of merit (paper eqs. 2–3, §Results).

A *trace* is what one evaluation episode leaves: the AP before any step (``p0``) and, per
action-step, the elapsed time at its end, the AP after it and whether it was a request.

* ``P(t)``: the AP after the last step that ended at or before ``t`` (``p0`` before the first);
  summaries carry ``p_20s``, ``p_60s`` and ``p_final`` (``P`` at the episode's length).
* ITB_t over the first ``t`` seconds (eq. 3): ``(P(t) − P_0) / t``.
* ITB_u over the first ``t`` seconds (eq. 2 with i = 1, f = the clicks in the window):
  ``(P(t) − P_0) / Σu``; every request counts as a user interaction, also one answered "nothing
  to annotate" (the operator was asked all the same). NaN when there was no click.
* ``P_telapsed`` (§Results): every step is put in the 1-second bin of its elapsed time, and each
  bin holds the mean AP of the steps from all traces that fall in it (NaN for an empty bin).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass
class Trace:
    """One episode's record (what ``curiosity rollout`` writes per episode)."""

    scene_seed: int
    p0: float
    t_elapsed_s: list[float] = field(default_factory=list)
    ap: list[float] = field(default_factory=list)
    action: list[int] = field(default_factory=list)
    request: list[bool] = field(default_factory=list)

    def add(self, t_elapsed_s: float, ap: float, action: int, request: bool) -> None:
        self.t_elapsed_s.append(float(t_elapsed_s))
        self.ap.append(float(ap))
        self.action.append(int(action))
        self.request.append(bool(request))

    def ap_at(self, t_s: float) -> float:
        """``P(t)``: the AP after the last step that ended at or before ``t_s``."""
        i = int(np.searchsorted(np.asarray(self.t_elapsed_s), t_s, side="right"))
        return self.p0 if i == 0 else self.ap[i - 1]

    def clicks_until(self, t_s: float) -> int:
        i = int(np.searchsorted(np.asarray(self.t_elapsed_s), t_s, side="right"))
        return int(sum(self.request[:i]))

    def itb_t(self, t_s: float) -> float:
        """Eq. 3 over ``[0, t_s]``."""
        return (self.ap_at(t_s) - self.p0) / t_s

    def itb_u(self, t_s: float) -> float:
        """Eq. 2 over the clicks in ``[0, t_s]``; NaN without clicks."""
        clicks = self.clicks_until(t_s)
        return (self.ap_at(t_s) - self.p0) / clicks if clicks else math.nan

    def summary(self, seconds: float = 300.0) -> dict:
        return {
            "scene_seed": self.scene_seed,
            "itb_t_5min": self.itb_t(seconds),
            "itb_u_5min": self.itb_u(seconds),
            "itb_t_1min": self.itb_t(60.0),
            "itb_u_1min": self.itb_u(60.0),
            "clicks": self.clicks_until(seconds),
            "steps": len(self.ap),
            "p0": self.p0,
            "p_20s": self.ap_at(20.0),
            "p_60s": self.ap_at(60.0),
            "p_final": self.ap_at(seconds),
        }

    def to_json(self) -> dict:
        return {"scene_seed": self.scene_seed, "p0": self.p0, "t_elapsed_s": self.t_elapsed_s,
                "ap": self.ap, "action": self.action, "request": self.request}

    @staticmethod
    def from_json(d: dict) -> "Trace":
        """The trace :meth:`to_json` wrote."""
        return Trace(scene_seed=int(d["scene_seed"]), p0=float(d["p0"]), t_elapsed_s=[float(v) for v in d["t_elapsed_s"]],
                     ap=[float(v) for v in d["ap"]], action=[int(v) for v in d["action"]],
                     request=[bool(v) for v in d["request"]])


def p_telapsed_sums(traces: list[Trace], seconds: float = 300.0) -> tuple[np.ndarray, np.ndarray]:
    """Per trace and 1-second bin of elapsed time, the sum of the AP of its steps in the bin and
    their count (both ``[len(traces), ceil(seconds)]``): what :func:`p_telapsed` adds up, kept
    per trace so that resampling traces (a bootstrap band) needs no new binning."""
    n_bins = int(math.ceil(seconds))
    total = np.zeros((len(traces), n_bins))
    count = np.zeros((len(traces), n_bins))
    for i, tr in enumerate(traces):
        t = np.asarray(tr.t_elapsed_s)
        ap = np.asarray(tr.ap)
        b = np.floor(t).astype(int)
        keep = (b >= 0) & (b < n_bins)
        np.add.at(total[i], b[keep], ap[keep])
        np.add.at(count[i], b[keep], 1)
    return total, count


def p_telapsed(traces: list[Trace], seconds: float = 300.0) -> np.ndarray:
    """Mean AP per 1-second bin of elapsed time over all traces (paper §Results); NaN if empty."""
    total, count = (a.sum(0) for a in p_telapsed_sums(traces, seconds))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / np.maximum(count, 1), np.nan)


SUMMARY_KEYS = ("itb_t_5min", "itb_u_5min", "itb_t_1min", "itb_u_1min", "clicks", "p0", "p_20s", "p_60s", "p_final")


def aggregate(summaries: list[dict]) -> dict:
    """Mean (the paper's tables average over scenes) and median of each figure, NaN-aware."""
    out: dict = {"episodes": len(summaries)}
    for key in SUMMARY_KEYS:
        values = np.array([s[key] for s in summaries], float)
        finite = values[np.isfinite(values)]
        out[key] = float(finite.mean()) if finite.size else math.nan
        out[f"{key}_median"] = float(np.median(finite)) if finite.size else math.nan
    return out
