"""``CuriosityEnv``: the game the curiosity agent learns (paper §Problem Setup, Algorithm 1).

The drone sits on a grid point of the exploration disk (6 orbits × 30 angles) over a generated
scene. At each action-step the agent stays, asks the operator for a box, or moves one grid step;
the trainee trains on the tracked (or annotated) box; the step costs the paper's time ``t_i``.

**Observation** ``Dict(view=Box(0, 255, (84, 84, 5), uint8), position=Box(0, 1, (2,), float32))``:
the RGB view, the tracked/ground-truth box filled with 255, the detections of confidence ≥ 0.3
filled with ``255·c`` (lowest first), and ``[α/360, r/r_max]`` (see :mod:`policy.state`).

**Actions** ``Discrete(6)`` in Algorithm 1's order:

=====  =========  =======================================================================
a      name       effect
=====  =========  =======================================================================
0      stay       a training round on the tracked box, if there is one
1      request    the operator's box for the view (the visible ground truth, or "nothing to
                  annotate"); a training round on it; the tracker starts on it, and the
                  tracked box is the operator's box (see below)
2      left       a training round on the current view if tracked, then α ← α + Δα
3      right      ... then α ← α − Δα (α wraps at 360°)
4      forward    ... then r ← r − Δr if r > r_min (else the drone stays where it is)
5      backward   ... then r ← r + Δr if r < r_max
=====  =========  =======================================================================

A move trains on the view it leaves (``v_i``, the view the box was tracked in), never on the view
it arrives at. After every action but a request the tracker is updated on the new view (Algorithm
1, last line); when it gives up the box is gone. After a request the tracker starts on the
operator's box and that box is ``b_track`` as it is: Algorithm 1's updateTracker on the same view
would only re-locate the box it was just given (our choice: the state then shows what the
operator drew). Episodes start at α = 0, r = r_max, not tracking, with the trainee reset to its
base model.

**Scenes.** Training mode draws from the training pool (:func:`policy.scenes.training_pool`);
evaluation mode takes ``eval_seeds[seed % len(eval_seeds)]`` on ``reset(seed=seed)`` and the next
one in the list on ``reset()`` without a seed, so a seed always gives the same scene.
``options={"scene_seed": s}`` picks a scene directly, but the split is kept whatever the path: a
training env refuses any seed outside ``TRAIN_SEEDS`` and an evaluation env any seed outside
``EVAL_SEEDS`` and ``VAL_SEEDS`` (validation scenes are for tuning).

Training-mode reward views are drawn again until at least one shows the subject (AP is
undefined otherwise) and P_0 is below the win threshold (an episode won before its first step
teaches nothing): after ``MAX_VIEW_DRAWS`` draws the env takes another pool scene, and a forced
``scene_seed`` that cannot be fixed that way is an error.

**Time** ``t_i`` per :mod:`flight.timing` (with ``step_extra_s`` added, zero by default);
``info["t_elapsed"]`` accumulates it.

**Reward** per :mod:`policy.reward`: ``R_T = w_p·R_l + (1 − w_p)·(w_n·R_behave + (1 − w_n)·R_time)``
on the AP over the episode's reward views; ``R_T = 1`` on a win.

**Episode end.** Training mode (``mode="train"``): AP over 30 random views drawn at reset;
*terminated* on a win (AP ≥ 0.85 or AP − P_0 ≥ 0.70); *truncated* after 10,000 steps.
Evaluation mode (``mode="eval"``): AP over all 180 views; no win; *truncated* once the elapsed
time reaches ``eval_seconds`` (300 s, the paper's battery limit; a limit of time, not a state of
the game, hence truncation).

``info`` carries ``ap``, ``p0``, ``t_i``, ``t_elapsed``, ``clicks``, ``tracking``, ``trained``
(a training round ran), ``trained_view`` (the view index ``k·30 + j`` it trained on, −1 when none),
``annotated`` (a request the operator answered with a box; False on every other step), ``orbit``,
``angle``, ``scene_seed`` and the reward terms (``r_l``, ``r_behave``, ``r_time``, ``r_n``,
``reward``, ``win``).

**Lookahead.** ``snapshot()`` copies the episode's mutable state exactly and ``restore(snap)``
puts it back (:mod:`policy.env_snapshot`); the scene's views are shared, never copied.
"""
from __future__ import annotations

import time
from collections import OrderedDict, defaultdict, deque
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from flight.geometry import DiskConfig
from flight.timing import (ACTION_NAMES, BACKWARD, FORWARD, LEFT, PLATFORMS, REQUEST, RIGHT,
                           TimingConfig, step_time_s)
from perception.metrics import average_precision_dense
from perception.tracker import Tracker, TrackerConfig
from perception.trainee import Trainee, TraineeConfig
from policy import env_snapshot
from policy.env_snapshot import EnvSnapshot
from policy.reward import RewardConfig, step_reward
from policy.prefetch import ScenePrefetcher, check_same_inputs
from policy.scenes import SceneSupply, SceneViews, training_pool
from perception.world import seeds as world_seeds
from policy.state import draw_state, position_vector

VIEW_SIZE = 84
"""The agent's view (paper: 84×84, as in DQN)."""
PREFETCH_AHEAD = 2
"""Scenes drawn ahead and handed to the prefetch worker (two: a short episode does not leave the
worker behind)."""
MAX_VIEW_DRAWS = 10
"""Draws of training-mode reward views on one scene before another scene is taken when P_0 already
reaches the win threshold (ours)."""
MAX_SCENE_REDRAWS = 100
"""Pool scenes tried, over an env's life, for a P_0 below the win threshold before giving up (ours:
a guard against a win threshold no scene can start below)."""


@dataclass(frozen=True)
class EnvConfig:
    """Everything that defines the game. Defaults: the paper's platform A, training mode."""

    platform: str = "A"
    """Platform profile, "A" (2.5 m/s, t_train 0.305 s) or "B" (10 m/s, 2.5 s) (paper §Experiments)."""
    t_click_s: float = 0.9
    """t_click: one human annotation (paper: 0.9 s)."""
    t_idle_s: float | None = None
    """A stay without training; None = t_train (our choice; flight.timing explains)."""
    step_extra_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Seconds added to every move's, stay's and request's t_i (in that order): a flight's own
    overhead over the time model, as the flight check measures it (ours, ``hil.flight_gap``;
    zeros, the default, are the paper's model)."""
    reward: RewardConfig = field(default_factory=RewardConfig)
    """w_p, w_n, c_t and the win condition (policy.reward)."""
    mode: str = "train"
    """"train": AP on 30 random views, ends on a win; "eval": AP on all views, ends on time."""
    n_reward_views: int = 30
    """Views the training-mode AP is computed on, drawn once per episode (paper: 30)."""
    max_steps: int = 10_000
    """Training-mode truncation (paper: 10,000 action-steps)."""
    eval_seconds: float = 300.0
    """Evaluation-mode episode length in elapsed time (paper: 5 minutes, the battery)."""
    n_train_scenes: int = 2000
    """Training episodes draw their scene from this many training seeds (policy.scenes)."""
    eval_seeds: tuple[int, ...] | None = None
    """Evaluation-mode scene seeds: ``reset(seed=s)`` plays ``eval_seeds[s % len]``, ``reset()`` the
    next one; None = the paper's 50 evaluation seeds. Validation seeds are accepted too (for
    tuning; never tune on evaluation)."""
    memory_scenes: int = 16
    """Rendered scenes kept in memory (policy.scenes), and as many scenes' trainee caches
    (≈ 15 MB each)."""
    prefetch: bool = True
    """Prepare the next episodes' scenes (views and the trainee's inputs) in a worker process while
    this episode runs (policy.prefetch); False prepares each scene in this process at reset. The
    episodes are the same either way."""
    disk: DiskConfig = field(default_factory=DiskConfig)
    """θ, d, orbits, Δα (flight.geometry)."""
    trainee_config: TraineeConfig = field(default_factory=lambda: TraineeConfig(blas_threads=1))
    """The trainee the agent teaches (perception.trainee): which layers learn online, the learning
    rate, the replay, threads. Ignored when the env is given a ``Trainee`` instance. One BLAS
    thread by default: the scene prefetch worker, or another env, has the other core, and
    OpenBLAS's two threads on a busy core made a training round 5× slower than one thread
    (32.6 against 6.9 ms, measured on this 2-core machine under load)."""

    def __post_init__(self) -> None:
        if self.platform not in PLATFORMS:
            raise ValueError(f"EnvConfig.platform must be one of {sorted(PLATFORMS)}, got {self.platform!r}")
        if self.mode not in ("train", "eval"):
            raise ValueError(f"EnvConfig.mode must be 'train' or 'eval', got {self.mode!r}")
        if not 1 <= self.n_reward_views <= self.disk.n_views:
            raise ValueError(f"EnvConfig.n_reward_views must be in 1..{self.disk.n_views}, got {self.n_reward_views}")
        if self.max_steps < 1:
            raise ValueError(f"EnvConfig.max_steps must be at least 1, got {self.max_steps}")
        if not self.eval_seconds > 0:
            raise ValueError(f"EnvConfig.eval_seconds must be positive, got {self.eval_seconds}")
        self.timing  # validates t_click_s, t_idle_s and step_extra_s
        if not isinstance(self.trainee_config, TraineeConfig):
            raise ValueError(f"EnvConfig.trainee_config must be a TraineeConfig, got "
                             f"{type(self.trainee_config).__name__}")
        if self.disk != DiskConfig():
            raise ValueError("EnvConfig.disk: the scene supply renders the paper's default disk only; "
                             "another disk needs its own rendered views (not supported yet)")

    @property
    def timing(self) -> TimingConfig:
        try:
            extra = tuple(self.step_extra_s)
        except TypeError:
            extra = ()
        if len(extra) != 3:
            raise ValueError(f"EnvConfig.step_extra_s must be 3 numbers (move, stay, request), got {self.step_extra_s!r}")
        return TimingConfig(PLATFORMS[self.platform], t_click_s=self.t_click_s, t_idle_s=self.t_idle_s,
                            move_extra_s=extra[0], stay_extra_s=extra[1], request_extra_s=extra[2])


class CuriosityEnv(gym.Env):
    __doc__ = __doc__
    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(self, config: EnvConfig | None = None, render_mode: str | None = None, *,
                 trainee: Trainee | None = None, scenes: SceneSupply | None = None, **overrides):
        cfg = config or EnvConfig()
        if overrides:
            cfg = EnvConfig(**{**cfg.__dict__, **overrides})
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.cfg, self.render_mode = cfg, render_mode
        self.timing = cfg.timing
        self.observation_space = spaces.Dict({
            "view": spaces.Box(0, 255, (VIEW_SIZE, VIEW_SIZE, 5), np.uint8),
            "position": spaces.Box(0.0, 1.0, (2,), np.float32),
        })
        self.action_space = spaces.Discrete(6)
        self.trainee = trainee or Trainee(cfg.trainee_config)
        self.tracker = Tracker(TrackerConfig())
        self.scenes = scenes or SceneSupply(VIEW_SIZE, memory_scenes=cfg.memory_scenes)
        self._pool = training_pool(cfg.n_train_scenes) if cfg.mode == "train" else None
        self._eval_seeds = self._eval_seed_list() if cfg.mode == "eval" else ()
        self._eval_index = -1
        self._scene_rng: np.random.Generator | None = None
        self._upcoming: deque[int] = deque()     # the next episodes' scenes, drawn ahead
        self._scene_redraws = 0
        self._prefetch = None
        if cfg.prefetch and self.trainee.meta.get("source") != "modules":
            self._prefetch = ScenePrefetcher(VIEW_SIZE, self.scenes.cache_dir, self.scenes.n_obs, self.trainee.cfg)
        self._feature_caches: OrderedDict = OrderedDict()
        self.profile_s: dict[str, float] = defaultdict(float)
        self._state = np.zeros((VIEW_SIZE, VIEW_SIZE, 5), np.uint8)

    def _eval_seed_list(self) -> tuple[int, ...]:
        if self.cfg.eval_seeds is None:
            return tuple(int(s) for s in world_seeds.EVAL_SEEDS[:50])
        if not self.cfg.eval_seeds:
            raise ValueError("EnvConfig.eval_seeds is empty: give at least one evaluation or validation seed")
        for s in self.cfg.eval_seeds:
            self._check_scene_seed(int(s))
        return tuple(int(s) for s in self.cfg.eval_seeds)

    def _check_scene_seed(self, seed: int) -> int:
        """``seed`` if this mode may use it, else ValueError: training never sees an evaluation or
        validation scene, evaluation never a training scene."""
        if self.cfg.mode == "train":
            if seed not in world_seeds.TRAIN_SEEDS:
                raise ValueError(f"scene seed {seed} is not a training seed ({world_seeds.TRAIN_SEEDS}): a training "
                                 f"env never sees evaluation or validation scenes (use mode='eval' for those)")
        elif seed not in world_seeds.EVAL_SEEDS and seed not in world_seeds.VAL_SEEDS:
            raise ValueError(f"scene seed {seed} is not an evaluation seed ({world_seeds.EVAL_SEEDS}) nor a "
                             f"validation seed ({world_seeds.VAL_SEEDS}): an evaluation env never plays a "
                             f"{world_seeds.split_of(seed)} scene")
        return seed

    # -- episode ---------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = options or {}
        t0 = time.perf_counter()
        forced = "scene_seed" in options
        if forced:
            scene_seed = self._check_scene_seed(int(options["scene_seed"]))
            self._upcoming.clear()
        elif self.cfg.mode == "train":
            if seed is not None or self._scene_rng is None:   # the scene sequence follows the seed
                self._scene_rng = np.random.default_rng(int(self.np_random.integers(2**63)))
                self._upcoming.clear()
                if self._prefetch is not None:
                    self._prefetch.drop_all()
            scene_seed = self._draw_scene()
        else:
            self._eval_index = seed % len(self._eval_seeds) if seed is not None else \
                (self._eval_index + 1) % len(self._eval_seeds)
            scene_seed = self._eval_seeds[self._eval_index]
            n = len(self._eval_seeds)
            self._upcoming = deque(self._eval_seeds[(self._eval_index + i) % n] for i in range(1, PREFETCH_AHEAD + 1))
        self._load_scene(scene_seed)
        self.profile_s["scene"] += time.perf_counter() - t0
        if not self.views.visible.any():
            raise ValueError(f"scene {scene_seed}: the subject is visible from no grid point, AP is undefined")

        self.trainee.reset(seed=int(self.np_random.integers(2**31)))
        self.tracker.reset()
        self.k, self.j = self.cfg.disk.n_orbits - 1, 0
        self.track_box = None
        self.steps, self.clicks, self.t_elapsed = 0, 0, 0.0
        self._reward_draws = 0
        if self.cfg.mode == "train":
            while not self._draw_reward_views():     # P_0 already wins on every draw: another scene
                if forced:
                    raise ValueError(f"scene {scene_seed}: P_0 reaches the win threshold "
                                     f"{self.cfg.reward.win_ap} on {MAX_VIEW_DRAWS} draws of reward views; "
                                     f"the episode would be won before its first step")
                self._scene_redraws += 1
                if self._scene_redraws > MAX_SCENE_REDRAWS:
                    raise ValueError(f"P_0 reaches the win threshold {self.cfg.reward.win_ap} on every draw of "
                                     f"{MAX_SCENE_REDRAWS} pool scenes: check RewardConfig.win_ap")
                self._load_scene(self._draw_scene())
        else:
            self._set_reward_views(np.arange(self.cfg.disk.n_views))
        if self._prefetch is not None:
            for upcoming in self._upcoming:
                if upcoming not in self._feature_caches:
                    self._prefetch.request(upcoming)
        info = {"ap": self.ap, "p0": self.p0, "t_elapsed": 0.0, "clicks": 0, "tracking": False,
                "scene_seed": self.scene_seed, "orbit": self.k, "angle": self.j}
        return self._obs(), info

    def _draw_scene(self) -> int:
        """The next training scene, in the scene generator's order: the oldest of those drawn
        ahead (and being prefetched), topped up to ``PREFETCH_AHEAD`` ahead."""
        while len(self._upcoming) < PREFETCH_AHEAD + 1:
            self._upcoming.append(int(self._pool[self._scene_rng.integers(len(self._pool))]))
        return self._upcoming.popleft()

    def _load_scene(self, scene_seed: int) -> None:
        """The scene's views and the trainee's inputs for them: from memory (the last
        ``memory_scenes`` scenes), from the prefetch worker, or prepared here."""
        self.scene_seed = scene_seed
        if scene_seed in self._feature_caches:
            self._feature_caches.move_to_end(scene_seed)
            self.views = self.scenes.get(scene_seed)
        else:
            got = self._prefetch.take(scene_seed) if self._prefetch is not None else None
            if got is not None:
                self.views = SceneViews(scene_seed, got["rgb"], got["box"], got["visible"], got["visible_frac"])
                self.scenes.put(self.views)
                cache = self.trainee.adopt_views(got["inputs"])
                own = self.trainee.prepare_views(self.views.rgb[:1])
                check_same_inputs(own.inputs,
                                  got["inputs"][:1], scene_seed)
            else:
                self.views = self.scenes.get(scene_seed)
                cache = self.trainee.prepare_views(self.views.rgb)
            self._feature_caches[scene_seed] = cache
            while len(self._feature_caches) > self.cfg.memory_scenes:
                self._feature_caches.popitem(last=False)
        self.cache = self._feature_caches[scene_seed]

    def _draw_reward_views(self) -> bool:
        """Draw the training-mode reward views (at least one showing the subject) until P_0 is below
        the win threshold; False after ``MAX_VIEW_DRAWS`` draws that all start at a win."""
        n_views = self.cfg.disk.n_views
        if not self.views.visible.any():
            return False
        for _ in range(MAX_VIEW_DRAWS):
            while True:   # AP needs at least one view with the subject in it
                views = np.sort(self.np_random.choice(n_views, self.cfg.n_reward_views, replace=False))
                if self.views.visible[views].any():
                    break
            self._reward_draws += 1
            self._set_reward_views(views)
            if self.p0 < self.cfg.reward.win_ap:
                return True
        return False

    def _set_reward_views(self, views: np.ndarray) -> None:
        self.reward_views = views
        self._reward_rows = {int(v): i for i, v in enumerate(views)}
        self._reward_cache = self.trainee.subset(self.cache, views, spare=1)
        self._reward_gt = self.views.box[views]
        self.p0 = self.ap = self._score()

    @property
    def view_index(self) -> int:
        return self.k * self.cfg.disk.n_angles + self.j

    def _score(self) -> float:
        """AP over the reward views under the current weights, and the detections that came with it.

        The reward views' inputs are gathered once per episode (``Trainee.subset``, with a spare
        slot that takes the current view when it is not one of them); the detections are kept until the next
        training round changes the weights (a step without a round cannot change AP or
        detections, so nothing is recomputed then)."""
        t0 = time.perf_counter()
        n = len(self.reward_views)
        rows = self._reward_rows.copy()
        if self.view_index not in rows:        # the current view rides along in the spare slot
            self.trainee.copy_view(self._reward_cache, n, self.cache, self.view_index)
            rows[self.view_index] = n
        boxes, scores = self.trainee.detect_dense_cached(self._reward_cache, np.arange(len(rows)))
        self._dets = (rows, boxes, scores)
        ap = average_precision_dense(boxes[:n], scores[:n], self._reward_gt, presorted=True)
        self.profile_s["trainee_ap"] += time.perf_counter() - t0
        return float(ap)

    def _detections(self) -> tuple[np.ndarray, np.ndarray]:
        """The current view's detections (boxes ``[M, 4]``, scores ``[M]``, best first)."""
        rows, boxes, scores = self._dets
        if self.view_index not in rows:        # a step without training moved to a new view
            t0 = time.perf_counter()
            b, s = self.trainee.detect_dense_cached(self.cache, [self.view_index])
            rows[self.view_index] = len(scores)
            self._dets = (rows, boxes, scores) = (rows, np.concatenate([boxes, b]), np.concatenate([scores, s]))
            self.profile_s["trainee_detect"] += time.perf_counter() - t0
        i = rows[self.view_index]
        keep = scores[i] > 0.0
        return boxes[i][keep], scores[i][keep]

    def _train(self, view_index: int, box) -> None:
        t0 = time.perf_counter()
        self.trainee.train_round_cached(self.cache, view_index, box)
        self.profile_s["trainee_train"] += time.perf_counter() - t0

    # -- Algorithm 1, one action-step --------------------------------------------------------------
    def step(self, action):
        if not self.action_space.contains(action):
            raise ValueError(f"action {action!r} is not one of 0..5 ({', '.join(ACTION_NAMES)})")
        with self.trainee.thread_limits:       # one set-and-restore of the thread counts a step
            return self._step(int(action))

    def _step(self, action: int):
        disk = self.cfg.disk
        r_m = disk.radius_m(self.k)
        here = self.view_index
        # what this step trains on (Algorithm 1): the operator's box on a request, else the tracked box
        train_box, start_box, annotated = None, None, False
        if action == REQUEST:
            self.clicks += 1
            annotated = bool(self.views.visible[here])
            if annotated:
                train_box = start_box = self.views.box[here].copy()
        elif self.track_box is not None:      # stay or move: train on the tracked current view
            train_box = self.track_box
        if action == LEFT:
            self.j = (self.j + 1) % disk.n_angles
        elif action == RIGHT:
            self.j = (self.j - 1) % disk.n_angles
        elif action == FORWARD and self.k > 0:
            self.k -= 1
        elif action == BACKWARD and self.k < disk.n_orbits - 1:
            self.k += 1
        trained = train_box is not None
        if trained:                            # on v_i, the view the box belongs to
            self._train(here, train_box)
        if action == REQUEST:                  # startTracker on the operator's box, or nothing to track
            self.track_box = start_box
            if start_box is None:
                self.tracker.reset()
            else:
                self._track_start(here, start_box)
        elif self.track_box is not None:       # updateTracker(v_{i+1}) (Algorithm 1, last line)
            self.track_box = self._track(self.view_index)
        t_i = step_time_s(self.timing, action, r_m=r_m, dr_m=disk.dr_m, dalpha_deg=disk.dalpha_deg,
                          trained=trained, annotated=annotated or action != REQUEST)
        ap_prev = self.ap
        if trained:                            # the weights changed only if a round ran
            self.ap = self._score()
        self.steps += 1
        self.t_elapsed += t_i
        terms = step_reward(self.cfg.reward, action=action, ap=self.ap, ap_prev=ap_prev, p0=self.p0, t_i_s=t_i)
        if self.cfg.mode == "train":
            terminated = terms.win
            truncated = not terminated and self.steps >= self.cfg.max_steps
        else:
            terminated = False
            truncated = self.t_elapsed >= self.cfg.eval_seconds
        info = {"ap": self.ap, "p0": self.p0, "t_i": t_i, "t_elapsed": self.t_elapsed,
                "clicks": self.clicks, "tracking": self.track_box is not None, "trained": trained,
                "trained_view": here if trained else -1, "annotated": annotated, "orbit": self.k, "angle": self.j, "scene_seed": self.scene_seed,
                "action_name": ACTION_NAMES[action], **terms.as_dict()}
        return self._obs(), float(terms.total), terminated, truncated, info

    def _track_start(self, view: int, box) -> None:
        """startTracker on ``view`` with the operator's ``box``."""
        t0 = time.perf_counter()
        self.tracker.init(self.views.rgb[view], box)
        self.profile_s["tracker"] += time.perf_counter() - t0

    def _track(self, new_view: int):
        """updateTracker on ``new_view``: the new tracked box, or None when the tracker gives up."""
        t0 = time.perf_counter()
        box = self.tracker.update(self.views.rgb[new_view])
        self.profile_s["tracker"] += time.perf_counter() - t0
        if box is None:
            self.tracker.reset()
        return box

    def _obs(self) -> dict:
        boxes, scores = self._detections()
        t0 = time.perf_counter()
        draw_state(self.views.rgb[self.view_index], self.track_box, boxes, scores, out=self._state)
        disk = self.cfg.disk
        position = position_vector(disk.alpha_deg(self.j), disk.radius_m(self.k), disk.r_max_m)
        self.profile_s["state"] += time.perf_counter() - t0
        return {"view": self._state.copy(), "position": position}

    # -- lookahead -------------------------------------------------------------------------------
    def snapshot(self) -> EnvSnapshot:
        """An exact copy of this episode's mutable state (trainee, tracker, grid point, counters,
        detections, ``np_random``) holding the scene's views by reference; :mod:`policy.env_snapshot`."""
        return env_snapshot.take(self)

    def restore(self, snap: EnvSnapshot) -> None:
        """Back to ``snap``: the next steps equal those after :meth:`snapshot` bit for bit, also
        after a reset to another episode; a snapshot of another env is refused (ValueError)."""
        env_snapshot.put(self, snap)

    @property
    def prefetcher(self) -> ScenePrefetcher | None:
        """The scene prefetch worker's handle (None with ``prefetch=False``)."""
        return self._prefetch

    def close(self) -> None:
        if self._prefetch is not None:
            self._prefetch.close()
        super().close()

    def render(self):
        if self.render_mode == "rgb_array":
            state = self._state
            out = state[..., :3].copy()
            out[state[..., 3] > 0, 1] = 255              # tracked box tinted green
            det = state[..., 4] > 0
            out[det, 0] = np.maximum(out[det, 0], state[det, 4])   # detections tinted red by confidence
            return out
        return None
