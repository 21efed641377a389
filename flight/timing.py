"""The paper's time model (§Timing and Time-Model) and its two platform profiles (§Experiments).

Each action-step ``i`` takes ``t_i`` seconds of mission time:

=================  =================================================================
action             t_i
=================  =================================================================
0 stay             ``t_train`` with a training round; ``t_idle`` without (see below)
1 request          ``t_click + t_train``; ``t_click`` alone when there is nothing to annotate
2/3 left/right     orbital ``t_move = 2πr·(Δα/360°)/s_a``; ``max(t_move, t_train)`` when training
4/5 fwd/backward   radial ``t_move = Δr/s_a``; ``max(t_move, t_train)`` when training
=================  =================================================================

A forward step at ``r_min`` or a backward step at ``r_max`` does not move the drone but costs the
same as a radial step that does: the paper's "at minimum incur a time cost ``t_move``" is a cost
of choosing the action, and Algorithm 1 still runs its training round.

The paper leaves open how long a stay without a training round lasts. We charge ``t_idle_s``,
by default equal to ``t_train_s``: the agent decides at the trainee's cadence, so standing still
costs the same whether or not a tracked box is there to train on, and the agent gains nothing by
idling instead of training. Set ``t_idle_s`` to make another choice explicit.

**Extras (ours, off by default).** ``move_extra_s``, ``stay_extra_s`` and ``request_extra_s`` add
a fixed time to every step of their kind: what a flight takes beyond the model (the goto command,
speeding up, braking inside the acceptance radius, the wait for a fresh frame), as the flight
check measures it (``hil.flight_gap``). Zero, the default, is the paper's model.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

STAY, REQUEST, LEFT, RIGHT, FORWARD, BACKWARD = range(6)
"""Action indices in Algorithm 1's order (request = 1; the paper's timing text says 0, a slip)."""
ACTION_NAMES = ("stay", "request", "left", "right", "forward", "backward")


def _check_positive(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be positive and finite, got {value!r}")


def _check_extra(name: str, value: float) -> None:
    if isinstance(value, bool) or not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
        raise ValueError(f"{name} must be a finite number of seconds ≥ 0, got {value!r}")


@dataclass(frozen=True)
class PlatformProfile:
    """A drone and compute platform: how fast it flies and how long a training round takes."""

    name: str
    s_a_mps: float
    """s_a: the drone's cruise speed along the disk, m/s (paper §Experiments)."""
    t_train_s: float
    """t_train: one trainee training round on this platform's computer, s (paper §Experiments)."""

    def __post_init__(self) -> None:
        _check_positive("PlatformProfile.s_a_mps", self.s_a_mps)
        _check_positive("PlatformProfile.t_train_s", self.t_train_s)


PLATFORM_A = PlatformProfile("A", s_a_mps=2.5, t_train_s=0.305)
"""Agent A's platform: a slow drone with a desktop GPU (GTX 1080) doing the training (paper)."""
PLATFORM_B = PlatformProfile("B", s_a_mps=10.0, t_train_s=2.5)
"""Agent B's platform: a fast drone training on a Jetson TX2 (paper)."""
PLATFORMS = {"A": PLATFORM_A, "B": PLATFORM_B}


@dataclass(frozen=True)
class TimingConfig:
    """Parameters of the time model. Defaults are the paper's platform A (§Experiments)."""

    platform: PlatformProfile = field(default_factory=lambda: PLATFORM_A)
    """s_a and t_train: which platform is simulated (paper: A or B)."""
    t_click_s: float = 0.9
    """t_click: time for the human to draw one box (paper §Experiments: 0.9 s)."""
    t_idle_s: float | None = None
    """Time of a stay without a training round; ``None`` means ``t_train_s`` (our choice, see module
    docstring: the paper does not say)."""
    move_extra_s: float = 0.0
    """Added to every move's t_i (left, right, forward, backward): a flight's own overhead (ours; 0 = the paper)."""
    stay_extra_s: float = 0.0
    """Added to every stay's t_i (ours; 0 = the paper)."""
    request_extra_s: float = 0.0
    """Added to every request's t_i (ours; 0 = the paper)."""

    def __post_init__(self) -> None:
        _check_positive("TimingConfig.t_click_s", self.t_click_s)
        if self.t_idle_s is not None:
            _check_positive("TimingConfig.t_idle_s", self.t_idle_s)
        for name in ("move_extra_s", "stay_extra_s", "request_extra_s"):
            _check_extra(f"TimingConfig.{name}", getattr(self, name))

    @property
    def s_a_mps(self) -> float:
        return self.platform.s_a_mps

    @property
    def t_train_s(self) -> float:
        return self.platform.t_train_s

    @property
    def idle_s(self) -> float:
        return self.t_train_s if self.t_idle_s is None else self.t_idle_s

    def with_platform(self, name: str) -> "TimingConfig":
        if name not in PLATFORMS:
            raise ValueError(f"unknown platform {name!r}: choose one of {sorted(PLATFORMS)}")
        return replace(self, platform=PLATFORMS[name])


def t_move_orbital_s(r_m: float, dalpha_deg: float, s_a_mps: float) -> float:
    """Time to fly one orbital step of ``dalpha_deg`` on the orbit of radius ``r_m``: 2πr·(Δα/360°)/s_a."""
    _check_positive("s_a_mps", s_a_mps)
    return 2.0 * math.pi * r_m * (dalpha_deg / 360.0) / s_a_mps


def t_move_radial_s(dr_m: float, s_a_mps: float) -> float:
    """Time to fly one radial step of ``dr_m`` between orbits: Δr/s_a."""
    _check_positive("s_a_mps", s_a_mps)
    return dr_m / s_a_mps


def step_time_s(cfg: TimingConfig, action: int, *, r_m: float, dr_m: float, dalpha_deg: float,
                trained: bool, annotated: bool = True) -> float:
    """``t_i`` of one action-step (see the module table).

    ``r_m`` is the radius the step starts from (an orbital step is flown on that orbit);
    ``trained`` says whether a training round ran during the step; ``annotated`` (requests only)
    says whether the operator had something to annotate. The step's kind's extra is added.
    """
    if action == STAY:
        return (cfg.t_train_s if trained else cfg.idle_s) + cfg.stay_extra_s
    if action == REQUEST:
        return (cfg.t_click_s + cfg.t_train_s if annotated else cfg.t_click_s) + cfg.request_extra_s
    if action in (LEFT, RIGHT):
        t_move = t_move_orbital_s(r_m, dalpha_deg, cfg.s_a_mps)
    elif action in (FORWARD, BACKWARD):
        t_move = t_move_radial_s(dr_m, cfg.s_a_mps)
    else:
        raise ValueError(f"action {action!r} is not one of 0..5 ({', '.join(ACTION_NAMES)})")
    return (max(t_move, cfg.t_train_s) if trained else t_move) + cfg.move_extra_s
