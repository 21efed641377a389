"""``TrainConfig``: every hyperparameter of training the curiosity agent, in one place.

Each field says where its default comes from: the paper (Teng & Iannucci 2019), R2D2
(Kapturowski et al. 2019), Ape-X (Horgan et al. 2018), DQfD (Hester et al. 2018), Nature DQN
(Mnih et al. 2015), or, marked "ours", the reason we chose it. The paper gives the network and the
environment but none of the DQN hyperparameters; the values here are starting points for a CPU
budget of thousands of learner updates (issue #11), to be tuned on validation scenes only.

Steps are counted in **env steps** (action-steps, summed over actors) and learner **updates**.
Schedules are in absolute env steps, not fractions of ``steps``, so that a run extended with a
larger ``--steps`` on resume follows the same schedule as one started with it.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from flight.timing import PLATFORMS
from policy.agent import NETWORKS, AgentConfig, network_config

ENVS = ("curiosity", "debug")
DEMO_LOSSES = ("margin", "ce")
EVAL_SCORES = ("itb_t_1min", "itb_t")
"""What a run's checks can choose best.pt by (``TrainConfig.eval_score``)."""
DEMONSTRATORS = ("heuristic", "priced", "handover")
"""Who can play a run's demonstration episodes (``TrainConfig.demonstrator``)."""


@dataclass(frozen=True)
class TrainConfig:
    # -- the game ---------------------------------------------------------------------------------
    platform: str = "A"
    """Platform profile the agent trains for, "A" or "B" (paper §Experiments: Agents A and B)."""
    w_n: float = 0.0
    """w_n of the reward (paper: 0 for Agents A and B, 0.3 and 0.6 for the w_n study)."""
    wn_range: tuple[float, float] | None = None
    """Train the w_n-conditioned agent: w_n drawn uniformly from this range per episode and fed to
    the network (beyond the paper, its future work; issue #11 asks for [0, 0.6]). None: fixed
    ``w_n``, the paper's way."""
    env: str = "curiosity"
    """"curiosity" (policy.env.CuriosityEnv, training mode) or "debug" (policy.train.debug_env, a
    tiny env with the same spaces where one action is plainly best: for tests)."""
    n_train_scenes: int = 2000
    """Training pool size (policy.env.EnvConfig's default: every scene rendered once, then reused)."""
    max_episode_steps: int = 10_000
    """Truncation of a training episode (paper: 10,000 action-steps)."""
    seed: int = 0
    """The run's seed: network init, every actor's generator and the replay sampler derive from it."""

    # -- the network ------------------------------------------------------------------------------
    network: str = "small"
    """"paper" (Fig. DQN-Fused, 4.3 M parameters), "small" (1.0 M), "cached" (the RGB's encoding by
    the trainee's frozen layers computed once per scene, the dynamic channels as numbers; a learner
    update ~40× cheaper than the small one's, policy.cached) or "tiny" / "cached_tiny" (tests; see
    policy.agent.NETWORKS). Issue #11 kept the paper's shape as the default unless the smaller one
    won on validation scenes. It did: Agent A's recipe run with each shape, ε 0.2, on
    VAL_SEEDS[4:14] over 5 min. The small shape at 60,096 env steps (the shipped Agent A) had
    1.68e-3 ITB_t, or 0.85× the heuristic's. The paper's shape had 1.50e-3 (0.76×) at 40,128 steps,
    the same wall time, and fell into a loop, at −4.6e-4, at 60,096 (docs/AGENTS.md)."""

    prev_action: bool = False
    """Feed the LSTM the previous action, one-hot (R2D2 feeds the previous action and reward to its
    LSTM; ours: off by default, as the agents shipped before it; a lever of issue #11, decided on
    validation scenes; policy.agent.AgentConfig.prev_action_input)."""
    track_input: bool = False
    """Feed the LSTM the tracked box's summary read off the view (policy.agent.track_summary; ours:
    off by default; a lever of issue #11, decided on validation scenes; policy.agent.AgentConfig.
    track_input). With ``prev_action`` and demonstrations at 100 % → 20 % it made the shipped
    Agent B: 1.8× the first Agent B's 5-min ITB_t on VAL_SEEDS[4:24]. For Agent A it tied
    (docs/AGENTS.md)."""
    # -- acting -----------------------------------------------------------------------------------
    n_actors: int = 2
    """Actors (each one env with its own ε). Two: one per core's worth of env work (ours)."""
    actor_procs: int = 1
    """Worker processes the actors run in, beside the learner's process; 0 runs them in the
    learner's process between updates (slower, same results). One: the learner takes one core,
    the actors and the scene prefetch workers the other (ours; see ``curiosity bench agent``)."""
    phase_steps: int = 96
    """Env steps per actor in one phase. A phase: the actors act with the parameters of its start
    while the learner does ``updates_per_phase`` updates on the replay of its start; both join at
    its end. Deterministic whatever the processes' speeds, so a run resumes bit-exactly (ours:
    sized so that both sides take about as long on these cores: one update of the paper's network
    takes 4.1 s on one thread, 5.5 s beside the actors, and two actors in one worker step ≈ 45
    steps/s, so the learner still sets the pace (``curiosity bench agent``, 2026-12-16:
    ``learner_busy`` 0.99). Each update then trains on 1,280 steps while 192 new ones arrive:
    every step is replayed ≈ 7 times (Nature DQN: 8)."""
    updates_per_phase: int = 1
    """Learner updates per phase (ours)."""
    eps_base: float = 0.4
    """Per-actor ε_i = eps_base^(1 + eps_alpha·i/(N−1)) (Ape-X: 0.4)."""
    eps_alpha: float = 3.0
    """Spread of the per-actor ε (Ape-X: 7 for hundreds of actors; 3 for a few actors, so the
    greediest of two still explores 2.6 % of the time; ours)."""
    eps_start: float = 1.0
    """ε at the start, annealed linearly to each actor's ε_i (Nature DQN: 1.0)."""
    eps_anneal_steps: int = 20_000
    """Env steps of that annealing (Nature DQN anneals over 1 M of 50 M frames, 2 %; ours: ~10 % of
    a two-hour run on these cores)."""

    # -- demonstrations (DQfD) --------------------------------------------------------------------
    demo_fraction: float = 0.3
    """Share of episodes played by the demonstrator (``demonstrator``), stored in the replay as
    demonstrations (DQfD; ours: the budget is thousands of updates, and the heuristic already
    beats Random 4× in the first minute on platform A)."""
    demo_fraction_final: float = 0.1
    """... annealed linearly to this (ours: keep some demonstrations, as DQfD keeps its own)."""
    demo_anneal_steps: int = 100_000
    """Env steps of that annealing (ours)."""
    demonstrator: str = "heuristic"
    """Who plays the demonstration episodes: "heuristic" (policy.baselines); "priced", the heuristic
    with its refresh spaced out by the episode's w_n (``HeuristicConfig.priced``: it asks again after
    2 + round(w_n / 0.075) moves; the same as "heuristic" at w_n 0), for agents whose reward charges
    for clicks (ours: the plain heuristic's demonstrations held the w_n 0.3 agent at its 48 clicks);
    or "handover", the
    privileged teacher (policy.teacher: sim only, it looks ahead on the actor's own env and reads
    the true AP) for the first ``handover_s`` of each episode and the heuristic after it (ours: on
    ten validation scenes of platform A, VAL_SEEDS[4:14], it is 3.11× the heuristic's first-minute
    ITB_t and 0.99× its 5-minute one). Its demonstrations are stored and weighed as the heuristic's.
    Two runs with it learned only its most frequent action, to stay or (capped) to ask, and were
    stopped: no shipped agent used it (docs/AGENTS.md, "A handover demonstrator")."""
    demo_orbit_steps: int = 0
    """The demonstrating heuristic's ``HeuristicConfig.orbit_steps`` (a radial step after this many
    orbital steps), in "heuristic", "priced" and "handover" demonstrations alike; 0: the platform's
    (4). Ours: on ten validation scenes (VAL_SEEDS[4:14], 300-s episodes) 2 gives the heuristic
    2.25x its first-minute ITB_t on platform A and 1.53x on B at 0.99x and 1.01x its 5-minute one
    (docs/AGENTS.md, "A demonstrator that steps inward sooner")."""
    teacher_max_stays: int = 0
    """The teacher's ``TeacherConfig.max_stays`` in a "handover" demonstration (0: no cap)."""
    handover_s: float = 60.0
    """Elapsed seconds of an episode the teacher plays in a "handover" demonstration (ours: the
    issue's first-minute figure; 30 s gave 2.91× and 0.98× on the same scenes)."""
    margin: float = 0.8
    """Large-margin loss: ``max_a [Q(s, a) + margin·(a ≠ a_E)] − Q(s, a_E)`` (DQfD: 0.8)."""
    margin_weight: float = 1.0
    """λ of the demonstration loss (``demo_loss``) on demonstration steps; 0 turns it off (DQfD: λ_2 = 1)."""
    demo_loss: str = "margin"
    """The demonstration loss: "margin", DQfD's large-margin loss, or "ce", the cross-entropy of the
    demonstrated action under softmax(Q), behavioural cloning's loss (ours). The heuristic's action
    depends on its own counters (stays, moves, steps since the last box), which the network does not
    see. Where the demonstrated actions for one input are spread so that none has half of them, the
    large-margin loss is smallest with all Q-values equal, and it stayed at the margin, 0.80, for the
    first 120-270 updates of every run (docs/AGENTS.md). Cross-entropy is smallest where softmax(Q)
    matches the spread, so the most demonstrated action comes first."""

    # -- the learner ------------------------------------------------------------------------------
    batch_size: int = 32
    """Sequences per update (issue #11: 32; R2D2: 64)."""
    burn_in: int = 20
    """Steps unrolled from the stored LSTM state without gradient before the trained part
    (R2D2: 40 of 80; ours: half as long, as our trained part)."""
    train_len: int = 40
    """Trained steps per sequence; also the period between sequence starts, so each step is
    trained in exactly one sequence (issue #11: 40; R2D2: 40 of 80)."""
    n_step: int = 5
    """n of the n-step return (R2D2: 5)."""
    gamma: float = 0.99
    """Discount (R2D2: 0.997; ours: a heuristic's winning episode lasts ≈ 110 steps, and
    1/(1 − γ) = 100 steps keeps the win (R_T = 1) within the horizon)."""
    mask_idle_stay: bool = False
    """Never choose, nor bootstrap from, the stay while no box is tracked (ours, issue #22,
    policy.agent.AgentConfig.mask_idle_stay; docs/AGENTS.md "The idle loop")."""
    discount_time_s: float = 0.0
    """0: γ per decision (R2D2's, and the paper's DQN); τ > 0: γ per τ seconds of mission time, a
    step of ``t_i`` seconds discounting by ``γ^(t_i/τ)`` (a semi-Markov discount,
    policy/train/sequences.py). Ours: an option, 0 by default, for the stay collapse of the first
    cached-network runs (docs/AGENTS.md): on platform A a stay is 0.305 s and a move 0.7–4.4 s,
    so per-decision discounting shortens the horizon of an agent that stays."""
    lr: float = 2.5e-4
    """Adam learning rate (R2D2: 1e-4; ours: 2.5× that, Nature DQN's rate, for thousands rather
    than millions of updates)."""
    adam_eps: float = 1e-3
    """Adam ε (R2D2: 1e-3)."""
    max_grad_norm: float = 10.0
    """Gradient norm clip (ours; Dueling DQN clips at 10)."""
    huber_delta: float = 1.0
    """Huber loss on the TD error (Nature DQN: 1). Chosen over R2D2's value rescaling: the paper's
    reward is bounded, |R_T| ≤ 1, so returns are of order 1 and need no rescaling."""
    target_period: int = 100
    """Updates between target-network copies (R2D2: 2,500; ours: a run has a few thousand
    updates, so 2,500 would copy it once or twice)."""
    replay_capacity: int = 1000
    """Sequences kept (ours: 1,000 sequences of 65 steps are 2.3 GB of views, the most this
    24 GB machine shared with other work should hold; ≈ 40,000 distinct steps)."""
    learn_start: int = 32
    """Sequences in the replay before the first update (ours: one batch, ≈ 1,300 env steps:
    updates are the scarce resource here)."""
    priority_exponent: float = 0.9
    """α of prioritised sequence replay; 0 samples uniformly (R2D2: 0.9)."""
    importance_exponent: float = 0.6
    """β of the importance-sampling weights (R2D2: 0.6)."""
    priority_eta: float = 0.9
    """Sequence priority η·max|δ| + (1 − η)·mean|δ| (R2D2: 0.9)."""
    learner_threads: int = 1
    """Torch threads of the learner (ours: the other core runs the actors; results depend on it,
    so a resumed run must use the same)."""

    # -- the run ----------------------------------------------------------------------------------
    steps: int = 200_000
    """Env steps to train for, rounded up to whole phases (ours: ≈ 1,040 updates; ≈ 1 h of these
    cores with the small network, which trains at ≈ 60 env steps/s with its validations (Agent A
    at w_n 0.3: 80,064 steps in 22 min), and ≈ 1.6 h with the paper's at 35 steps/s)."""
    eval_every: int = 20_000
    """Env steps between greedy evaluations on validation scenes (ours)."""
    eval_scenes: int = 4
    """Validation scenes of each evaluation, VAL_SEEDS[:eval_scenes] (ours: a few; never
    evaluation seeds)."""
    eval_seconds: float = 60.0
    """Elapsed time per validation episode (ours: the first minute, where the issue's bar is hardest)."""
    eval_score: str = "itb_t_1min"
    """What best.pt is chosen by: "itb_t_1min", the first minute's ITB_t, or "itb_t", ITB_t over the
    whole ``eval_seconds`` (ours: with 300-s checks on ten scenes the 5-minute figure, where the
    agents fell short, can choose; docs/AGENTS.md)."""
    snapshots: bool = True
    """Keep every evaluated agent as ``DIR/snapshots/step_<env steps>.pt`` (ours: Agent A0's best by
    its own 4-scene, 1-minute check lost to the heuristic on 10 other validation scenes, and its last
    was worse; with snapshots the shipped one is chosen afterwards on more validation scenes,
    ``scripts/validate_agents.py``, and shipped with ``curiosity train ship DIR --which STEP``)."""
    checkpoint_every: int = 20_000
    """Env steps between checkpoints (ours: a full replay's checkpoint takes ≈ 12 s to write, 2 %
    of the ≈ 10 minutes these steps take; a Ctrl-C also checkpoints)."""
    log_every: int = 1_000
    """Env steps between lines of the metrics log (ours)."""

    def __post_init__(self) -> None:
        def check(cond: bool, msg: str) -> None:
            if not cond:
                raise ValueError(f"TrainConfig.{msg}")

        check(self.platform in PLATFORMS, f"platform must be one of {sorted(PLATFORMS)}, got {self.platform!r}")
        check(self.env in ENVS, f"env must be one of {ENVS}, got {self.env!r}")
        check(self.eval_score in EVAL_SCORES, f"eval_score must be one of {EVAL_SCORES}, got {self.eval_score!r}")
        check(self.demonstrator in DEMONSTRATORS, f"demonstrator must be one of {DEMONSTRATORS}, got {self.demonstrator!r}")
        check(self.demonstrator in ("heuristic", "priced") or self.env == "curiosity",
              f"demonstrator {self.demonstrator!r} looks ahead on the CuriosityEnv: it needs env='curiosity'")
        check(isinstance(self.demo_orbit_steps, int) and self.demo_orbit_steps >= 0,
              f"demo_orbit_steps must be a non-negative integer (0: the platform's), got {self.demo_orbit_steps!r}")
        check(isinstance(self.teacher_max_stays, int) and self.teacher_max_stays >= 0,
              f"teacher_max_stays must be a non-negative integer, got {self.teacher_max_stays!r}")
        check(math.isfinite(self.handover_s) and self.handover_s >= 0,
              f"handover_s must be finite and non-negative, got {self.handover_s}")
        check(self.demo_loss in DEMO_LOSSES, f"demo_loss must be one of {DEMO_LOSSES}, got {self.demo_loss!r}")
        check(self.network in NETWORKS, f"network must be one of {sorted(NETWORKS)}, got {self.network!r}")
        check(0.0 <= self.w_n <= 1.0, f"w_n must lie in [0, 1], got {self.w_n}")
        if self.wn_range is not None:
            lo, hi = self.wn_range
            check(0.0 <= lo <= hi <= 1.0, f"wn_range must be LO <= HI within [0, 1], got {self.wn_range}")
        for name in ("n_actors", "phase_steps", "batch_size", "train_len", "n_step", "target_period",
                     "replay_capacity", "learn_start", "learner_threads", "steps", "eval_every",
                     "eval_scenes", "checkpoint_every", "log_every", "n_train_scenes", "max_episode_steps"):
            value = getattr(self, name)
            check(isinstance(value, int) and value >= 1, f"{name} must be a positive integer, got {value!r}")
        for name in ("actor_procs", "updates_per_phase", "burn_in", "eps_anneal_steps", "demo_anneal_steps"):
            value = getattr(self, name)
            check(isinstance(value, int) and value >= 0, f"{name} must be a non-negative integer, got {value!r}")
        check(self.actor_procs <= self.n_actors, f"actor_procs ({self.actor_procs}) cannot exceed n_actors ({self.n_actors})")
        for name in ("eps_base", "eps_start", "demo_fraction", "demo_fraction_final", "gamma", "priority_exponent",
                     "importance_exponent", "priority_eta"):
            value = getattr(self, name)
            check(0.0 <= value <= 1.0, f"{name} must lie in [0, 1], got {value}")
        for name in ("lr", "adam_eps", "max_grad_norm", "huber_delta", "eval_seconds"):
            value = getattr(self, name)
            check(math.isfinite(value) and value > 0, f"{name} must be positive, got {value}")
        for name in ("eps_alpha", "margin", "margin_weight", "discount_time_s"):
            value = getattr(self, name)
            check(math.isfinite(value) and value >= 0, f"{name} must be non-negative, got {value}")
        check(self.learn_start >= self.batch_size, f"learn_start ({self.learn_start}) must be at least batch_size "
              f"({self.batch_size})")
        check(self.replay_capacity >= self.learn_start, f"replay_capacity ({self.replay_capacity}) must be at least "
              f"learn_start ({self.learn_start})")

    # -- derived ----------------------------------------------------------------------------------
    @property
    def seq_len(self) -> int:
        """Stored steps per sequence: burn-in, trained part, and the n steps its targets look ahead."""
        return self.burn_in + self.train_len + self.n_step

    @property
    def agent_config(self) -> AgentConfig:
        return network_config(self.network, wn_input=self.wn_range is not None, prev_action_input=self.prev_action,
                              track_input=self.track_input, mask_idle_stay=self.mask_idle_stay)

    def actor_eps(self, actor: int, env_steps: int) -> float:
        """Actor ``actor``'s ε after ``env_steps`` env steps (Ape-X's spread, linearly annealed from
        ``eps_start``)."""
        n = self.n_actors
        final = self.eps_base ** (1.0 + self.eps_alpha * actor / (n - 1)) if n > 1 else self.eps_base
        if self.eps_anneal_steps == 0:
            return final
        frac = min(1.0, env_steps / self.eps_anneal_steps)
        return self.eps_start + frac * (final - self.eps_start)

    def demo_prob(self, env_steps: int) -> float:
        """Chance that an episode begun after ``env_steps`` env steps is a demonstration."""
        if self.demo_anneal_steps == 0:
            return self.demo_fraction_final
        frac = min(1.0, env_steps / self.demo_anneal_steps)
        return self.demo_fraction + frac * (self.demo_fraction_final - self.demo_fraction)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @staticmethod
    def from_dict(d: dict) -> "TrainConfig":
        d = dict(d)
        if d.get("wn_range") is not None:
            d["wn_range"] = tuple(float(v) for v in d["wn_range"])
        return TrainConfig(**d)
