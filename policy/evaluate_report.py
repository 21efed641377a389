"""What ``curiosity evaluate`` writes from its traces: the paper's Tables 1–2 beside ours, the
figures, and the traces as CSV.

* Figures of merit per episode come from :meth:`policy.metrics.Trace.summary` (eqs. 2–3); a
  table's value is their mean over scenes (the paper's overlined ITB), with a 95 % bootstrap
  interval over scenes (percentile; ``n_boot`` resamples of the scenes with replacement, seeded,
  so that the same traces always give the same tables). ITB_u is NaN on an episode without a
  click and such episodes are left out of its mean, as :func:`policy.metrics.aggregate` does.
* ``P_telapsed`` is :func:`policy.metrics.p_telapsed` (§Results: every step in the 1-second bin of
  its elapsed time, the mean of all steps of all traces in a bin); its band is the same statistic
  over the bootstrap's resampled scenes. A bin no step fell in is NaN (with few scenes on platform
  B, whose steps take 2.5 s or more, many are); the curves join the bins that have steps.
* Action distribution: the share of all steps that were Motion (left, right, forward,
  backward), Don't Move (stay: a training round if tracking) or Request, as the paper's figures.
* ``claims.md``: each of the paper's three claims (and the issue's bars) as ratios of two rows'
  means, ours with a 95 % **paired** bootstrap interval (both rows resampled by the same scenes,
  since they played the same ones), beside the same ratio of the paper's table values.
"""
from __future__ import annotations

import csv
import math
import warnings
from pathlib import Path

import numpy as np

from flight.timing import REQUEST, STAY
from logs.files import atomic_write
from policy.metrics import Trace, aggregate, p_telapsed, p_telapsed_sums

METRICS = (("itb_t_5min", "ITB_t", "all"), ("itb_u_5min", "ITB_u", "all"),
           ("itb_t_1min", "ITB_t", "1min"), ("itb_u_1min", "ITB_u", "1min"))
"""Table columns: the summary key, the figure, the window (the whole episode or the first minute)."""

PAPER = {
    "agent_A_on_A": (2.23e-3, 8.59e-3, 8.52e-3, 3.73e-2),
    "agent_B_on_A": (2.11e-3, 2.29e-2, 7.51e-3, 3.31e-2),
    "random_A": (2.07e-3, 2.41e-2, 3.48e-3, 3.88e-2),
    "agent_B_on_B": (2.09e-3, 2.15e-2, 8.01e-3, 4.70e-2),
    "agent_A_on_B": (2.07e-3, 1.14e-2, 6.42e-3, 3.69e-2),
    "random_B": (2.02e-3, 1.68e-2, 5.16e-3, 4.14e-2),
    "agent_A_wn0.3_on_A": (2.11e-3, 2.18e-2, 8.76e-3, 6.57e-2),
    "agent_A_wn0.6_on_A": (2.04e-3, 6.89e-2, 7.96e-3, 0.119),
}
"""The paper's Tables 1 and 2 (DESIGN.md §3), in :data:`METRICS`' order, by row key."""

TABLES = {
    "table1": ("Table 1: agents A and B, matched and crossed, against Random (and the heuristic)",
               [("Agent A", "agent_A_on_A"), ("Agent B w/ A's params", "agent_B_on_A"),
                ("Random w/ A's params", "random_A"), ("Heuristic w/ A's params (ours)", "heuristic_A"),
                ("oracle (privileged, sim only) w/ A's params (ours)", "oracle_A"),
                ("Heuristic stepping inward sooner w/ A's params (ours)", "stepping_A"),
                ("Agent B", "agent_B_on_B"), ("Agent A w/ B's params", "agent_A_on_B"),
                ("Random w/ B's params", "random_B"), ("Heuristic w/ B's params (ours)", "heuristic_B"),
                ("oracle (privileged, sim only) w/ B's params (ours)", "oracle_B"),
                ("Heuristic stepping inward sooner w/ B's params (ours)", "stepping_B")]),
    "table2": ("Table 2: Agent A for w_n = 0, 0.3, 0.6 (and the w_n-conditioned agent, ours)",
               [("Agent A, w_n = 0", "agent_A_on_A"), ("Agent A, w_n = 0.3", "agent_A_wn0.3_on_A"),
                ("Agent A, w_n = 0.6", "agent_A_wn0.6_on_A"),
                ("Conditioned agent A, w_n = 0 (ours)", "agent_A_cond_wn0_on_A"),
                ("Conditioned agent A, w_n = 0.3 (ours)", "agent_A_cond_wn0.3_on_A"),
                ("Conditioned agent A, w_n = 0.6 (ours)", "agent_A_cond_wn0.6_on_A"),
                ("Heuristic priced at w_n = 0.3 (ours)", "priced_wn0.3_A"),
                ("Heuristic priced at w_n = 0.6 (ours)", "priced_wn0.6_A"),
                ("oracle (privileged, sim only), w_n = 0 (ours)", "oracle_A")]),
}
SWEEP = {"separately trained": ("agent_A_on_A", "agent_A_wn0.3_on_A", "agent_A_wn0.6_on_A"),
         "conditioned": ("agent_A_cond_wn0_on_A", "agent_A_cond_wn0.3_on_A", "agent_A_cond_wn0.6_on_A")}
SWEEP_WN = (0.0, 0.3, 0.6)

CLAIMS = (
    ("1. A trained agent raises P_telapsed faster than Random", (
        ("Agent A / Random, platform A", "agent_A_on_A", "random_A", ("itb_t_1min", "itb_t_5min")),
        ("Agent B / Random, platform B", "agent_B_on_B", "random_B", ("itb_t_1min", "itb_t_5min")),
        ("Agent A / heuristic, platform A (ours)", "agent_A_on_A", "heuristic_A", ("itb_t_1min", "itb_t_5min")),
        ("Agent B / heuristic, platform B (ours)", "agent_B_on_B", "heuristic_B", ("itb_t_1min", "itb_t_5min")))),
    ("The agents against the privileged teacher (ours; the bar: ≥ 0.8)", (
        ("Agent A / oracle, platform A", "agent_A_on_A", "oracle_A", ("itb_t_1min", "itb_t_5min")),
        ("Agent B / oracle, platform B", "agent_B_on_B", "oracle_B", ("itb_t_1min", "itb_t_5min")),
        ("oracle / heuristic, platform A", "oracle_A", "heuristic_A", ("itb_t_1min", "itb_t_5min")),
        ("oracle / heuristic, platform B", "oracle_B", "heuristic_B", ("itb_t_1min", "itb_t_5min")))),
    ("The agents against the stepping heuristic, the w_n 0 agents' demonstrator (ours)", (
        ("Agent A / stepping heuristic, platform A", "agent_A_on_A", "stepping_A", ("itb_t_1min", "itb_t_5min")),
        ("Agent B / stepping heuristic, platform B", "agent_B_on_B", "stepping_B", ("itb_t_1min", "itb_t_5min")),
        ("stepping heuristic / heuristic, platform A", "stepping_A", "heuristic_A", ("itb_t_1min", "itb_t_5min")),
        ("stepping heuristic / heuristic, platform B", "stepping_B", "heuristic_B", ("itb_t_1min", "itb_t_5min")))),
    ("2. An agent trained for its own platform beats one trained for the other", (
        ("Agent A / Agent B, platform A", "agent_A_on_A", "agent_B_on_A", ("itb_t_1min", "itb_t_5min")),
        ("Agent B / Agent A, platform B", "agent_B_on_B", "agent_A_on_B", ("itb_t_1min", "itb_t_5min")))),
    ("3. w_n trades benefit per second for benefit per click", (
        ("Agent A w_n 0.3 / w_n 0", "agent_A_wn0.3_on_A", "agent_A_on_A", ("itb_u_5min", "itb_t_5min")),
        ("Agent A w_n 0.6 / w_n 0", "agent_A_wn0.6_on_A", "agent_A_on_A", ("itb_u_5min", "itb_t_5min")),
        ("Agent A w_n 0.6 / w_n 0.3", "agent_A_wn0.6_on_A", "agent_A_wn0.3_on_A", ("itb_u_5min", "itb_t_5min")))),
    ("The conditioned agent against the separately trained ones (ours; the bar: within 10 %)", (
        ("conditioned / Agent A, w_n 0", "agent_A_cond_wn0_on_A", "agent_A_on_A", ("itb_t_5min", "itb_u_5min")),
        ("conditioned / Agent A w_n 0.3, at 0.3", "agent_A_cond_wn0.3_on_A", "agent_A_wn0.3_on_A",
         ("itb_t_5min", "itb_u_5min")),
        ("conditioned / Agent A w_n 0.6, at 0.6", "agent_A_cond_wn0.6_on_A", "agent_A_wn0.6_on_A",
         ("itb_t_5min", "itb_u_5min")))),
)
"""The comparisons of ``claims.md``: (title, [(label, numerator row, denominator row, metrics)])."""
CLAIM_METRICS = {"itb_t_1min": "ITB_t first min", "itb_t_5min": "ITB_t 5 min", "itb_u_5min": "ITB_u 5 min"}


# ----------------------------------------------------------------------------- statistics (pure)

def resample_weights(n: int, n_boot: int, seed: int = 0) -> np.ndarray:
    """``[n_boot, n]``: how often each of ``n`` scenes is drawn in each bootstrap resample."""
    rng = np.random.default_rng(seed)
    return rng.multinomial(n, np.full(n, 1.0 / n), size=n_boot).astype(float)


def bootstrap_mean(values, n_boot: int, seed: int = 0) -> tuple[float, float, float]:
    """The mean of the finite values and its 95 % percentile interval over resampled scenes
    (a NaN scene, such as ITB_u without a click, is left out of each resample's mean)."""
    x = np.asarray(values, float)
    finite = np.isfinite(x)
    if not finite.any():
        return math.nan, math.nan, math.nan
    w = resample_weights(len(x), n_boot, seed)
    with np.errstate(invalid="ignore", divide="ignore"):
        means = (w @ np.where(finite, x, 0.0)) / (w @ finite)
    lo, hi = np.nanpercentile(means, [2.5, 97.5])
    return float(x[finite].mean()), float(lo), float(hi)


def paired_ratio(num, den, n_boot: int, seed: int = 0) -> tuple[float, float, float]:
    """``mean(num) / mean(den)`` over scenes, and its 95 % percentile interval when the *same*
    resampled scenes go into both means (``num[i]`` and ``den[i]`` are one scene's values; a NaN
    scene is left out of that row's means, as in :func:`bootstrap_mean`). A resample whose
    denominator mean is 0 or NaN gives no ratio and is dropped."""
    a, b = np.asarray(num, float), np.asarray(den, float)
    if a.shape != b.shape:
        raise ValueError(f"paired_ratio: {a.shape} against {b.shape}: the rows must hold the same scenes")
    fa, fb = np.isfinite(a), np.isfinite(b)
    if not fa.any() or not fb.any() or b[fb].mean() == 0:
        return math.nan, math.nan, math.nan
    w = resample_weights(len(a), n_boot, seed)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratios = ((w @ np.where(fa, a, 0.0)) / (w @ fa)) / ((w @ np.where(fb, b, 0.0)) / (w @ fb))
    ratios = ratios[np.isfinite(ratios)]
    lo, hi = np.percentile(ratios, [2.5, 97.5]) if len(ratios) else (math.nan, math.nan)
    return float(a[fa].mean() / b[fb].mean()), float(lo), float(hi)


def p_telapsed_band(traces: list[Trace], seconds: float, n_boot: int, seed: int = 0):
    """``P_telapsed`` (:func:`policy.metrics.p_telapsed`) and its 95 % band over resampled scenes."""
    total, count = p_telapsed_sums(traces, seconds)
    w = resample_weights(len(traces), n_boot, seed)
    with np.errstate(invalid="ignore", divide="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)          # all-NaN bins
        boot = (w @ total) / (w @ count)
        lo, hi = np.nanpercentile(boot, [2.5, 97.5], axis=0)
    return p_telapsed(traces, seconds), lo, hi


def action_shares(traces: list[Trace]) -> dict[str, float]:
    """Shares of all steps: Motion (the four moves), Don't Move (stay), Request."""
    actions = np.concatenate([np.asarray(t.action, int) for t in traces]) if traces else np.zeros(0, int)
    n = max(len(actions), 1)
    return {"Motion": float(np.sum(actions > REQUEST) / n), "Don't Move": float(np.sum(actions == STAY) / n),
            "Request": float(np.sum(actions == REQUEST) / n)}


def row_stats(traces: list[Trace], seconds: float, n_boot: int) -> dict:
    summaries = [t.summary(seconds) for t in traces]
    agg = aggregate(summaries)
    out = {"episodes": len(traces), "clicks": agg["clicks"], "p0": agg["p0"], "p_60s": agg["p_60s"],
           "p_final": agg["p_final"], "actions": action_shares(traces)}
    for key, _, _ in METRICS:
        mean, lo, hi = bootstrap_mean([s[key] for s in summaries], n_boot)
        out[key] = {"mean": mean, "lo": lo, "hi": hi}
    return out


# ----------------------------------------------------------------------------- tables

def fmt(v: float) -> str:
    """The paper's style: ``2.23e-3``; NaN as "n/a", zero as "0"."""
    if v is None or not math.isfinite(v):
        return "n/a"
    if v == 0:
        return "0"
    mantissa, exp = f"{v:.2e}".split("e")
    return f"{mantissa}e{int(exp)}"


def table_markdown(name: str, stats: dict, seconds: float, n_scenes: int) -> str:
    title, rows = TABLES[name]
    whole = "5 min" if seconds == 300 else f"all {seconds:g} s"
    head = []
    for _, figure, window in METRICS:
        w = whole if window == "all" else "first 1 min"
        head += [f"{figure} {w} (ours, 95 % CI)", f"{figure} {w} (paper)"]
    lines = [f"### {title}", "",
             f"Means over {n_scenes} evaluation scenes (EVAL_SEEDS[:{n_scenes}]), {seconds:g}-s evaluation "
             "episodes; the 95 % interval is a bootstrap over scenes. ITB_u counts every request as a click.", "",
             "| strategy | " + " | ".join(head) + " | episodes | clicks |",
             "|---|" + "---|" * (len(head) + 2)]
    for label, key in rows:
        paper = PAPER.get(key)
        row = stats.get(key)
        cells = []
        for i, (metric, _, _) in enumerate(METRICS):
            if row is None or row.get("status") != "ran":
                ours = "not shipped" if row is not None and row.get("status") == "not shipped" else "not run"
            else:
                m = row[metric]
                ours = f"{fmt(m['mean'])} [{fmt(m['lo'])}, {fmt(m['hi'])}]"
            cells += [ours, fmt(paper[i]) if paper else "—"]
        ran = row is not None and row.get("status") == "ran"
        extra = [str(row["episodes"]), f"{row['clicks']:.1f}"] if ran else ["0", "—"]
        lines.append(f"| {label} | " + " | ".join(cells + extra) + " |")
    return "\n".join(lines) + "\n"


def claims_markdown(per_scene: dict[str, dict[str, dict[int, float]]], n_boot: int, n_scenes: int) -> str:
    """``claims.md`` from each row's per-scene figures (row → metric → scene seed → value): the
    ratios of :data:`CLAIMS`, paired over the scenes both rows played."""
    col = {"itb_t_5min": 0, "itb_u_5min": 1, "itb_t_1min": 2}
    lines = ["### The paper's claims as ratios of two rows", "",
             f"Ratio of the two rows' means over the {n_scenes} evaluation scenes; ours with a 95 % paired bootstrap "
             "interval (both rows resampled by the same scenes); the paper's is the same ratio of its table values. "
             "Above 1: the first row is higher.", ""]
    for title, comparisons in CLAIMS:
        metrics = comparisons[0][3]
        lines += [f"#### {title}", "",
                  "| comparison | " + " | ".join(f"{CLAIM_METRICS[m]} (ours, 95 % CI) | {CLAIM_METRICS[m]} (paper)"
                                                  for m in metrics) + " |",
                  "|---|" + "---|" * (2 * len(metrics))]
        for label, num, den, ms in comparisons:
            cells = []
            for m in ms:
                a, b = per_scene.get(num, {}).get(m), per_scene.get(den, {}).get(m)
                if a is None or b is None:
                    cells.append("not run")
                else:
                    common = sorted(set(a) & set(b))
                    r, lo, hi = paired_ratio([a[k] for k in common], [b[k] for k in common], n_boot)
                    cells.append(f"{r:.2f}× [{lo:.2f}, {hi:.2f}]" if math.isfinite(r) else "n/a")
                pa, pb = PAPER.get(num), PAPER.get(den)
                cells.append(f"{pa[col[m]] / pb[col[m]]:.2f}×" if pa and pb else "—")
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


# ----------------------------------------------------------------------------- CSV

def _csv(path: Path, header: list[str], rows) -> None:
    import io
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    w.writerows(rows)
    atomic_write(path, buf.getvalue().encode())


def write_traces_csv(path: Path, traces: dict[str, list[Trace]]) -> None:
    """Every step of every trace: ``row, scene_seed, p0, step, t_elapsed_s, ap, action, request``."""
    _csv(path, ["row", "scene_seed", "p0", "step", "t_elapsed_s", "ap", "action", "request"],
         ([key, t.scene_seed, repr(t.p0), i + 1, repr(te), repr(ap), a, int(r)]
          for key, ts in traces.items() for t in ts
          for i, (te, ap, a, r) in enumerate(zip(t.t_elapsed_s, t.ap, t.action, t.request))))


# ----------------------------------------------------------------------------- the report

def write_report(out: Path, rows, traces: dict[str, list[Trace]], seconds: float, missing: list[str],
                 n_boot: int = 10_000) -> dict:
    """Tables, CSVs and figures under ``out``; the per-row statistics."""
    from policy.evaluate_figures import plot_actions, plot_p_telapsed_bands, plot_tradeoff

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    stats, bands = {}, {}
    missing = set(missing)
    for row in rows:
        entry = {"label": row.label, "platform": row.platform, "w_n": row.w_n, "policy": row.agent_file or row.policy}
        ts = traces.get(row.key, [])
        if row.agent_file in missing:
            entry["status"] = "not shipped"
        elif ts:
            entry.update(status="ran", **row_stats(ts, seconds, n_boot))
            bands[row.key] = p_telapsed_band(ts, seconds, n_boot)
        else:
            entry["status"] = "not run"
        stats[row.key] = entry
    n_scenes = max((len(v) for v in traces.values()), default=0)
    for name in TABLES:
        atomic_write(out / f"{name}.md", table_markdown(name, stats, seconds, n_scenes).encode())
    per_scene = {}
    for row in rows:
        if stats[row.key]["status"] == "ran":
            summaries = [(t.scene_seed, t.summary(seconds)) for t in traces[row.key]]
            per_scene[row.key] = {m: {seed: s[m] for seed, s in summaries} for m in CLAIM_METRICS}
    atomic_write(out / "claims.md", claims_markdown(per_scene, n_boot, n_scenes).encode())
    write_traces_csv(out / "traces.csv", {k: v for k, v in traces.items() if v})
    keys = list(bands)
    n_bins = int(math.ceil(seconds))
    _csv(out / "p_telapsed.csv", ["t_s"] + [f"{k}{s}" for k in keys for s in ("", "_lo", "_hi")],
         ([t] + [("" if not np.isfinite(v) else repr(float(v))) for k in keys for v in (b[t] for b in bands[k])]
          for t in range(n_bins)))
    labels = {r.key: r.label for r in rows}
    not_shipped = sorted(missing)
    for platform in ("A", "B"):
        curves = {labels[k]: bands[k] for k in
                  (f"agent_{platform}_on_{platform}", f"agent_{'B' if platform == 'A' else 'A'}_on_{platform}",
                   f"random_{platform}", f"heuristic_{platform}", f"oracle_{platform}") if k in bands}
        plot_p_telapsed_bands(curves, out / f"p_telapsed_{platform}.png", seconds,
                              f"P_telapsed, platform {platform}, {n_scenes} evaluation scenes", not_shipped)
    sweep = {labels[k]: bands[k] for k in (*SWEEP["separately trained"], *SWEEP["conditioned"], "random_A")
             if k in bands}
    plot_p_telapsed_bands(sweep, out / "p_telapsed_wn.png", seconds,
                          f"P_telapsed for w_n = 0, 0.3, 0.6, platform A, {n_scenes} scenes", not_shipped)
    plot_actions({labels[k]: s["actions"] for k, s in stats.items() if s["status"] == "ran"},
                 out / "actions.png", not_shipped)
    plot_tradeoff({name: [(w, stats[k]) for w, k in zip(SWEEP_WN, keys_) if stats.get(k, {}).get("status") == "ran"]
                   for name, keys_ in SWEEP.items()},
                  [(w, PAPER[k]) for w, k in zip(SWEEP_WN, SWEEP["separately trained"])],
                  out / "itb_tradeoff.png", seconds, not_shipped)
    return {"rows": stats}
