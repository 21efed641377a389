"""The curiosity agent's network (paper Fig. "DQN-Fused"), its checkpoint file, and its greedy policy.

**Network** (:class:`CuriosityNet`), per DESIGN.md §3: the 84×84×5 view through DQN's three
convolutions (32@8×8/4, 64@4×4/2, 64@3×3/1, ReLU) and a 512-unit layer; the position
``[α/360, r/r_max]`` through a 16-unit layer; both concatenated, then two 512-unit layers, an LSTM
(the recurrent state carries what the agent has seen and done in the episode), and a dueling head:
``Q = V + A − mean(A)`` over the six actions. Views enter as uint8 and are scaled to [0, 1] inside.
Inputs are sequences ``[B, T, ...]``; the LSTM state ``(h, c)``, each ``[1, B, H]``, goes in and
comes out so that an episode can be stepped one action at a time or replayed as a sequence
(:mod:`policy.train` trains it, R2D2-style). ``encode`` (everything before the LSTM) and ``head``
(the dueling head) are exposed for the learner's burn-in. Beside the paper's shape,
:data:`NETWORKS` names a smaller one (``"small"``, a quarter of the parameters) and a tiny one for tests.
The LSTM, head and stepping live in :class:`policy.qnet.RecurrentQNet`.

**The cached-view network** (``"cached"``, ``AgentConfig.encoder = "cached"``, issue #22;
:class:`policy.cached.CachedNet`): the same inputs, but the RGB through the trainee's frozen
layers, computed once per (scene, grid point), and the box and detection channels as numbers, so
that a learner update costs a small fraction of the convolutional ones'. :func:`build_net`
makes either from a config; everything below takes either.

**w_n as an input** (beyond the paper, its "future work"): with ``AgentConfig.wn_input`` the
annoyance weight w_n joins the position vector (the position branch takes 3 numbers), so one
network can be run at any w_n; ``forward(..., wn=...)`` then needs it, ``[B, T]``.

**The previous action as an input** (R2D2, Kapturowski et al. 2019, feeds the LSTM the previous
action and reward): with ``AgentConfig.prev_action_input`` the action taken at the step before,
one-hot (all zeros at an episode's first step, where there is none), joins the fused features that
enter the LSTM; ``forward(..., prev_action=...)`` then needs it, ``[B, T]`` int64 with −1 for
"none". The reward is left out: in flight there is no ground truth to compute it from.

**The tracked box's summary as an input** (ours): with ``AgentConfig.track_input`` three numbers
read off the view (:func:`track_summary`: a box tracked or not, its share of the view, the best
detection confidence on it) join the LSTM's input as well. They add no information, only a
shortcut to what the convolutions would have to learn to read.

**Checkpoint** (:func:`save_agent`, :func:`load_agent`): a ``torch.save`` dictionary
``{"format": "curiosity-agent", "version": 1, "config": AgentConfig fields, "state_dict": ...,
"meta": {...}}`` read back with ``weights_only=True`` and checked field by field and tensor by
tensor (a wrong or damaged file raises :class:`AgentCheckpointError` naming the file and what is
wrong). Files are written atomically.

**Card**: beside ``agent.pt`` a JSON card ``agent.json`` may say how the agent was made (platform,
w_n, steps, wall time, commit, validation summary); :func:`read_card` reads it (``{}`` without one).

**Policy** (:class:`AgentPolicy`): greedy on the Q-values, the LSTM state carried from step to
step and cleared by ``reset()`` (a new episode); ``q_values`` keeps the last step's values for
logging. It has the baselines' interface (``reset()``, ``policy(obs) -> action``). A w_n-conditioned
network is given its w_n when the policy is made (default: the card's ``w_n``, else 0).
"""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from flight.timing import REQUEST, STAY
from logs.files import atomic_write
from perception.threads import ThreadLimits
from perception.weights import check_state, read_checked
from policy.cached import POOLS, CachedNet, feature_dim
from policy.qnet import TRACK_FEATURES, RecurrentQNet, scale_view, track_summary  # noqa: F401 (re-exported)

FORMAT = "curiosity-agent"
ENCODERS = ("conv", "cached")
VERSION = 1


class AgentCheckpointError(ValueError):
    """An agent checkpoint that cannot be used: missing, corrupt, or made for another network."""


@dataclass(frozen=True)
class AgentConfig:
    """The network's shape (paper Fig. DQN-Fused unless said)."""

    view_channels: int = 5
    """State channels: RGB, the tracked box, the detections (paper §State)."""
    view_size: int = 84
    """State side in pixels (paper: 84, as DQN)."""
    conv: tuple[tuple[int, int, int], ...] = ((32, 8, 4), (64, 4, 2), (64, 3, 1))
    """(channels, kernel, stride) per convolution: DQN's (Mnih et al., 2015), as the paper."""
    view_fc: int = 512
    """Units after the convolutions (paper: 512)."""
    position_fc: int = 16
    """Units of the position branch (paper: 16)."""
    fused_fc: tuple[int, ...] = (512, 512)
    """Layers after the concatenation (paper: two of 512)."""
    lstm_hidden: int = 512
    """LSTM units. The paper does not give them; 512 as R2D2 (Kapturowski et al., 2019)."""
    n_actions: int = 6
    """Algorithm 1's actions."""
    wn_input: bool = False
    """Take w_n as a third number beside the position (the w_n-conditioned agent, issue #11; the
    paper trains one agent per w_n)."""
    prev_action_input: bool = False
    """Feed the LSTM the previous action, one-hot (R2D2 feeds the previous action and reward; ours:
    the heuristic's strength is counting its own stays and moves, issue #11)."""
    track_input: bool = False
    """Feed the LSTM three numbers read off the view: whether a box is tracked, the share of the
    view it covers, and the highest detection confidence inside it (ours, issue #11: the numbers
    the heuristic decides on; trained on the view alone, the cross-entropy run had learned only the
    heuristic's overall action shares after 200 updates, docs/AGENTS.md)."""
    mask_idle_stay: bool = False
    """Never choose the stay while no box is tracked (ours, issue #22: such a stay trains nothing
    and only spends time, yet the cached-network runs learned to repeat it for whole minutes,
    docs/AGENTS.md "The idle loop"). Read off the state's tracked-box channel, so the daemon and
    the evaluation mask exactly as training did; the learner's targets mask it too."""
    encoder: str = "conv"
    """How the view is read: "conv", the paper's convolutions over all five channels, trained; or
    "cached" (ours, issue #22), the RGB through the trainee's frozen layers, computed once per
    (scene, grid point), and the dynamic channels as numbers (policy.cached). ``conv`` and
    ``view_channels`` do not apply to "cached", nor the four fields below to "conv"."""
    view_grid: int = 3
    """"cached": the frozen encoding (21 × 21 cells × 48 channels) pooled to this many cells a side
    (ours: a linear probe of the subject's box centre and size on held-out training scenes kept
    more at 3 than at 2, and about as much as at 4; docs/BENCHMARKS.md)."""
    view_pool: str = "max"
    """"cached": that pooling, "avg" or "max" (ours: max kept more of the box than avg in that probe)."""
    mask_grid: int = 7
    """"cached": cells a side of the grid the box and detection channels are summarised on (12 px)."""
    dynamic_fc: int = 32
    """"cached": units of the layer the dynamic numbers pass through (ours)."""

    def __post_init__(self) -> None:
        sizes = [self.view_channels, self.view_size, self.view_fc, self.position_fc, self.lstm_hidden,
                 self.n_actions, self.view_grid, self.mask_grid, self.dynamic_fc, *self.fused_fc,
                 *(v for layer in self.conv for v in layer)]
        for flag in ("wn_input", "prev_action_input", "track_input"):
            if not isinstance(getattr(self, flag), bool):
                raise ValueError(f"AgentConfig.{flag} must be True or False, got {getattr(self, flag)!r}")
        if self.encoder not in ENCODERS:
            raise ValueError(f"AgentConfig.encoder must be one of {ENCODERS}, got {self.encoder!r}")
        if self.view_pool not in POOLS:
            raise ValueError(f"AgentConfig.view_pool must be one of {POOLS}, got {self.view_pool!r}")
        if any(int(v) != v or v < 1 for v in sizes) or not self.conv:
            raise ValueError(f"AgentConfig: every size must be a positive integer, got {self}")
        side = self.view_size
        for _, kernel, stride in self.conv:
            side = (side - kernel) // stride + 1
            if side < 1:
                raise ValueError(f"AgentConfig.conv shrinks a {self.view_size} px view to nothing")
        if self.encoder == "cached" and (self.view_size != 84 or self.view_grid > 21 or self.mask_grid > 84):
            raise ValueError("AgentConfig: a cached network reads 84 px views, at most 21 view cells and 84 mask "
                             f"cells a side, got {self.view_size}, {self.view_grid} and {self.mask_grid}")

    @property
    def conv_out(self) -> int:
        side = self.view_size
        for _, kernel, stride in self.conv:
            side = (side - kernel) // stride + 1
        return self.conv[-1][0] * side * side

    @staticmethod
    def from_dict(d: dict) -> "AgentConfig":
        d = dict(d)
        d["conv"] = tuple(tuple(layer) for layer in d.get("conv", AgentConfig.conv))
        d["fused_fc"] = tuple(d.get("fused_fc", AgentConfig.fused_fc))
        return AgentConfig(**d)

    @property
    def position_inputs(self) -> int:
        """Numbers entering the position branch: ``[α/360, r/r_max]`` (and w_n)."""
        return 3 if self.wn_input else 2

    @property
    def lstm_inputs_extra(self) -> int:
        """Numbers joining the fused features at the LSTM's input: the one-hot previous action and the
        tracked box's summary (:func:`track_summary`)."""
        return (self.n_actions if self.prev_action_input else 0) + (TRACK_FEATURES if self.track_input else 0)

    @property
    def feature_dim(self) -> int | None:
        """Numbers a cached network takes per step in place of the view (policy.cached); None for "conv"."""
        return feature_dim(self) if self.encoder == "cached" else None


NETWORKS = {
    "paper": AgentConfig(),
    "small": AgentConfig(conv=((16, 8, 4), (32, 4, 2), (32, 3, 1)), view_fc=256, fused_fc=(256,), lstm_hidden=256),
    "tiny": AgentConfig(conv=((8, 8, 4), (16, 4, 2), (16, 3, 1)), view_fc=64, fused_fc=(64,), lstm_hidden=32),
    "cached": AgentConfig(encoder="cached", view_fc=64, dynamic_fc=32, fused_fc=(64,), lstm_hidden=64),
    "cached_tiny": AgentConfig(encoder="cached", view_grid=2, mask_grid=4, view_fc=32, dynamic_fc=16,
                               fused_fc=(32,), lstm_hidden=16),
}
"""Named shapes: the paper's (4.3 M parameters), a smaller one (1.0 M: half the channels, one
fused layer, 256 units; ours, a lever for the CPU budget of issue #11), a tiny one (0.1 M)
for tests and debugging runs of seconds; and the cached-view network (ours, issue #22; 74 k
trained parameters beside the trainee's 12 k frozen ones; policy.cached), with a tiny one for
tests. The cached shape's widths were chosen by learner updates per second against the small
shape's in the same run (64 LSTM units: 41× the small shape's rate, 128 units: 31×; one fused
layer as the small shape, docs/BENCHMARKS.md)."""


def build_net(cfg: AgentConfig, pretrained: bool = True) -> RecurrentQNet:
    """The network of ``cfg``: :class:`CuriosityNet` or, for ``encoder="cached"``,
    :class:`policy.cached.CachedNet` (``pretrained``: its frozen encoder from the trainee's base
    model; False when the weights are loaded next)."""
    return CachedNet(cfg, pretrained) if cfg.encoder == "cached" else CuriosityNet(cfg)


def network_config(name: str, wn_input: bool = False, prev_action_input: bool = False,
                   track_input: bool = False, mask_idle_stay: bool = False) -> AgentConfig:
    """The named shape (:data:`NETWORKS`), with or without the w_n, previous-action and tracked-box
    inputs and the idle-stay mask."""
    if name not in NETWORKS:
        raise ValueError(f"unknown network {name!r}: use one of {sorted(NETWORKS)}")
    return AgentConfig(**{**asdict(NETWORKS[name]), "wn_input": bool(wn_input),
                          "prev_action_input": bool(prev_action_input), "track_input": bool(track_input),
                          "mask_idle_stay": bool(mask_idle_stay)})


def stay_allowed(view: np.ndarray) -> bool:
    """Whether the stay does anything in state ``view`` uint8 ``[84, 84, 5]``: a box is tracked
    (policy.state's channel 3 is not all zeros), so the stay trains on it."""
    return bool(np.asarray(view)[..., 3].any())


def choose_action(q: np.ndarray, stay_ok: bool, explore: bool, rng: np.random.Generator) -> int:
    """The action from Q-values ``q`` [6]: uniform when ``explore``, else the greedy one; without
    ``stay_ok`` the stay is left out of both (:attr:`AgentConfig.mask_idle_stay`). With the stay
    allowed the draw is ``rng.integers(6)``, as before the mask existed."""
    if explore:
        return int(rng.integers(len(q))) if stay_ok else STAY + 1 + int(rng.integers(len(q) - 1))
    return int(np.argmax(q)) if stay_ok else STAY + 1 + int(np.argmax(q[STAY + 1:]))


class CuriosityNet(RecurrentQNet):
    """Recurrent dueling Q-network: ``(view [B, T, N, N, 5] uint8, position [B, T, 2], state)``
    → ``(q [B, T, 6], state)``."""

    def __init__(self, cfg: AgentConfig | None = None):
        super().__init__()
        self.cfg = cfg = cfg or AgentConfig()
        convs, channels = [], cfg.view_channels
        for out, kernel, stride in cfg.conv:
            convs.append(nn.Conv2d(channels, out, kernel, stride))
            channels = out
        self.convs = nn.ModuleList(convs)
        self.view_fc = nn.Linear(cfg.conv_out, cfg.view_fc)
        self.position_fc = nn.Linear(cfg.position_inputs, cfg.position_fc)
        fused, width = [], cfg.view_fc + cfg.position_fc
        for units in cfg.fused_fc:
            fused.append(nn.Linear(width, units))
            width = units
        self.fused = nn.ModuleList(fused)
        self._build_recurrent(width)

    def encode(self, view: torch.Tensor, position: torch.Tensor, wn: torch.Tensor | None = None,
               prev_action: torch.Tensor | None = None) -> torch.Tensor:
        """Everything before the LSTM: ``[B, T, ...]`` inputs → ``[B, T, F]`` features. A uint8 view
        is scaled to [0, 1] here; a float view is taken as scaled already (:func:`scale_view`)."""
        b, t = view.shape[:2]
        x = (view if view.is_floating_point() else scale_view(view)).reshape(b * t, *view.shape[2:])
        track = track_summary(x) if self.cfg.track_input else None
        x = x.permute(0, 3, 1, 2)
        for conv in self.convs:
            x = F.relu(conv(x))
        x = F.relu(self.view_fc(x.flatten(1)))
        p = F.relu(self.position_fc(self.positions(position, wn, b, t)))
        x = torch.cat([x, p], 1)
        for layer in self.fused:
            x = F.relu(layer(x))
        return self.extras(x, b, t, prev_action, track)


def _halved(net: RecurrentQNet) -> set[str]:
    """The tensors a half-precision file stores as float16: the trained ones (a cached network's
    frozen encoder stays float32, so that it encodes as it did in training)."""
    frozen = {name for name, p in net.named_parameters() if not p.requires_grad}
    return {name for name in net.state_dict() if name not in frozen}


def save_agent(path: str | Path, net: RecurrentQNet, meta: dict | None = None, half: bool = False) -> Path:
    """Write ``net`` (its config and weights) as an agent checkpoint, atomically; ``half`` stores
    the trained weights as float16 (half the size; loaded back as float32)."""
    halved = _halved(net) if half else set()
    payload = {"format": FORMAT, "version": VERSION, "config": asdict(net.cfg),
               "state_dict": {k: v.detach().clone().to(torch.float16 if k in halved else v.dtype).contiguous()
                              for k, v in net.state_dict().items()},
               "half": bool(half), "meta": dict(meta or {})}
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write(path, lambda f: torch.save(payload, f))


def load_agent(path: str | Path) -> tuple[RecurrentQNet, dict]:
    """The network stored in an agent checkpoint (in eval mode) and the checkpoint's ``meta``."""
    path = Path(path)
    payload = read_checked(path, FORMAT, VERSION, AgentCheckpointError, "curiosity agent checkpoint",
                           "an agent checkpoint is what policy.agent.save_agent writes")
    try:
        cfg = AgentConfig.from_dict(payload.get("config") or {})
    except (TypeError, ValueError) as exc:
        raise AgentCheckpointError(f"{path}: bad network config ({exc})") from exc
    net = build_net(cfg, pretrained=False)
    state = payload.get("state_dict")
    if not isinstance(state, dict):
        raise AgentCheckpointError(f"{path}: no network weights")
    expected = net.state_dict()
    if payload.get("half"):
        halved = _halved(net)
        expected = {k: v.half() if k in halved else v for k, v in expected.items()}
    check_state(path, "network", state, expected, AgentCheckpointError, "this network")
    net.load_state_dict(state)          # float16 weights are cast to the network's float32
    return net.eval(), dict(payload.get("meta") or {})


def card_path(path: str | Path) -> Path:
    """Where an agent file's JSON card lies: ``agent.pt`` → ``agent.json``."""
    return Path(path).with_suffix(".json")


def read_card(path: str | Path) -> dict:
    """The JSON card beside an agent file (``{}`` when there is none); a card that is not a JSON
    object raises :class:`AgentCheckpointError` naming it."""
    card = card_path(path)
    if not card.is_file():
        return {}
    try:
        got = json.loads(card.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise AgentCheckpointError(f"{card}: unreadable agent card ({exc})") from exc
    if not isinstance(got, dict):
        raise AgentCheckpointError(f"{card}: an agent card must be a JSON object")
    return got


def act_epsilon(path: str | Path) -> float:
    """The ε the agent in ``path`` acts with: its card's ``act_epsilon`` (``curiosity train ship
    --epsilon``, chosen on validation scenes), 0 (greedy) when the card has none. A bad value raises
    naming the card."""
    value = read_card(path).get("act_epsilon", 0.0)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= value <= 1.0:
        raise ValueError(f"{card_path(path)}: act_epsilon must be a number in [0, 1], got {value!r}")
    return float(value)


BREAKS = ("any", "move")
"""What an agent does when its stay cap binds (``AgentPolicy``'s ``break_with``)."""


def check_max_stays(value, name: str = "max_stays") -> int:
    """``value`` as a stay cap (an integer ≥ 0, 0: no cap); anything else raises naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ValueError(f"{name} must be an integer ≥ 0 (0: no cap), got {value!r}")
    return value


def act_max_stays(path: str | Path) -> int:
    """The most stays in a row the agent in ``path`` may make: its card's ``act_max_stays``
    (chosen on validation scenes, docs/AGENTS.md "A cap on stays in a row"), 0 (no cap) when the
    card has none. A bad value raises naming the card."""
    return check_max_stays(read_card(path).get("act_max_stays", 0), f"{card_path(path)}: act_max_stays")


def check_break_with(value, name: str = "break_with") -> str:
    """``value`` as what a binding stay cap does (one of :data:`BREAKS`); anything else raises naming ``name``."""
    if value not in BREAKS:
        raise ValueError(f"{name} must be one of {', '.join(BREAKS)}, got {value!r}")
    return value


def act_stay_break(path: str | Path) -> str:
    """What the agent in ``path`` does when its stay cap binds: its card's ``act_stay_break``
    ("any", the best other action, when the card has none; "move", the best move). A bad value
    raises naming the card."""
    return check_break_with(read_card(path).get("act_stay_break", "any"), f"{card_path(path)}: act_stay_break")


class AgentPolicy:
    """Greedy action from a network (:func:`build_net`), the LSTM state carried between calls; a
    w_n-conditioned network is run at ``w_n``. With ``epsilon`` > 0, ε-greedy: a uniform action
    with probability ε (the recurrent state still sees every step). With ``max_stays`` > 0, after
    that many stays in a row the stay is masked for one step, a guard applied when acting, never in
    training: ``break_with`` "any" takes the best other action, "move" the best of the four moves
    (the request masked too: a loop broken by "any" asks every K + 1 steps, docs/AGENTS.md)."""

    def __init__(self, net: RecurrentQNet, w_n: float = 0.0, epsilon: float = 0.0, seed: int = 0,
                 max_stays: int = 0, break_with: str = "any"):
        self.net = net.eval()
        if not 0.0 <= float(w_n) <= 1.0:
            raise ValueError(f"AgentPolicy: w_n must lie in [0, 1], got {w_n}")
        if not 0.0 <= float(epsilon) <= 1.0:
            raise ValueError(f"AgentPolicy: epsilon must lie in [0, 1], got {epsilon}")
        self.max_stays = check_max_stays(max_stays, "AgentPolicy: max_stays")
        self.break_with = check_break_with(break_with, "AgentPolicy: break_with")
        self.w_n, self.epsilon, self.seed = float(w_n), float(epsilon), int(seed)
        self._wn = torch.full((1, 1), self.w_n) if net.cfg.wn_input else None
        # one torch thread while acting: a step is one small forward, and torch's default of a
        # thread per core waits for a busy core (flown beside the SITL: 14 ms median, 90 ms p90 a
        # decision on two loaded cores, against 1.9 / 2.4 ms on one thread; docs/RESULTS.md)
        self._threads = ThreadLimits(1, None)
        self.reset()

    @staticmethod
    def from_checkpoint(path: str | Path, w_n: float | None = None, epsilon: float | None = None,
                        seed: int = 0, max_stays: int | None = None, break_with: str | None = None) -> "AgentPolicy":
        """The agent in ``path``; ``w_n`` None takes the card's (else 0) for a conditioned network,
        ``epsilon`` None the card's ``act_epsilon`` (:func:`act_epsilon`), ``max_stays`` None the
        card's ``act_max_stays`` (:func:`act_max_stays`), ``break_with`` None the card's
        ``act_stay_break`` (:func:`act_stay_break`)."""
        net, _ = load_agent(path)
        if w_n is None:
            w_n = float(read_card(path).get("w_n", 0.0) or 0.0)
        if epsilon is None:
            epsilon = act_epsilon(path)
        if max_stays is None:
            max_stays = act_max_stays(path)
        if break_with is None:
            break_with = act_stay_break(path)
        return AgentPolicy(net, w_n, epsilon, seed, max_stays, break_with)

    def reset(self) -> None:
        """A new episode: forget the recurrent state; the ε draws start again from ``seed``, so an
        episode's actions do not depend on the episodes played before it."""
        self.state = None
        self.prev_action = -1
        self.stays = 0
        self.q_values: np.ndarray | None = None
        self.rng = np.random.default_rng(self.seed)

    def __call__(self, obs: dict) -> int:
        with torch.inference_mode(), self._threads:
            view = torch.from_numpy(np.ascontiguousarray(obs["view"]))[None, None]
            position = torch.from_numpy(np.asarray(obs["position"], np.float32))[None, None]
            prev = torch.full((1, 1), self.prev_action, dtype=torch.int64) if self.net.cfg.prev_action_input else None
            q, self.state = self.net(view, position, self.state, wn=self._wn, prev_action=prev)
        self.q_values = q[0, 0].numpy().copy()
        stay_ok = not self.net.cfg.mask_idle_stay or stay_allowed(obs["view"])
        capped = bool(self.max_stays and self.stays >= self.max_stays)
        explore = self.epsilon > 0.0 and self.rng.random() < self.epsilon
        if capped and self.break_with == "move":
            moves = self.q_values[REQUEST + 1:]
            action = REQUEST + 1 + int(self.rng.integers(len(moves)) if explore else np.argmax(moves))
        else:
            action = choose_action(self.q_values, stay_ok and not capped, explore, self.rng)
        self.prev_action = action
        self.stays = self.stays + 1 if action == STAY else 0
        return action
