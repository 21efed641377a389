"""Training curves of a run (``curiosity train plot DIR``): ``DIR/training.png`` from ``metrics.jsonl``.

Four panels against env steps: the agent's episode return and win rate (demonstration episodes
apart, dashed), the learner's losses (TD and large-margin) and mean |δ|, the mean Q of the taken
actions with ε, and the validation figures (first-minute ITB_t of the agent at each w_n evaluated,
with Random and the heuristic as flat lines).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np


def read_metrics(run_dir: Path) -> list[dict]:
    path = Path(run_dir) / "metrics.jsonl"
    if not path.is_file():
        raise ValueError(f"{path}: no such file (a run directory of 'curiosity train' holds one)")
    records = []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        if line.strip():
            try:
                records.append(json.loads(line))
            except json.JSONDecodeError as exc:
                raise ValueError(f"{path}:{n}: not a JSON line ({exc})") from exc
    return records


def _series(records, key):
    x = [r["env_steps"] for r in records if isinstance(r.get(key), (int, float))]
    y = [r[key] for r in records if isinstance(r.get(key), (int, float))]
    return np.asarray(x), np.asarray(y, float)


def plot_run(run_dir: str | Path, path: str | Path | None = None) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run_dir = Path(run_dir)
    records = read_metrics(run_dir)
    train = [r for r in records if r.get("kind") == "train"]
    evals = [r for r in records if r.get("kind") == "eval"]
    if not train and not evals:
        raise ValueError(f"{run_dir / 'metrics.jsonl'}: no training or evaluation records yet")
    fig, axes = plt.subplots(2, 2, figsize=(10, 6.5), dpi=100, sharex=True)
    ax = axes[0, 0]
    for key, style, label in (("agent_return", "-", "return (agent)"), ("demo_return", "--", "return (demo)")):
        ax.plot(*_series(train, key), style, marker=".", lw=1.2, label=label)
    ax2 = ax.twinx()
    ax2.plot(*_series(train, "agent_win_rate"), color="tab:green", marker=".", lw=1, label="win rate (agent)")
    ax2.set_ylim(0, 1.05)
    ax2.set_ylabel("win rate")
    ax.set_ylabel("episode return")
    ax.legend(loc="upper left", fontsize=8)
    ax2.legend(loc="lower right", fontsize=8)
    ax = axes[0, 1]
    for key in ("td_loss", "margin_loss", "td_abs"):
        ax.plot(*_series(train, key), marker=".", lw=1.2, label=key)
    ax.set_yscale("log")
    ax.set_ylabel("learner")
    ax.legend(fontsize=8)
    ax = axes[1, 0]
    ax.plot(*_series(train, "q_mean"), marker=".", lw=1.2, label="mean Q (taken)")
    ax.set_ylabel("Q")
    ax2 = ax.twinx()
    x = [r["env_steps"] for r in train if r.get("eps")]
    ax2.plot(x, [r["eps"][0] for r in train if r.get("eps")], color="tab:gray", marker=".", lw=1, label="ε (actor 0)")
    ax2.set_ylim(0, 1.05)
    ax2.set_ylabel("ε")
    ax.legend(loc="upper left", fontsize=8)
    ax2.legend(loc="upper right", fontsize=8)
    ax = axes[1, 1]
    if evals:
        x = [r["env_steps"] for r in evals]
        for key in sorted(k for k in evals[-1] if k.startswith("w_n=") or k == "agent"):
            y = [r.get(key, {}).get("itb_t_1min", r.get(key, {}).get("return", math.nan)) for r in evals]
            ax.plot(x, y, "o-", lw=1.2, label=f"agent {key}")
        for name, style in (("random", ":"), ("heuristic", "--")):
            if name in evals[-1]:
                value = evals[-1][name].get("itb_t_1min", evals[-1][name].get("return"))
                ax.axhline(value, ls=style, color="k", lw=1, label=name)
        ax.legend(fontsize=8)
    ax.set_ylabel("validation: ITB_t first minute")
    for ax in axes[1]:
        ax.set_xlabel("env steps")
    fig.suptitle(f"training curves: {run_dir}", fontsize=10)
    fig.tight_layout()
    path = Path(path) if path is not None else run_dir / "training.png"
    fig.savefig(path)
    plt.close(fig)
    return path


def check_rows(records: list[dict]) -> list[dict]:
    """A run's validation checks (``"kind": "eval"`` records of its metrics), one row per check and
    w_n, each figure also as a multiple of the heuristic's and Random's on the same scenes
    (``curiosity train checks DIR``). ``objective`` is ``5·p_final − 0.5·w_n·clicks``: the reward's
    own trade-off over a fixed-length episode, less the scenes' P_0 (the same for every check)."""
    rows, base = [], {}
    for rec in records:
        if rec.get("kind") != "eval":
            continue
        for name in ("heuristic", "random"):
            if isinstance(rec.get(name), dict):
                base[name] = rec[name]
        for key, fig in rec.items():
            if not (key.startswith("w_n=") and isinstance(fig, dict) and "itb_t" in fig):   # (the debug env's: returns)
                continue
            w_n = float(key[4:])
            row = {"env_steps": rec["env_steps"], "updates": rec.get("updates"), "w_n": w_n, "best": bool(rec.get("best")),
                   **{k: fig.get(k) for k in ("itb_t", "itb_t_1min", "itb_u", "clicks", "p_final")},
                   "objective": 5 * fig["p_final"] - 0.5 * w_n * fig["clicks"]}
            for name, b in base.items():
                for k in ("itb_t", "itb_t_1min"):
                    row[f"{k}_vs_{name}"] = fig[k] / b[k] if b.get(k) else math.nan
            rows.append(row)
    return rows


def format_checks(rows: list[dict]) -> str:
    """``check_rows`` as a text table: 5-minute and first-minute ITB_t as multiples of the heuristic's."""
    head = f"{'env steps':>10} {'updates':>8} {'w_n':>4} {'5 min':>6} {'1st min':>7} {'ITB_u':>7} {'clicks':>6} " \
           f"{'P_final':>7} {'objective':>9}"
    lines = [head + "   (ITB_t as multiples of the heuristic's on the same scenes; * the run's best.pt)"]
    for r in rows:
        lines.append(f"{r['env_steps']:>10,} {r['updates'] or 0:>8,} {r['w_n']:>4g} "
                     f"{r.get('itb_t_vs_heuristic', math.nan):>5.2f}x {r.get('itb_t_1min_vs_heuristic', math.nan):>6.2f}x "
                     f"{r['itb_u']:>7.4f} {r['clicks']:>6.1f} {r['p_final']:>7.3f} {r['objective']:>9.2f}"
                     + (" *" if r["best"] else ""))
    return "\n".join(lines)
