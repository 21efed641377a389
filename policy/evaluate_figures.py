"""The figures of ``curiosity evaluate`` (matplotlib, PNG), after the paper's §Results figures.

Each takes what :mod:`policy.evaluate_report` computed; a figure whose strategies were not
shipped says so on the figure instead of drawing nothing silently.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _note(ax, not_shipped: list[str]) -> None:
    if not_shipped:
        ax.text(0.01, 0.99, "not shipped: " + ", ".join(not_shipped), transform=ax.transAxes, va="top",
                fontsize=6, color="0.35", wrap=True)


def _style(label: str) -> dict:
    """The paper's look: a crossed agent dotted, Random grey, the heuristic dashed."""
    if "w/" in label and label.startswith("Agent"):
        return {"ls": ":", "lw": 1.6}
    if label.startswith("Random"):
        return {"color": "0.45", "lw": 1.0}
    if label.startswith("Heuristic"):
        return {"ls": "--", "lw": 1.0}
    if label.startswith("Conditioned"):
        return {"ls": "-.", "lw": 1.2}
    return {"lw": 1.4}


def plot_p_telapsed_bands(curves: dict[str, tuple], path: Path, seconds: float, title: str,
                          not_shipped: list[str]) -> None:
    """``P_telapsed`` against elapsed time, whole episode (left) and the first 60 s (right); each
    curve ``(mean, lo, hi)`` per 1-s bin, drawn through the bins that hold steps, with its band."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), dpi=100)
    for ax, limit in zip(axes, (seconds, min(60.0, seconds))):
        for label, (mean, lo, hi) in curves.items():
            t = np.arange(len(mean)) + 0.5                  # a bin's centre
            ok = np.isfinite(mean) & (t < limit)
            line, = ax.plot(t[ok], mean[ok], label=label, **_style(label))
            band = ok & np.isfinite(lo) & np.isfinite(hi)
            ax.fill_between(t[band], lo[band], hi[band], color=line.get_color(), alpha=0.15, lw=0)
        ax.set_xlim(0, limit)
        ax.set_ylim(0, 1)
        ax.set_xlabel("elapsed time (s)")
        ax.grid(alpha=0.3)
        _note(ax, not_shipped)
    axes[0].set_ylabel("P_telapsed (AP, 180 views)")
    axes[1].set_title("first minute", fontsize=9)
    if curves:
        axes[0].legend(loc="lower right", fontsize=7)
    fig.suptitle(title + " (bands: 95 % bootstrap over scenes)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def plot_actions(shares: dict[str, dict[str, float]], path: Path, not_shipped: list[str]) -> None:
    """Stacked bars per strategy: the share of Motion, Don't Move and Request steps."""
    plt = _plt()
    names = list(shares)
    fig, ax = plt.subplots(figsize=(7, 0.4 * len(names) + 1.4), dpi=100)
    left = np.zeros(len(names))
    for kind, color in (("Motion", "tab:blue"), ("Don't Move", "tab:orange"), ("Request", "tab:red")):
        v = np.array([shares[n][kind] for n in names])
        ax.barh(names, v, left=left, color=color, label=kind)
        left += v
    ax.set_xlim(0, 1)
    ax.set_xlabel("share of action-steps")
    ax.invert_yaxis()
    ax.legend(loc="lower right", fontsize=7, ncols=3, bbox_to_anchor=(1, 1.0))
    _note(ax, not_shipped)
    ax.tick_params(axis="y", labelsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def plot_tradeoff(sweeps: dict[str, list[tuple[float, dict]]], paper: list[tuple[float, tuple]], path: Path,
                  seconds: float, not_shipped: list[str]) -> None:
    """ITB_u against ITB_t for the w_n sweep (whole episode, first minute), ours with 95 % intervals
    and the paper's Table 2 points."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), dpi=100)
    for ax, (kt, ku, pi, window) in zip(axes, (("itb_t_5min", "itb_u_5min", 0, f"{seconds:g} s"),
                                                ("itb_t_1min", "itb_u_1min", 2, "first minute"))):
        for name, points in sweeps.items():
            if not points:
                continue
            x = np.array([s[kt]["mean"] for _, s in points])
            y = np.array([s[ku]["mean"] for _, s in points])
            xerr = np.abs(np.array([[s[kt]["lo"], s[kt]["hi"]] for _, s in points]).T - x)
            yerr = np.abs(np.array([[s[ku]["lo"], s[ku]["hi"]] for _, s in points]).T - y)
            ax.errorbar(x, y, xerr=xerr, yerr=yerr, marker="o", capsize=2, label=f"ours, {name}")
            for (w, _), xi, yi in zip(points, x, y):
                ax.annotate(f"w_n={w:g}", (xi, yi), fontsize=7, xytext=(3, 3), textcoords="offset points")
        px = [p[pi] for _, p in paper]
        py = [p[pi + 1] for _, p in paper]
        ax.plot(px, py, "s--", color="0.5", label="paper (Table 2)")
        for (w, _), xi, yi in zip(paper, px, py):
            ax.annotate(f"{w:g}", (xi, yi), fontsize=7, color="0.4", xytext=(3, -9), textcoords="offset points")
        ax.set_xlabel(f"ITB_t, {window} (AP gain per s)")
        ax.set_ylabel(f"ITB_u, {window} (AP gain per click)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower left")
        _note(ax, not_shipped)
    fig.suptitle("The w_n trade-off, Agent A on platform A", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
