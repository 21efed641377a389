"""The privileged teacher: a lookahead over exact copies of the env (sim only: it reads true AP).

``TeacherPolicy(env)`` decides each step by trying the actions on the episode as it stands
(:meth:`policy.env.CuriosityEnv.snapshot`, step, :meth:`~policy.env.CuriosityEnv.restore`) and
taking the one with the best **true AP gain per second**, ``ΔAP / t_i`` (the env's AP: all 180
views in evaluation mode). It is a ceiling to hold agents against (Tables 1–2's "oracle
(privileged, sim only)" rows), and a demonstrator: it reads what no agent can (the AP a round
will reach, where the subject is visible, whether the tracked box is on the subject), so it is
never flown.

**What one decision tries.** Algorithm 1 makes most of the six outcomes equal, so a decision
simulates at most two training rounds (each a round and an AP pass, ≈ 30 ms here) and reads the
rest exactly (``tests/policy/test_teacher.py`` checks every shortcut against stepping the action):

* a request on a view that shows the subject: stepped (a round on the operator's box);
* while tracking, stay and the four moves all run *the same round* (on the tracked box of the
  current view, with the same replay draw), so one stepped stay gives their common ΔAP; a move's
  ``t_i`` is the time model's ``max(t_move, t_train)`` and where its tracker lands is the tracker
  probed on the arrival view (copied and put back);
* not tracking, stay and moves train nothing: ΔAP = 0 exactly, and they are stepped (cheap:
  no round, no AP pass) for their time and arrival.

**The rule** (chosen on validation scenes, docs/AGENTS.md "the privileged teacher"):

1. the best positive ``ΔAP / t_i`` of a single step;
2. when no single step gains and AP is at or below P_0: the best **training chain**, a request
   followed by up to ``horizon − 1`` training steps, cut where its AP gain per second since
   the decision is highest, then played step by step (the env is exact, so the chain brings
   what it was seen to bring). The trainee's first rounds lower AP before it rises (about ten
   rounds with the learning rate's warm-up), a valley no one-step lookahead crosses: on a
   validation scene whose first request loses AP, the one-step teacher never trained at all;
3. else an action that loses nothing (ΔAP = 0: a move without a round), else the smallest loss;
4. ties (the moves' common ΔAP; on platform B a tracked move costs as long as a stay,
   ``max(t_move, 2.5 s) = 2.5 s``) go to the move that keeps a true track (the tracked box on
   the arrival view overlaps the subject's, IoU ≥ ``true_track_iou``), then to the view visited
   least this episode, then to the shorter step: no left/right swaps, no stays in place while a
   move is as good; a chain goes on by the same tie rule (on A a stay, on B a move);
5. a request on a view with nothing to annotate is never taken (it costs the click, trains
   nothing and ends the track).

The issue's first one-step lookahead took the first best ratio in action order: with equal
ratios it stayed or swapped left and right, and asked on views without the subject; its 3- and
5-step lookaheads with the heuristic as continuation fell into loops. Chains here are tried
only in the valley (``chain_below_p0``): tried whenever no single step gained, request-and-stay
chains kept the drone on one or two views, picking the rounds whose noise happened to raise AP,
and lost to the one-step rule on validation.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from flight.timing import BACKWARD, FORWARD, LEFT, REQUEST, RIGHT, STAY, step_time_s
from policy.state import position_vector

MOVES = (LEFT, RIGHT, FORWARD, BACKWARD)


@dataclass(frozen=True)
class TeacherConfig:
    """The teacher's rule (module docstring); values ours, chosen on validation scenes."""

    true_track_iou: float = 0.5
    """A tracked box on the arrival view counts as a true track at this IoU with the subject's box."""
    novelty: bool = True
    """Break ties toward the view visited least this episode (False: action order, for comparison)."""
    horizon: int = 12
    """Longest training chain tried when no single step gains (1 = one step only). The trainee's
    first rounds lower AP before it rises (about ten rounds on validation scenes with the learning
    rate's warm-up), a valley no one-step lookahead crosses."""

    chain_from: tuple[int, ...] = (REQUEST,)
    """The first actions of the training chains tried: a request (on a view with the subject)
    and/or a stay (while tracking), each followed by stays."""
    chain_next: str = "cheapest"
    """How a chain goes on after its first step: "stay", or "cheapest" (the shortest training step,
    ties to a true track and then the view visited least: on platform A a stay, on B, where a
    tracked move costs a stay's 2.5 s, a move to a new view)."""
    max_stays: int = 0
    """At most this many stays in a row (0: no cap): a stay beyond it is replaced by the best other
    outcome and a chain is cut there (ours, for a demonstrator an agent can follow: an agent that
    cannot see the true AP gain that made the teacher stay learned to stay everywhere, docs/AGENTS.md;
    on VAL_SEEDS[4:14], 60-s episodes, 1 keeps 2.91× the heuristic's first minute, against 3.11×
    uncapped, with 37 % stays against 66 %)."""
    chain_below_p0: bool = True
    """Try chains only while AP is at or below P_0 (the valley of the first rounds); False: whenever
    no single step gains."""

    def __post_init__(self) -> None:
        if self.chain_next not in ("stay", "cheapest"):
            raise ValueError(f"TeacherConfig.chain_next must be 'stay' or 'cheapest', got {self.chain_next!r}")
        if not set(self.chain_from) <= {REQUEST, STAY}:
            raise ValueError(f"TeacherConfig.chain_from takes request (1) and stay (0), got {self.chain_from!r}")
        if not 0.0 < self.true_track_iou <= 1.0:
            raise ValueError(f"TeacherConfig.true_track_iou must be in (0, 1], got {self.true_track_iou}")
        if isinstance(self.max_stays, bool) or not isinstance(self.max_stays, int) or self.max_stays < 0:
            raise ValueError(f"TeacherConfig.max_stays must be an integer ≥ 0, got {self.max_stays!r}")
        if isinstance(self.horizon, bool) or not isinstance(self.horizon, int) or self.horizon < 1:
            raise ValueError(f"TeacherConfig.horizon must be an integer ≥ 1, got {self.horizon!r}")


@dataclass
class Outcome:
    """What one action would do from the current state."""

    action: int
    gain: float
    """ΔAP of the step (true AP after minus before)."""
    t_s: float
    view: int
    """The view index the step arrives at."""
    true_track: bool
    """After the step the tracker is on the subject (IoU ≥ ``true_track_iou``)."""


def iou(a, b) -> float:
    """Intersection over union of two x1, y1, x2, y2 boxes (0 when either is missing or NaN)."""
    if a is None or b is None or not (np.isfinite(a).all() and np.isfinite(b).all()):
        return 0.0
    w = min(a[2], b[2]) - max(a[0], b[0])
    h = min(a[3], b[3]) - max(a[1], b[1])
    if w <= 0 or h <= 0:
        return 0.0
    inter = w * h
    return float(inter / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter))


def arrival(env, action: int) -> tuple[int, int]:
    """The grid point ``(k, j)`` a move from the env's grid point reaches (Algorithm 1's edges)."""
    disk, k, j = env.cfg.disk, env.k, env.j
    if action == LEFT:
        j = (j + 1) % disk.n_angles
    elif action == RIGHT:
        j = (j - 1) % disk.n_angles
    elif action == FORWARD and k > 0:
        k -= 1
    elif action == BACKWARD and k < disk.n_orbits - 1:
        k += 1
    return k, j


def fingerprint(env) -> tuple:
    """What tells that the env is where a plan expects it (steps, rounds, grid point, AP)."""
    return env.steps, env.trainee.rounds, env.view_index, env.ap, env.clicks


class TeacherPolicy:
    """The privileged lookahead on ``env`` (module docstring). ``__call__(obs)`` leaves the env
    exactly as it found it; the caller then steps it. ``last`` is the outcome it chose (what the
    step will bring), ``decision_s`` each decision's wall time. A chain it committed to is played
    on while the env is where the chain expects it; any other step (the caller played another
    action, a reset) makes it decide afresh."""

    def __init__(self, env, cfg: TeacherConfig | None = None):
        if not (hasattr(env, "snapshot") and hasattr(env, "restore")):
            raise ValueError(f"TeacherPolicy needs the CuriosityEnv itself (snapshot/restore), got {type(env).__name__}")
        self.env, self.cfg = env, cfg or TeacherConfig()
        self.decision_s: list[float] = []
        self.reset()

    def reset(self) -> None:
        """A new episode: no view visited yet, no plan."""
        self.visits = np.zeros(self.env.cfg.disk.n_views, np.int64)
        self.last: Outcome | None = None
        self.plan: list[tuple[tuple, Outcome]] = []       # (the env's fingerprint before, the step)
        self.stays = 0                                    # stays in a row just played

    # -- outcomes --------------------------------------------------------------------------------
    def _true_track(self, view: int, box) -> bool:
        env = self.env
        return bool(env.views.visible[view]) and iou(box, env.views.box[view]) >= self.cfg.true_track_iou

    def _step(self, action: int) -> Outcome:
        env = self.env
        ap = env.ap
        _, _, _, _, info = env.step(action)
        return Outcome(action, info["ap"] - ap, info["t_i"], env.view_index, self._true_track(env.view_index, env.track_box))

    def _stepped(self, snap, action: int) -> Outcome:
        out = self._step(action)
        self.env.restore(snap)
        return out

    def _tracked_move(self, action: int, gain: float) -> Outcome:
        """A move while tracking, read without stepping: the stay's round, the time model's t_i,
        the tracker probed on the arrival view."""
        env, disk = self.env, self.env.cfg.disk
        k, j = arrival(env, action)
        view = k * disk.n_angles + j
        t_s = step_time_s(env.timing, action, r_m=disk.radius_m(env.k), dr_m=disk.dr_m,
                          dalpha_deg=disk.dalpha_deg, trained=True)
        saved = env.tracker.snapshot()
        box = env.tracker.update(env.views.rgb[view])
        env.tracker.restore(saved)
        return Outcome(action, gain, t_s, view, self._true_track(view, box))

    def outcomes(self) -> list[Outcome]:
        """Every action worth considering from the env's state (blind requests left out)."""
        env = self.env
        snap = env.snapshot()
        out = []
        if env.views.visible[env.view_index]:
            out.append(self._stepped(snap, REQUEST))
        stay = self._stepped(snap, STAY)
        out.append(stay)
        tracking = env.track_box is not None
        for a in MOVES:
            out.append(self._tracked_move(a, stay.gain) if tracking else self._stepped(snap, a))
        return out

    # -- the rule ----------------------------------------------------------------------------------
    def _key(self, o: Outcome) -> tuple:
        value = o.gain / o.t_s if o.gain > 0 else o.gain
        novelty = -int(self.visits[o.view]) if self.cfg.novelty else 0
        return (o.gain > 0, value, o.true_track, novelty, -o.t_s)

    def choose(self, outcomes: list[Outcome]) -> Outcome:
        return max(outcomes, key=self._key)       # max keeps the first of equal keys: action order

    def chains(self) -> list[tuple[tuple, Outcome]]:
        """The best training chain: a request (on a view with the subject) or a stay (while
        tracking) followed by stays, up to ``horizon`` steps, cut where its AP gain per second
        is highest; [] when no prefix of either gains. Each step comes with the env's
        fingerprint before it."""
        env = self.env
        snap = env.snapshot()
        starts = [a for a in self.cfg.chain_from
                  if (a == REQUEST and env.views.visible[env.view_index]) or (a == STAY and env.track_box is not None)]
        best, best_rate = [], 0.0
        for first in starts:
            steps, gain, t_s, visits, action = [], 0.0, 0.0, self.visits.copy(), first
            while action is not None and len(steps) < self.cfg.horizon:
                before = fingerprint(env)
                o = self._step(action)
                steps.append((before, o))
                visits[o.view] += 1
                action = self._chain_next(visits)
                gain, t_s = gain + o.gain, t_s + o.t_s
                if gain > 0 and gain / t_s > best_rate:
                    best, best_rate = list(steps), gain / t_s
                if env.t_elapsed >= env.cfg.eval_seconds and env.cfg.mode == "eval":
                    break
            env.restore(snap)
        return best

    def _chain_next(self, visits: np.ndarray) -> int | None:
        """A chain's next step (``chain_next``); None when the track is lost (nothing to train on)."""
        env, disk = self.env, self.env.cfg.disk
        if env.track_box is None:
            return None
        if self.cfg.chain_next == "stay":
            return STAY
        here = env.view_index
        t_stay = step_time_s(env.timing, STAY, r_m=disk.radius_m(env.k), dr_m=disk.dr_m,
                             dalpha_deg=disk.dalpha_deg, trained=True)
        steps = [Outcome(STAY, 0.0, t_stay, here, self._true_track(here, env.track_box))]
        steps += [self._tracked_move(a, 0.0) for a in MOVES]
        return max(steps, key=lambda o: (-o.t_s, o.true_track, -int(visits[o.view]))).action

    def decide(self) -> list[tuple[tuple, Outcome]]:
        """The steps to play from here: the best single step when it gains (or the horizon is 1),
        else the best training chain, else the single step that loses least (module docstring)."""
        before = fingerprint(self.env)
        step = self.choose(self.outcomes())
        if step.gain > 0 or self.cfg.horizon == 1 or (self.cfg.chain_below_p0 and self.env.ap > self.env.p0):
            return [(before, step)]
        return self.chains() or [(before, step)]

    def __call__(self, obs: dict) -> int:
        t0 = time.perf_counter()
        env, disk = self.env, self.env.cfg.disk
        here = position_vector(disk.alpha_deg(env.j), disk.radius_m(env.k), disk.r_max_m)
        if not np.array_equal(np.asarray(obs["position"]), here):
            raise ValueError("TeacherPolicy: the observation is not of the teacher's env (its position differs); "
                             "give the teacher the env that is being stepped")
        self.visits[env.view_index] += 1
        if not (self.plan and self.plan[0][0] == fingerprint(env)):
            self.plan = self.decide()
        self.last = self.plan.pop(0)[1]
        if self.last.action == STAY and self.cfg.max_stays and self.stays >= self.cfg.max_stays:
            self.last, self.plan = self.choose([o for o in self.outcomes() if o.action != STAY]), []
        self.stays = self.stays + 1 if self.last.action == STAY else 0
        self.decision_s.append(time.perf_counter() - t0)
        return int(self.last.action)


class HandoverPolicy:
    """The teacher for the first ``seconds`` of an episode's elapsed time, then ``then`` (the
    heuristic, fresh from its reset) for the rest: the demonstrator of ``TrainConfig.demonstrator
    = "handover"``. The teacher leads where it leads, the first minute on platform A, and the
    heuristic keeps the five minutes the teacher alone loses by staying in place (docs/AGENTS.md,
    "The privileged teacher"). Sim only, like the teacher; ``last`` is the teacher's outcome while
    it plays, None after."""

    def __init__(self, env, then, seconds: float = 60.0, cfg: TeacherConfig | None = None):
        if not (np.isfinite(seconds) and seconds >= 0):
            raise ValueError(f"HandoverPolicy: seconds must be finite and non-negative, got {seconds!r}")
        self.env, self.then, self.seconds = env, then, float(seconds)
        self.teacher = TeacherPolicy(env, cfg)
        self.last: Outcome | None = None

    @property
    def decision_s(self) -> list[float]:
        return self.teacher.decision_s

    def reset(self) -> None:
        self.teacher.reset()
        self.then.reset()
        self.last = None

    def __call__(self, obs: dict) -> int:
        if self.env.t_elapsed < self.seconds:
            action = self.teacher(obs)
            self.last = self.teacher.last
            return action
        self.last = None
        return int(self.then(obs))
