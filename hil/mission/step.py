"""One action-step of the mission (DESIGN §4) as plain code: views and a pose in, a command and a record out.

The daemon's tasks (:mod:`hil.mission.daemon`) feed :class:`MissionStepper` and carry out what it
returns; nothing here touches a socket, a clock or a thread, so tests drive it step by step.

    cmd = stepper.decide(view, k, j, operator_online=True)     # detections, state, the policy's action
    ... the daemon carries out cmd (fly, ask, train, wait), timing it on the vehicle clock ...
    rec = stepper.finish(cmd, t_i_s=..., ap=..., annotated=...)  # reward, model time, counters

**What each action becomes** (``Command.kind``):

=========  ==========================================================================================
kind       when, and what the daemon does
=========  ==========================================================================================
train      stay with a tracked box: one training round on the view and that box
idle       stay with nothing tracked: wait the platform's t_idle (= t_train, as the environment)
ask        request with an operator online: send the frame, await a box or "no target" (deadline);
           a box trains one round and (re)starts the tracker on it, "no target" stops tracking
move       left/right/forward/backward to the neighbouring grid point (facing the centre); at the
           same time a training round on the view it leaves if that view was tracked
=========  ==========================================================================================

Two departures from the environment, because a real vehicle cannot do what the game does: a
move blocked at the inner or outer orbit flies nowhere and is carried out as a stay (``note``
says so, and its model time is a stay's); a request with no operator online sends nothing
(DESIGN §4) and is carried out as a stay too. A request that times out still counts as a click
(the operator was asked, as every request in the environment counts), and it leaves the tracker
as it was.

**Time.** ``t_i_s`` is what the daemon measured on the vehicle clock for the command;
``t_model_s`` is :func:`flight.timing.step_time_s` for what was actually done, so their ratio is
the sim-to-flight timing gap that ``curiosity log summary`` tables.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from flight.geometry import DiskConfig
from flight.timing import (ACTION_NAMES, BACKWARD, FORWARD, LEFT, REQUEST, RIGHT, STAY, TimingConfig,
                           step_time_s)
from logs.records import STEP_PARTS
from perception.tracker import Tracker
from policy.reward import RewardConfig, step_reward
from policy.state import draw_state, position_vector


def neighbour(disk: DiskConfig, k: int, j: int, action: int) -> tuple[int, int] | None:
    """The grid point a move reaches from ``(k, j)``; None when the disk's edge blocks it.

    left: α + Δα (j + 1), right: α − Δα (j − 1), both wrapping; forward: r − Δr (k − 1);
    backward: r + Δr (k + 1) (the environment's Algorithm 1 order).
    """
    disk.check_grid(k, j)
    if action == LEFT:
        return k, (j + 1) % disk.n_angles
    if action == RIGHT:
        return k, (j - 1) % disk.n_angles
    if action == FORWARD:
        return (k - 1, j) if k > 0 else None
    if action == BACKWARD:
        return (k + 1, j) if k < disk.n_orbits - 1 else None
    raise ValueError(f"action {action!r} is not a move (2..5: left, right, forward, backward)")


@dataclass(frozen=True)
class Command:
    """What one action-step asks of the daemon."""

    action: int
    """The policy's action (0..5, ``flight.timing.ACTION_NAMES``)."""
    kind: str
    """train, idle, ask or move (module table)."""
    orbit: int
    angle: int
    """The grid point the step starts from."""
    train_box: np.ndarray | None = None
    """The view box a training round runs on during the step (train, move), or None."""
    target: tuple[int, int] | None = None
    """The grid point a move flies to."""
    note: str = ""
    """Why the action was carried out as something else (a blocked move, no operator)."""
    q_values: tuple[float, ...] | None = None

    @property
    def action_name(self) -> str:
        return ACTION_NAMES[self.action]


@dataclass(frozen=True)
class StepRecord:
    """One finished action-step, as ``/policy/step`` logs it."""

    index: int
    action: int
    kind: str
    orbit: int
    angle: int
    t_i_s: float
    t_model_s: float
    t_elapsed_s: float
    trained: bool
    annotated: bool
    ap: float
    p0: float
    clicks: int
    reward: dict
    note: str = ""
    q_values: tuple[float, ...] | None = None
    t_parts_s: dict | None = None
    """Where ``t_i_s`` went (frame_wait, decide, act; vehicle seconds), when the daemon measured it."""


def step_parts(t0: float, t_frame: float, t_decided: float, t_end: float) -> dict:
    """Where a step's t_i (``t_end − t0``, vehicle seconds) went: ``frame_wait`` (the daemon free
    at ``t0`` to the frame it decides on at ``t_frame``), ``decide`` (to ``t_decided``) and ``act``
    (the command, to ``t_end``). Each part is ≥ 0 and they add up to ``max(0, t_end − t0)``: a
    clock read that runs backwards (it should not) counts as no time."""
    marks = [t0]
    for t in (t_frame, t_decided, t_end):
        marks.append(max(marks[-1], t))
    return {name: marks[i + 1] - marks[i] for i, name in enumerate(STEP_PARTS)}


@dataclass
class MissionStepper:
    """The trainee, the tracker and the policy of one mission, one action-step at a time.

    ``trainee`` needs ``detect(view)`` and ``train_round(view, box)`` (``perception.trainee.Trainee``);
    ``policy`` is a callable on the environment's observation (``policy.baselines.make_policy``).
    """

    disk: DiskConfig
    timing: TimingConfig
    reward: RewardConfig
    trainee: object
    policy: object
    tracker: Tracker = field(default_factory=Tracker)
    p0: float = 0.0
    """AP before the first step: the base trainee scored on the scene's views (SITL's ``sim/views``)."""

    def __post_init__(self) -> None:
        self.track_box: np.ndarray | None = None
        self.ap = self.p0
        self.steps = 0
        self.clicks = 0
        self.t_elapsed_s = 0.0
        self.last_detections: tuple[np.ndarray, np.ndarray] = (np.zeros((0, 4), np.float32), np.zeros(0, np.float32))

    # -- before a step -------------------------------------------------------------------------
    def observe(self, view: np.ndarray, k: int, j: int) -> dict:
        """The environment's observation of ``view`` at grid point ``(k, j)`` (detections included)."""
        boxes, scores = self.trainee.detect(view)
        self.last_detections = (boxes, scores)
        state = draw_state(view, self.track_box, boxes, scores)
        position = position_vector(self.disk.alpha_deg(j), self.disk.radius_m(k), self.disk.r_max_m)
        return {"view": state, "position": position}

    def decide(self, view: np.ndarray, k: int, j: int, *, operator_online: bool) -> Command:
        """The policy's action on this view, as a command the daemon can carry out."""
        obs = self.observe(view, k, j)
        action = int(self.policy(obs))
        if not 0 <= action < len(ACTION_NAMES):
            raise ValueError(f"the policy returned {action!r}, not an action 0..5")
        q = getattr(self.policy, "q_values", None)      # the agent's, after its call
        q_values = tuple(float(v) for v in q) if q is not None else None
        box = None if self.track_box is None else self.track_box.copy()
        if action == REQUEST:
            if operator_online:
                return Command(action, "ask", k, j, q_values=q_values)
            return self._stay(action, k, j, box, "no operator online: nothing asked", q_values)
        if action == STAY:
            return self._stay(action, k, j, box, "", q_values)
        target = neighbour(self.disk, k, j, action)
        if target is None:
            return self._stay(action, k, j, box, f"{ACTION_NAMES[action]} blocked at orbit {k}: stays", q_values)
        return Command(action, "move", k, j, train_box=box, target=target, q_values=q_values)

    @staticmethod
    def _stay(action, k, j, box, note, q_values) -> Command:
        return Command(action, "train" if box is not None else "idle", k, j, train_box=box, note=note,
                       q_values=q_values)

    # -- during a step -------------------------------------------------------------------------
    def train(self, view: np.ndarray, box) -> None:
        """One training round (the daemon pads it to t_train on the vehicle clock)."""
        self.trainee.train_round(view, box)

    def answered(self, view: np.ndarray, box_view: np.ndarray | None) -> None:
        """The operator's answer to a request on ``view``: start tracking its box, or stop tracking."""
        if box_view is None:
            self.tracker.reset()
            self.track_box = None
        else:
            self.tracker.init(view, box_view)
            self.track_box = np.asarray(box_view, np.float32).copy()

    def track(self, view: np.ndarray) -> np.ndarray | None:
        """Update the tracker on a newer view; the box, or None once it has given up."""
        if self.track_box is None:
            return None
        box = self.tracker.update(view)
        self.track_box = None if box is None else np.asarray(box, np.float32)
        if box is None:
            self.tracker.reset()
        return self.track_box

    # -- after a step ---------------------------------------------------------------------------
    def model_time_s(self, cmd: Command, *, trained: bool, annotated: bool) -> float:
        """The paper's t_i for what the command actually did."""
        r_m = self.disk.radius_m(cmd.orbit)
        done = cmd.action if cmd.kind in ("ask", "move") else STAY
        return step_time_s(self.timing, done, r_m=r_m, dr_m=self.disk.dr_m, dalpha_deg=self.disk.dalpha_deg,
                           trained=trained, annotated=annotated)

    def finish(self, cmd: Command, *, t_i_s: float, ap: float, trained: bool, annotated: bool = False,
               asked: bool = False, t_parts_s: dict | None = None) -> StepRecord:
        """Account one carried-out command: time, clicks, AP and the reward terms."""
        if not (math.isfinite(t_i_s) and t_i_s >= 0):
            raise ValueError(f"t_i_s must be a finite time >= 0, got {t_i_s!r}")
        ap_prev = self.ap
        self.ap = float(ap)
        self.steps += 1
        self.clicks += int(asked)
        self.t_elapsed_s += t_i_s
        t_model = self.model_time_s(cmd, trained=trained, annotated=annotated or cmd.kind != "ask")
        terms = step_reward(self.reward, action=cmd.action, ap=self.ap, ap_prev=ap_prev, p0=self.p0,
                            t_i_s=t_i_s).as_dict()
        return StepRecord(self.steps - 1, cmd.action, cmd.kind, cmd.orbit, cmd.angle, float(t_i_s), t_model,
                          self.t_elapsed_s, trained, annotated, self.ap, self.p0, self.clicks, terms, cmd.note,
                          cmd.q_values, t_parts_s)
