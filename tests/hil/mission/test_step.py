"""hil.mission.step: one action-step as plain code, with the real trainee and tracker on real views.

The policy is scripted (a list of actions): it is the input under test's control, not a part
that could run for real here in its place.
"""
import math

import numpy as np
import pytest

from flight.geometry import DEFAULT_DISK as DISK
from flight.timing import BACKWARD, FORWARD, LEFT, PLATFORMS, REQUEST, RIGHT, STAY, TimingConfig, step_time_s
from hil.mission.step import MissionStepper, neighbour
from perception.trainee import Trainee
from policy.reward import RewardConfig, step_reward
from policy.scenes import SceneSupply
from perception.world.seeds import VAL_SEEDS

SEED = int(VAL_SEEDS[0])


class Scripted:
    def __init__(self, actions):
        self.actions = list(actions)

    def __call__(self, obs):
        assert obs["view"].shape == (84, 84, 5) and obs["position"].shape == (2,)
        return self.actions.pop(0)


@pytest.fixture(scope="module")
def views():
    return SceneSupply(cache_dir=None).get(SEED)


@pytest.fixture(scope="module")
def trainee():
    return Trainee()


def stepper(trainee, actions, platform="A"):
    trainee.reset(seed=0)
    return MissionStepper(DISK, TimingConfig(PLATFORMS[platform]), RewardConfig(), trainee, Scripted(actions), p0=0.2)


def index(k, j):
    return k * DISK.n_angles + j


def visible_view(views):
    i = int(np.flatnonzero(views.visible)[0])
    return i // DISK.n_angles, i % DISK.n_angles, views.rgb[i], views.box[i]


def test_neighbours_wrap_in_angle_and_stop_at_the_orbits():
    assert neighbour(DISK, 3, 0, LEFT) == (3, 1)
    assert neighbour(DISK, 3, 0, RIGHT) == (3, DISK.n_angles - 1)
    assert neighbour(DISK, 3, DISK.n_angles - 1, LEFT) == (3, 0)
    assert neighbour(DISK, 3, 4, FORWARD) == (2, 4)
    assert neighbour(DISK, 3, 4, BACKWARD) == (4, 4)
    assert neighbour(DISK, 0, 4, FORWARD) is None
    assert neighbour(DISK, DISK.n_orbits - 1, 4, BACKWARD) is None
    with pytest.raises(ValueError, match="not a move"):
        neighbour(DISK, 3, 4, STAY)


def test_a_request_asks_only_with_an_operator_online(views, trainee):
    k, j, view, _ = visible_view(views)
    st = stepper(trainee, [REQUEST, REQUEST])
    cmd = st.decide(view, k, j, operator_online=False)
    assert cmd.kind == "idle" and "no operator" in cmd.note and cmd.action == REQUEST
    cmd = st.decide(view, k, j, operator_online=True)
    assert cmd.kind == "ask" and cmd.note == ""


def test_stays_and_moves_train_on_the_tracked_box_and_blocked_moves_stay(views, trainee):
    k, j, view, box = visible_view(views)
    st = stepper(trainee, [STAY, STAY, LEFT, FORWARD, BACKWARD])
    assert st.decide(view, k, j, operator_online=True).kind == "idle"      # nothing tracked yet
    st.answered(view, box)
    assert np.array_equal(st.track_box, box)
    cmd = st.decide(view, k, j, operator_online=True)
    assert cmd.kind == "train" and np.array_equal(cmd.train_box, box)
    cmd = st.decide(view, k, j, operator_online=True)
    assert cmd.kind == "move" and cmd.target == (k, (j + 1) % DISK.n_angles) and np.array_equal(cmd.train_box, box)
    blocked = st.decide(view, 0, j, operator_online=True)
    assert blocked.kind == "train" and blocked.target is None and "blocked" in blocked.note
    outer = st.decide(view, DISK.n_orbits - 1, j, operator_online=True)
    assert outer.kind == "train" and "blocked" in outer.note
    st.answered(view, None)
    assert st.track_box is None


def test_the_state_draws_the_tracked_box_and_the_position(views, trainee):
    k, j, view, box = visible_view(views)
    seen = []
    st = stepper(trainee, [])
    st.policy = lambda obs: seen.append(obs) or STAY
    st.answered(view, box)
    st.decide(view, k, j, operator_online=True)
    obs = seen[0]
    x1, y1, x2, y2 = (int(round(float(v))) for v in box)
    assert (obs["view"][y1:y2, x1:x2, 3] == 255).all() and obs["view"][..., 3].sum() == 255 * (x2 - x1) * (y2 - y1)
    assert np.array_equal(obs["view"][..., :3], view)
    assert obs["position"] == pytest.approx([DISK.alpha_deg(j) / 360.0, DISK.radius_m(k) / DISK.r_max_m])


def test_a_training_round_changes_the_head_and_finish_accounts_the_step(views, trainee):
    k, j, view, box = visible_view(views)
    st = stepper(trainee, [LEFT])
    before = [t.clone() for t in trainee.head_state()]
    st.answered(view, box)
    cmd = st.decide(view, k, j, operator_online=True)
    st.train(view, cmd.train_box)
    assert any(not np.array_equal(a.numpy(), b.numpy()) for a, b in zip(before, trainee.head_state()))
    rec = st.finish(cmd, t_i_s=4.1, ap=0.35, trained=True)
    r = DISK.radius_m(k)
    model = step_time_s(st.timing, LEFT, r_m=r, dr_m=DISK.dr_m, dalpha_deg=DISK.dalpha_deg, trained=True)
    assert rec.t_model_s == pytest.approx(model, rel=1e-12)
    assert rec.t_model_s == pytest.approx(max(r * math.radians(DISK.dalpha_deg) / 2.5, 0.305), rel=1e-12)
    expect = step_reward(st.reward, action=LEFT, ap=0.35, ap_prev=0.2, p0=0.2, t_i_s=4.1).as_dict()
    assert rec.reward == expect and rec.clicks == 0 and rec.t_elapsed_s == 4.1 and rec.index == 0


def test_clicks_count_every_request_asked_and_time_adds_up(views, trainee):
    k, j, view, _ = visible_view(views)
    st = stepper(trainee, [REQUEST, REQUEST, STAY], platform="B")
    ask = st.decide(view, k, j, operator_online=True)
    a = st.finish(ask, t_i_s=3.4, ap=0.3, trained=True, annotated=True, asked=True)
    assert a.t_model_s == pytest.approx(0.9 + 2.5) and a.clicks == 1 and a.annotated
    timeout = st.decide(view, k, j, operator_online=True)
    b = st.finish(timeout, t_i_s=5.0, ap=0.3, trained=False, annotated=False, asked=True)
    assert b.t_model_s == pytest.approx(0.9) and b.clicks == 2
    idle = st.decide(view, k, j, operator_online=True)
    c = st.finish(idle, t_i_s=2.5, ap=0.3, trained=False)
    assert idle.kind == "idle" and c.t_model_s == pytest.approx(2.5) and c.clicks == 2
    assert c.t_elapsed_s == pytest.approx(3.4 + 5.0 + 2.5)
    with pytest.raises(ValueError, match="t_i_s"):
        st.finish(idle, t_i_s=float("nan"), ap=0.3, trained=False)


def test_a_blocked_move_is_timed_as_a_stay(views, trainee):
    k, j, view, box = visible_view(views)
    st = stepper(trainee, [FORWARD])
    st.answered(view, box)
    cmd = st.decide(view, 0, j, operator_online=True)
    rec = st.finish(cmd, t_i_s=0.31, ap=0.2, trained=True)
    assert rec.kind == "train" and rec.action == FORWARD and rec.t_model_s == pytest.approx(0.305)


def test_the_tracker_follows_the_next_view_or_gives_up(views, trainee):
    k, j, view, box = visible_view(views)
    st = stepper(trainee, [])
    st.answered(view, box)
    got = st.track(views.rgb[index(k, (j + 1) % DISK.n_angles)])
    assert got is None or (got.shape == (4,) and np.all(np.isfinite(got)))
    blank = np.zeros_like(view)
    for _ in range(3):
        st.track(blank)
    assert st.track_box is None
    assert st.track(view) is None        # once lost it stays lost until a new box


def test_step_parts_split_t_i_and_add_up_to_it():
    from hil.mission.step import step_parts
    assert step_parts(10.0, 10.25, 10.3, 13.0) == pytest.approx({"frame_wait": 0.25, "decide": 0.05, "act": 2.7})
    assert step_parts(10.0, 10.0, 10.0, 10.0) == {"frame_wait": 0.0, "decide": 0.0, "act": 0.0}
    back = step_parts(10.0, 10.5, 10.4, 11.0)          # a clock read that ran back: no time, nothing lost
    assert min(back.values()) >= 0 and sum(back.values()) == pytest.approx(1.0) and back["decide"] == 0.0

