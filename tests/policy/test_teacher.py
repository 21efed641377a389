"""The privileged teacher (policy.teacher): its shortcuts equal stepping each action, its lookahead
leaves no trace on the episode, its rule, and its wiring into rollouts and the evaluation.

Real parts: scenes rendered by MuJoCo (a per-module temporary cache), the shipped trainee, the
OpenCV tracker; short evaluation-mode episodes on a validation scene.
"""
import numpy as np
import pytest

from flight.timing import BACKWARD, FORWARD, LEFT, REQUEST, RIGHT, STAY
from perception.world import seeds
from policy.baselines import make_policy
from policy.env import CuriosityEnv, EnvConfig
from policy.evaluate import ROW_BY_KEY, episode_identity
from policy.rollout import RolloutConfig, run_episode, run_rollout
from policy.scenes import SceneSupply
from policy.teacher import Outcome, TeacherConfig, TeacherPolicy, iou

VAL = int(seeds.VAL_SEEDS[0])


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    return SceneSupply(84, memory_scenes=4, cache_dir=tmp_path_factory.mktemp("scenes"))


def make(scenes, platform="A", seconds=20.0):
    return CuriosityEnv(EnvConfig(platform=platform, mode="eval", eval_seconds=seconds, eval_seeds=(VAL,),
                                  prefetch=False), scenes=scenes)


def stepped(env, snap, action, teacher) -> tuple:
    """The outcome of really stepping ``action`` from ``snap``, as the teacher reads it."""
    env.restore(snap)
    ap = env.ap
    _, _, _, _, info = env.step(action)
    out = (info["ap"] - ap, info["t_i"], env.view_index, teacher._true_track(env.view_index, env.track_box))
    env.restore(snap)
    return out


@pytest.mark.parametrize("platform", ["A", "B"])
def test_every_outcome_the_teacher_reads_equals_stepping_the_action(scenes, platform):
    env = make(scenes, platform)
    env.reset(seed=0)
    teacher = TeacherPolicy(env)
    rng = np.random.default_rng(3)
    checked = {"tracking": 0, "not tracking": 0, "blind": 0}
    for _ in range(16):
        snap = env.snapshot()
        got = {o.action: o for o in teacher.outcomes()}
        assert env.snapshot().episode["steps"] == snap.episode["steps"]          # left as it was
        visible = bool(env.views.visible[env.view_index])
        assert (REQUEST in got) == visible                                       # a blind request is never tried
        checked["blind"] += not visible
        checked["tracking" if env.track_box is not None else "not tracking"] += 1
        for a, o in got.items():
            assert (o.gain, o.t_s, o.view, o.true_track) == stepped(env, snap, a, teacher), f"action {a}"
        env.step(int(rng.choice([REQUEST, REQUEST, STAY, LEFT, RIGHT, FORWARD, BACKWARD])))
    assert checked["tracking"] and checked["not tracking"], checked


def test_the_lookahead_leaves_no_trace_and_the_chosen_gain_comes_true(scenes):
    taught, replay = make(scenes, seconds=10.0), make(scenes, seconds=10.0)
    teacher = TeacherPolicy(taught)
    trace = run_episode(taught, teacher, VAL)
    # the teacher's actions, played on a second env without any lookahead: the same episode to the bit
    again = run_episode(replay, Replay(trace.action), VAL)
    assert again.ap == trace.ap and again.t_elapsed_s == trace.t_elapsed_s
    assert len(teacher.decision_s) == len(trace.action) and min(teacher.decision_s) > 0
    # each decision's predicted ΔAP is what the step then brought
    env = make(scenes)
    env.reset(seed=0)
    teacher = TeacherPolicy(env)
    obs, gains = env._obs(), set()
    for _ in range(12):
        ap = env.ap
        action = teacher(obs)
        obs, _, _, _, info = env.step(action)
        assert action == teacher.last.action and info["ap"] - ap == teacher.last.gain
        assert info["t_i"] == teacher.last.t_s and env.view_index == teacher.last.view
        gains.add(teacher.last.gain != 0)
    assert True in gains                 # a step that trained was among them


def test_a_training_chain_is_the_best_rate_prefix_of_request_or_stay_then_stays(scenes):
    env = make(scenes)
    env.reset(seed=0)
    teacher = TeacherPolicy(env, TeacherConfig(horizon=6, chain_from=(REQUEST, STAY), chain_next="stay"))
    for action in (REQUEST, LEFT, STAY):          # from a fresh start, a new view, and while tracking
        snap = env.snapshot()
        best = teacher.chains()
        assert env.snapshot().episode["steps"] == snap.episode["steps"]
        want, want_rate = [], 0.0                 # brute force: every prefix of both chains, stepped
        for first in (REQUEST, STAY):
            if (first == REQUEST and not env.views.visible[env.view_index]) or (first == STAY and env.track_box is None):
                continue
            ap0, t, actions = env.ap, 0.0, []
            for a in [first] + [STAY] * 5:
                if a == STAY and env.track_box is None:
                    break
                _, _, _, _, info = env.step(a)
                t, actions = t + info["t_i"], actions + [a]
                if info["ap"] > ap0 and (info["ap"] - ap0) / t > want_rate:
                    want, want_rate = list(actions), (info["ap"] - ap0) / t
            env.restore(snap)
        assert [o.action for _, o in best] == want
        env.step(action)


@pytest.mark.parametrize("platform", ["A", "B"])
def test_a_chain_goes_on_with_the_cheapest_training_step_by_the_tie_rule(scenes, platform):
    env = make(scenes, platform)
    env.reset(seed=0)
    teacher = TeacherPolicy(env)
    assert teacher._chain_next(teacher.visits) is None           # not tracking: nothing to train on
    for _ in range(10):
        env.step(REQUEST if env.views.visible[env.view_index] else LEFT)
        if env.track_box is not None:
            break
    assert env.track_box is not None
    teacher.visits[:] = np.arange(len(teacher.visits)) % 7      # some views visited more than others
    got = teacher._chain_next(teacher.visits)
    if platform == "A":                   # a stay (0.305 s) is shorter than any move
        assert got == STAY
    else:                                 # every tracked step costs 2.5 s: a true track, then the least visited
        moves = [teacher._tracked_move(a, 0.0) for a in (LEFT, RIGHT, FORWARD, BACKWARD)]
        assert all(m.t_s == 2.5 for m in moves)
        stay_true = teacher._true_track(env.view_index, env.track_box)
        cands = [(m.true_track, -teacher.visits[m.view], m.action) for m in moves]
        cands.append((stay_true, -teacher.visits[env.view_index], STAY))
        best = max(cands, key=lambda c: c[:2])
        assert got in [c[2] for c in cands if c[:2] == best[:2]]


def test_a_plan_is_played_while_the_env_follows_it_and_dropped_when_it_does_not(scenes):
    env = make(scenes)
    obs, _ = env.reset(seed=0)
    teacher = TeacherPolicy(env)
    for _ in range(30):                            # until the teacher commits to a chain
        action = teacher(obs)
        if teacher.plan:
            break
        obs, *_ = env.step(action)
    else:
        pytest.skip("no chain in 30 decisions on this scene")   # scene and trainee, not the code
    ahead = teacher.plan[0][1]
    obs, *_ = env.step(action)
    assert teacher(obs) == ahead.action            # played on without deciding again
    other = next(a for a in (LEFT, RIGHT) if a != ahead.action)
    obs, *_ = env.step(other)                      # the caller plays something else
    ap, steps = env.ap, env.steps
    action = teacher(obs)
    assert teacher.plan == [] or teacher.plan[0][0][0] == steps + 1   # decided afresh from here
    _, _, _, _, info = env.step(action)
    assert info["ap"] - ap == teacher.last.gain


class Replay:
    """Plays a list of actions."""

    def __init__(self, actions):
        self.actions = iter(actions)

    def reset(self) -> None:
        pass

    def __call__(self, obs) -> int:
        return next(self.actions)


def _o(action, gain, t_s, view=0, true_track=False):
    return Outcome(action, gain, t_s, view, true_track)


def test_the_rule_gain_per_second_then_chains_then_no_loss_then_true_track_novelty_and_time(scenes):
    env = make(scenes)
    env.reset(seed=0)
    t = TeacherPolicy(env)
    t.visits[:] = 0
    t.visits[[5, 6]] = [3, 1]
    # the best positive gain per second, even against a larger gain over a longer step
    assert t.choose([_o(STAY, 0.01, 0.3), _o(REQUEST, 0.02, 1.2)]).action == STAY
    # nothing gains: a move without a round (no loss) before the smallest loss
    assert t.choose([_o(REQUEST, -0.05, 1.2), _o(STAY, 0.0, 0.3, view=5), _o(LEFT, 0.0, 4.0, view=6)]).action == LEFT
    assert t.choose([_o(REQUEST, -0.05, 1.2), _o(STAY, -0.01, 0.3)]).action == STAY
    # equal gain per second: a true track first, then the view visited least, then the shorter step
    tie = [_o(STAY, 0.01, 2.5, view=5, true_track=True), _o(LEFT, 0.01, 2.5, view=6, true_track=True),
           _o(RIGHT, 0.01, 2.5, view=7, true_track=False)]
    assert t.choose(tie).action == LEFT
    assert t.choose([_o(LEFT, 0.0, 3.0, view=7), _o(FORWARD, 0.0, 2.0, view=8)]).action == FORWARD
    # chains only in the valley (AP at or below P_0) and only when no single step gains
    t.chains = lambda: ["the chain"]
    t.outcomes = lambda: [_o(LEFT, 0.0, 3.0, view=9)]
    ap = env.ap
    try:
        env.ap = env.p0
        assert t.decide() == ["the chain"]
        env.ap = env.p0 + 0.1
        assert [o.action for _, o in t.decide()] == [LEFT]
        env.ap = env.p0
        t.outcomes = lambda: [_o(STAY, 0.001, 0.3)]
        assert [o.action for _, o in t.decide()] == [STAY]
    finally:
        env.ap = ap
    plain = TeacherPolicy(env, TeacherConfig(novelty=False))
    assert plain.choose(tie[:2]).action == STAY          # without novelty: action order
    assert iou(np.array([0, 0, 2, 2.0]), np.array([1, 0, 3, 2.0])) == pytest.approx(1 / 3)
    assert iou(None, np.array([0, 0, 1, 1.0])) == 0.0 and iou(np.array([0, 0, 1, 1.0]), np.full(4, np.nan)) == 0.0


def test_the_teacher_needs_its_own_env(scenes):
    env, other = make(scenes), make(scenes)
    env.reset(seed=0)
    other.reset(seed=0)
    other.step(LEFT)
    with pytest.raises(ValueError, match="not of the teacher's env"):
        TeacherPolicy(env)(other._obs())
    with pytest.raises(ValueError, match="needs the CuriosityEnv itself"):
        TeacherPolicy(object())
    with pytest.raises(ValueError, match=r"make_policy\('oracle', env=env\)"):
        make_policy("oracle")
    with pytest.raises(ValueError, match="true_track_iou"):
        TeacherConfig(true_track_iou=0.0)
    with pytest.raises(ValueError, match="horizon"):
        TeacherConfig(horizon=0)
    assert isinstance(make_policy("oracle", env=env), TeacherPolicy)


def test_rollout_and_evaluation_play_the_oracle(scenes, tmp_path):
    env = make(scenes, seconds=6.0)
    summary = run_rollout(RolloutConfig(policy="oracle", seeds=(VAL,), seconds=6.0, out=tmp_path, progress=False), env)
    assert summary["policy"] == "oracle" and summary["episodes"] == 1 and summary["decision_ms_mean"] > 0
    assert (tmp_path / f"episode_{VAL}.json").is_file()
    for key in ("oracle_A", "oracle_B"):
        row = ROW_BY_KEY[key]
        assert row.policy == "oracle" and row.label.startswith("oracle (privileged, sim only)")
        ident = episode_identity(row, 0, 300.0, None, "w", "t")
        assert len(ident["teacher_sha256"]) == 64         # a changed rule runs the oracle rows again
    assert "teacher_sha256" not in episode_identity(ROW_BY_KEY["heuristic_A"], 0, 300.0, None, "w", "t")
    from hil.flight_check import flyable_rows
    assert "oracle_A" not in flyable_rows() and "heuristic_A" in flyable_rows()     # sim only: never flown



class Recorded:
    """A policy that keeps what it was asked: (elapsed time, observation, its action)."""

    def __init__(self, env, inner):
        self.env, self.inner, self.seen = env, inner, []

    def reset(self) -> None:
        self.inner.reset()

    def __call__(self, obs: dict) -> int:
        action = int(self.inner(obs))
        self.seen.append((self.env.t_elapsed, {k: np.array(v) for k, v in obs.items()}, action))
        return action


def test_the_handover_plays_the_teacher_until_its_time_then_a_fresh_heuristic(scenes):
    """The handover demonstrator (TrainConfig.demonstrator "handover"): every step begun before
    ``seconds`` of elapsed time is the teacher's own choice (as in the same episode played by the
    teacher alone), every later one the heuristic's, which sees nothing before the handover."""
    from policy.teacher import HandoverPolicy
    seconds = 8.0
    env = make(scenes, "A", seconds=20.0)
    alone = run_episode(env, TeacherPolicy(env), VAL)
    then = Recorded(env, make_policy("heuristic", platform="A"))
    got = run_episode(env, HandoverPolicy(env, then, seconds), VAL)
    begun = np.concatenate([[0.0], np.asarray(got.t_elapsed_s)[:-1]])
    n_teacher = int(np.sum(begun < seconds))
    assert 0 < n_teacher < len(got.action)
    assert list(got.action[:n_teacher]) == list(alone.action[:n_teacher])
    assert [t for t, _, _ in then.seen] == list(begun[n_teacher:])
    assert [a for _, _, a in then.seen] == list(got.action[n_teacher:])
    fresh = make_policy("heuristic", platform="A")                          # from its reset, fed only
    assert [int(fresh(obs)) for _, obs, _ in then.seen] == list(got.action[n_teacher:])   # what followed
    with pytest.raises(ValueError, match="seconds"):
        HandoverPolicy(env, then, float("nan"))


def test_a_capped_teacher_never_stays_more_than_its_cap_in_a_row(scenes):
    """TeacherConfig.max_stays: where the teacher alone stays twice in a row, the capped one plays
    the best other outcome instead (and cuts its chain): never two stays in a row at cap 1."""
    env = make(scenes, "A", seconds=20.0)
    runs = lambda acts: max((len(r) for r in "".join("s" if a == STAY else "." for a in acts).split(".")), default=0)
    alone = run_episode(env, TeacherPolicy(env), VAL)
    assert runs(alone.action) >= 2
    capped = run_episode(env, TeacherPolicy(env, TeacherConfig(max_stays=1)), VAL)
    assert runs(capped.action) == 1
    first = next(i for i in range(1, len(alone.action)) if alone.action[i - 1] == alone.action[i] == STAY)
    assert list(capped.action[:first]) == list(alone.action[:first]) and capped.action[first] != STAY
    with pytest.raises(ValueError, match="max_stays"):
        TeacherConfig(max_stays=-1)
