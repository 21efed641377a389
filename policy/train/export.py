"""A trained network as the file the daemon and ``curiosity rollout --policy`` load, with its card.

``export_agent(path, net, card)`` writes ``agent.pt`` (policy.agent.save_agent; ``half=True``
stores float16 weights, half the size, for shipping) and the JSON card ``agent.json`` beside it:
how it was made (platform, w_n or its range, the network, env steps, updates, episodes, wall time,
the commit, the trainee and the demonstrator, :func:`provenance`) and its latest validation figures.
``curiosity rollout`` takes the card's platform by default and a conditioned agent's card names its
range.

``ship_agent(run_dir, dest)`` (``curiosity train ship DIR --as NAME``) takes a run's ``best.pt``
(the best greedy validation score; validation scenes only) or ``agent.pt`` (the last), and writes it
in half precision with its card into ``policy/checkpoints/``, checking the issue's 10 MB limit.
"""
from __future__ import annotations

import json
import subprocess
from pathlib import Path

from logs.files import atomic_write
from policy.agent import card_path, check_break_with, check_max_stays, load_agent, save_agent
from policy.qnet import RecurrentQNet

SHIP_DIR = Path(__file__).resolve().parents[1] / "checkpoints"
"""Where shipped agents live (``policy/checkpoints/agent_<name>.pt`` with ``agent_<name>.json``)."""
MAX_SHIPPED_BYTES = 10 * 1024 * 1024
"""Largest shipped agent file (issue #11)."""


def commit() -> str | None:
    """The checkout's commit (with ``-dirty`` when it has changes), or None outside a git checkout."""
    root = Path(__file__).resolve().parents[2]
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True, text=True,
                             timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                               capture_output=True, text=True, timeout=10, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return rev + ("-dirty" if dirty else "") if rev else None


def snapshot_name(env_steps: int) -> str:
    """The run-relative name (no suffix) of the agent evaluated at ``env_steps``."""
    return f"snapshots/step_{env_steps:07d}"


def provenance(config: dict) -> dict:
    """What a run's agent learned beside, for its card, from the run's ``TrainConfig.to_dict()``:
    ``trainee``, the online settings of the trainee its episodes trained (policy.env.EnvConfig's
    default trainee; None in the debug env), and ``demonstrator``, who played the demonstration
    episodes ("heuristic", policy.baselines; "teacher for 60 s, then heuristic" for a handover
    demonstrator, policy.teacher; None without demonstrations)."""
    from perception.trainee import TraineeConfig
    demos = config.get("demo_fraction", 0) > 0 or config.get("demo_fraction_final", 0) > 0
    return {"trainee": None if config.get("env") == "debug" else TraineeConfig().describe(),
            "demonstrator": demonstrator_name(config) if demos else None}


def demonstrator_name(config: dict) -> str:
    """Who played a run's demonstrations, in words for its card."""
    orbit = config.get("demo_orbit_steps", 0)
    stepping = f", a radial step after every {orbit} orbital steps" if orbit else ""
    if config.get("demonstrator", "heuristic") == "heuristic":
        return f"heuristic{stepping}"
    if config["demonstrator"] == "priced":
        from policy.baselines import PRICED_WN_PER_MOVE, HeuristicConfig
        base = HeuristicConfig.for_platform(config.get("platform", "A")).refresh_moves
        return (f"heuristic priced at the episode's w_n (asks again after {base} + round(w_n / {PRICED_WN_PER_MOVE:g}) "
                f"moves){stepping}")
    cap = config.get("teacher_max_stays", 0)
    capped = "" if not cap else f" (at most {cap} stay{'' if cap == 1 else 's'} in a row)"
    return f"teacher{capped} for {config.get('handover_s', 60.0):g} s, then heuristic{stepping}"


def export_agent(path: str | Path, net: RecurrentQNet, card: dict, half: bool = False) -> Path:
    """Write the agent file and its card; the agent file's path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    save_agent(path, net, meta={k: card[k] for k in ("platform", "w_n", "wn_range", "env_steps") if k in card},
               half=half)
    _write_card(path, card)
    return path


def _write_card(agent: Path, card: dict) -> None:
    atomic_write(card_path(agent), (json.dumps(card, indent=1, default=float) + "\n").encode())


def agent_file(run_dir: str | Path, which: str) -> Path:
    """Run ``run_dir``'s agent file named by ``which``: "best", "agent" (the last) or the env step of a
    snapshot (``TrainConfig.snapshots``)."""
    run_dir = Path(run_dir)
    if which in ("best", "agent"):
        src = run_dir / f"{which}.pt"
    elif which.isdigit():
        src = run_dir / f"{snapshot_name(int(which))}.pt"
        if not src.exists():
            kept = sorted(p.stem.removeprefix("step_").lstrip("0") for p in (run_dir / "snapshots").glob("step_*.pt"))
            raise FileNotFoundError(f"{src} does not exist: {run_dir} keeps snapshots at env steps "
                                    f"{', '.join(kept) or '(none)'}")
    else:
        raise ValueError(f"which must be 'best', 'agent' or a snapshot's env step, got {which!r}")
    if not src.exists():
        raise FileNotFoundError(f"{src} does not exist: is {run_dir} a training run (curiosity train --out DIR)?")
    return src


def set_max_stays(agent: str | Path, max_stays: int, break_with: str = "any") -> Path:
    """Set a shipped agent's stay cap (its card's ``act_max_stays`` and ``act_stay_break``, read by
    policy.agent.act_max_stays and act_stay_break wherever the agent runs), the change noted on the
    card with the commit it was made at; the agent's file is not touched. The card's path."""
    max_stays, break_with = check_max_stays(max_stays), check_break_with(break_with)
    agent = Path(agent)
    if not agent.is_file() or not card_path(agent).is_file():
        raise FileNotFoundError(f"{agent}: no agent file with its card (a shipped agent: policy/checkpoints/agent_NAME.pt)")
    card = json.loads(card_path(agent).read_text())
    card["act_max_stays"], card["act_stay_break"] = max_stays, break_with
    card.setdefault("act_changes", []).append({"act_max_stays": max_stays, "act_stay_break": break_with,
                                               "commit": commit()})
    _write_card(agent, card)
    return card_path(agent)


def ship_agent(run_dir: str | Path, dest: str | Path, which: str = "best", epsilon: float = 0.0,
               max_stays: int = 0, break_with: str = "any") -> Path:
    """Write run ``run_dir``'s ``which`` agent (:func:`agent_file`) to ``dest`` in half precision,
    its card beside it with where it came from, the ε it acts with (``act_epsilon``, read by
    policy.agent.act_epsilon wherever the agent runs) and its stay cap (``act_max_stays``, broken as
    ``act_stay_break``); the path written."""
    if not (isinstance(epsilon, (int, float)) and 0.0 <= epsilon <= 1.0):
        raise ValueError(f"epsilon must lie in [0, 1], got {epsilon!r}")
    max_stays, break_with = check_max_stays(max_stays), check_break_with(break_with)
    run_dir, dest = Path(run_dir), Path(dest)
    src = agent_file(run_dir, which)
    net, _ = load_agent(src)
    card = json.loads(card_path(src).read_text())
    card["shipped"] = {"from": str(run_dir), "which": which, "half": True, "commit": commit()}
    if "trainee" not in card:  # a run from before cards named them: today's defaults, said so
        card.update(provenance(card.get("config", {})))
        card["shipped"]["provenance"] = "trainee and demonstrator not on the run's card: the defaults at shipping"
    card["act_epsilon"] = float(epsilon)
    card["act_max_stays"], card["act_stay_break"] = max_stays, break_with
    dest.parent.mkdir(parents=True, exist_ok=True)
    export_agent(dest, net, card, half=True)
    size = dest.stat().st_size
    if size > MAX_SHIPPED_BYTES:
        raise ValueError(f"{dest} is {size / 2**20:.1f} MB, more than the {MAX_SHIPPED_BYTES / 2**20:.0f} MB a "
                         f"shipped agent may have")
    return dest
