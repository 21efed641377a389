"""A trained network as the file the daemon and ``curiosity rollout --policy`` load, with its card.

``export_agent(path, net, card)`` writes ``agent.pt`` (policy.agent.save_agent; ``half=True``
stores float16 weights, half the size, for shipping) and the JSON card ``agent.json`` beside it:
how it was made (platform, w_n or its range, the network, env steps, updates, episodes, wall time,
the commit) and its latest validation figures. ``curiosity rollout`` takes the card's platform by
default and a conditioned agent's card names its range.
"""
from __future__ import annotations

import json
import subprocess
from pathlib import Path

from logs.files import atomic_write
from policy.agent import CuriosityNet, card_path, save_agent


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


def export_agent(path: str | Path, net: CuriosityNet, card: dict, half: bool = False) -> Path:
    """Write the agent file and its card; the agent file's path."""
    path = Path(path)
    save_agent(path, net, meta={k: card[k] for k in ("platform", "w_n", "wn_range", "env_steps") if k in card},
               half=half)
    atomic_write(card_path(path), (json.dumps(card, indent=1, default=float) + "\n").encode())
    return path
