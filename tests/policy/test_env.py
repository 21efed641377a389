"""CuriosityEnv against Algorithm 1, the time model and the Gymnasium contract.

Real parts throughout: scenes rendered by MuJoCo, the shipped trainee, the OpenCV tracker. Scenes
are cached on disk in a per-session temporary directory. Step times are checked for equality
against the paper's formulas written out here (not against ``flight.timing``), and every training
round is checked for the view it ran on, by replaying it on a second env's trainee.
"""
import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import policy  # noqa: F401  (registers curiosity/Disk-v0)
from flight.geometry import DEFAULT_DISK, DiskConfig
from flight.timing import BACKWARD, FORWARD, LEFT, REQUEST, RIGHT, STAY
from perception.world import seeds
from policy.env import CuriosityEnv, EnvConfig
from policy.reward import RewardConfig
from policy.scenes import SceneSupply

R_MAX = 60.0 * math.cos(math.radians(30.0))       # d·cosθ (paper)
DR = R_MAX / 6                                     # Δr
PLATFORM = {"A": (2.5, 0.305), "B": (10.0, 2.5)}   # s_a, t_train (paper §Experiments)


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    return SceneSupply(84, memory_scenes=8, cache_dir=tmp_path_factory.mktemp("scenes"))


def make(scenes, **kw):
    kw.setdefault("n_train_scenes", 3)
    kw.setdefault("prefetch", False)      # the prefetch worker has its own test below
    return CuriosityEnv(EnvConfig(**kw), scenes=scenes)


def expected_t_i(platform: str, action: int, k: int, trained: bool, annotated: bool = True) -> float:
    """The paper's t_i for an action started on orbit k (0 = innermost)."""
    s_a, t_train = PLATFORM[platform]
    if action == STAY:
        return t_train                                 # with or without a round (our t_idle = t_train)
    if action == REQUEST:
        return 0.9 + t_train if annotated else 0.9
    r = (k + 1) * DR
    t_move = 2 * math.pi * r * (12.0 / 360.0) / s_a if action in (LEFT, RIGHT) else DR / s_a
    return max(t_move, t_train) if trained else t_move


def visible_start(env, seeds_to_try=range(20)):
    """Reset on a training scene where the subject is visible from the start view."""
    for s in seeds_to_try:
        obs, info = env.reset(seed=s)
        if env.views.visible[env.view_index]:
            return obs, info
    pytest.fail("no training scene among 20 shows the subject from the start view")


def test_check_env(scenes):
    check_env(make(scenes), skip_render_check=True)


def test_same_seed_same_trajectory_for_200_steps(scenes):
    a, b = make(scenes), make(scenes)
    actions = np.random.default_rng(7).integers(6, size=200)
    oa, ia = a.reset(seed=11)
    ob, ib = b.reset(seed=11)
    assert ia == ib and np.array_equal(oa["view"], ob["view"])
    for i, act in enumerate(actions):
        oa, ra, ta, tra, ia = a.step(act)
        ob, rb, tb, trb, ib = b.step(act)
        assert np.array_equal(oa["view"], ob["view"]) and np.array_equal(oa["position"], ob["position"])
        assert (ra, ta, tra) == (rb, tb, trb) and ia == ib
        if ta or tra:
            oa, ia = a.reset(seed=100 + i)
            ob, ib = b.reset(seed=100 + i)


def test_different_seeds_give_different_episodes(scenes):
    env = make(scenes)
    firsts = {(env.reset(seed=s)[1]["scene_seed"], tuple(env.reward_views)) for s in range(6)}
    assert len(firsts) > 1


@pytest.mark.parametrize("platform", ["A", "B"])
def test_every_action_costs_exactly_the_papers_t_i(scenes, platform):
    """Untracked and tracked, on several orbits, blocked edge steps included; a round runs on a
    stay or move exactly when a box was tracked before the step."""
    env = make(scenes, platform=platform)
    visible_start(env)
    rng = np.random.default_rng(3)
    seen = set()
    for i in range(120):
        action = REQUEST if i % 9 == 5 else int(rng.choice([STAY, LEFT, RIGHT, FORWARD, BACKWARD]))
        k, tracked, visible = env.k, env.track_box is not None, bool(env.views.visible[env.view_index])
        _, _, _, _, info = env.step(action)
        trained = visible if action == REQUEST else tracked
        assert info["trained"] == trained, (i, action)
        assert info["annotated"] == (action == REQUEST and visible)
        assert info["t_i"] == pytest.approx(expected_t_i(platform, action, k, trained, visible), rel=1e-12, abs=0)
        blocked = (action == FORWARD and k == 0) or (action == BACKWARD and k == 5)
        seen.add((action in (LEFT, RIGHT, FORWARD, BACKWARD), trained, blocked))
    assert {(True, True, False), (True, False, False)} <= seen and any(b for *_, b in seen)


def test_edge_rules(scenes):
    env = make(scenes)
    env.reset(seed=3)
    _, _, _, _, info = env.step(BACKWARD)            # at r_max: does not move, costs a radial step
    assert env.k == 5 and info["t_i"] == pytest.approx(DR / 2.5, rel=1e-12)
    for _ in range(5):
        env.step(FORWARD)
    assert env.k == 0
    _, _, _, _, info = env.step(FORWARD)             # at r_min: does not move
    assert env.k == 0 and info["t_i"] == pytest.approx(DR / 2.5, rel=1e-12)
    obs, *_ = env.step(STAY)
    assert obs["position"][1] == pytest.approx(DEFAULT_DISK.r_min_m / DEFAULT_DISK.r_max_m)
    env.step(RIGHT)
    assert env.j == 29 and env.step(LEFT)[0]["position"][0] == 0.0


def test_request_starts_tracking_on_the_operators_box(scenes):
    env = make(scenes)
    obs, info = visible_start(env)
    here = env.view_index
    assert not info["tracking"] and not obs["view"][..., 3].any()
    obs, _, _, _, info = env.step(REQUEST)
    gt = env.views.box[here]
    assert info["trained"] and info["trained_view"] == here and info["annotated"] and info["clicks"] == 1
    assert info["tracking"] and env.tracker.tracking and np.array_equal(env.track_box, gt)
    x1, y1, x2, y2 = (int(round(float(v))) for v in gt)
    filled = np.zeros((84, 84), bool)
    filled[y1:y2, x1:x2] = True
    assert np.array_equal(obs["view"][..., 3] == 255, filled)   # the state shows the operator's box
    assert info["r_behave"] == -1.0 and env.trainee.rounds == 1


def test_a_move_trains_on_the_view_it_leaves(scenes):
    """Replays the env's rounds by hand on a second env's trainee (same seed, same replay draws):
    the weights after each tracked move equal a round on the view before the move."""
    env, ref = make(scenes), make(scenes)
    visible_start(env)
    visible_start(ref)
    env.step(REQUEST)
    ref.step(REQUEST)
    moved = 0
    for action in (LEFT, FORWARD, RIGHT, LEFT, BACKWARD, LEFT):
        if env.track_box is None:
            break
        here, box, rounds = env.view_index, env.track_box.copy(), env.trainee.rounds
        _, _, _, _, info = env.step(action)
        assert env.view_index != here
        assert info["trained"] and info["trained_view"] == here and env.trainee.rounds == rounds + 1
        ref.trainee.train_round_cached(ref.cache, here, box)     # the same round, replayed by hand
        assert all(np.array_equal(p.numpy(), q.numpy())
                   for p, q in zip(env.trainee.head_state(), ref.trainee.head_state()))
        moved += 1
    assert moved >= 1


def test_a_stay_without_a_box_trains_nothing_and_keeps_ap(scenes):
    env = make(scenes)
    env.reset(seed=0)
    before = env.trainee.head_state()
    _, r, _, _, info = env.step(STAY)
    assert not info["trained"] and info["trained_view"] == -1 and not info["annotated"]
    assert info["ap"] == info["p0"] and info["r_l"] == 0.0
    assert all(np.array_equal(a.numpy(), b.numpy()) for a, b in zip(before, env.trainee.head_state()))


def test_request_with_nothing_to_annotate_costs_the_click_alone(scenes):
    env = make(scenes)
    for s in range(40):
        env.reset(seed=s)
        hidden = np.flatnonzero(~env.views.visible)
        if hidden.size:
            break
    else:
        pytest.skip("no hidden view in 40 training scenes")   # scene content, not missing function
    env.k, env.j = divmod(int(hidden[0]), DEFAULT_DISK.n_angles)
    _, _, _, _, info = env.step(REQUEST)
    assert not info["annotated"] and not info["trained"] and not info["tracking"]
    assert info["t_i"] == pytest.approx(0.9, rel=1e-12) and info["clicks"] == 1


def test_win_terminates_with_reward_one(scenes, monkeypatch):
    env = make(scenes)
    visible_start(env)
    monkeypatch.setattr(env, "_score", lambda: 0.9)   # the AP a round reaches: a win (AP ≥ 0.85)
    _, r, terminated, truncated, info = env.step(REQUEST)
    assert terminated and not truncated and r == 1.0 and info["win"]
    env = make(scenes, max_steps=5)
    env.reset(seed=0)
    flags = [env.step(LEFT)[3] for _ in range(5)]
    assert flags == [False] * 4 + [True]


def test_p0_at_the_win_threshold_redraws_and_a_forced_scene_is_refused(scenes):
    env = make(scenes)
    env.reset(seed=0)
    p0 = env.p0
    strict = make(scenes, reward=RewardConfig(win_ap=p0))          # that draw would start won
    strict.reset(seed=0)
    assert strict.p0 < p0 and strict._reward_draws + strict._scene_redraws >= 2
    hopeless = make(scenes, reward=RewardConfig(win_ap=1e-9))
    with pytest.raises(ValueError, match="P_0 reaches the win threshold"):
        hopeless.reset(seed=0, options={"scene_seed": int(seeds.TRAIN_SEEDS[0])})


def test_the_seed_split_holds_whatever_the_path(scenes):
    train = make(scenes)
    for bad in (int(seeds.EVAL_SEEDS[0]), int(seeds.VAL_SEEDS[0]), int(seeds.PRETRAIN_SEEDS[0])):
        with pytest.raises(ValueError, match="not a training seed"):
            train.reset(seed=0, options={"scene_seed": bad})
    ev = make(scenes, mode="eval", eval_seeds=(0, 1, 2))
    with pytest.raises(ValueError, match="not an evaluation seed"):
        ev.reset(seed=0, options={"scene_seed": int(seeds.TRAIN_SEEDS[0])})
    with pytest.raises(ValueError, match="not an evaluation seed"):
        make(scenes, mode="eval", eval_seeds=(int(seeds.TRAIN_SEEDS[0]),))


def test_eval_mode_reset_is_deterministic_under_a_seed(scenes):
    a = make(scenes, mode="eval", eval_seeds=(0, 1, 2))
    b = make(scenes, mode="eval", eval_seeds=(0, 1, 2))
    for _ in range(2):                      # an episode counter must not move the scene
        a.reset(seed=1)
    oa, ia = a.reset(seed=1)
    ob, ib = b.reset(seed=1)
    assert ia["scene_seed"] == ib["scene_seed"] == 1 and ia == ib and np.array_equal(oa["view"], ob["view"])
    assert [a.reset()[1]["scene_seed"] for _ in range(3)] == [2, 0, 1]   # no seed: the next scene
    assert a.reset(seed=5)[1]["scene_seed"] == 2                         # 5 % 3


def test_eval_mode_ends_on_elapsed_time(scenes):
    env = make(scenes, mode="eval", eval_seconds=20.0, eval_seeds=(int(seeds.EVAL_SEEDS[0]),))
    env.reset(seed=0)
    assert len(env.reward_views) == 180
    total, done = 0.0, False
    while not done:
        k = env.k
        _, _, terminated, done, info = env.step(LEFT)
        total += expected_t_i("A", LEFT, k, info["trained"])
        assert not terminated and info["t_elapsed"] == pytest.approx(total, rel=1e-12)
    assert info["t_elapsed"] >= 20.0 and info["t_elapsed"] - info["t_i"] < 20.0


def test_invalid_actions_and_configs(scenes):
    env = make(scenes)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action 6"):
        env.step(6)
    for kw, name in [(dict(platform="C"), "platform"), (dict(mode="fly"), "mode"), (dict(t_click_s=0), "t_click_s"),
                     (dict(n_reward_views=0), "n_reward_views"), (dict(eval_seconds=-1), "eval_seconds"),
                     (dict(disk=DiskConfig(d_m=80.0)), "disk")]:
        with pytest.raises(ValueError, match=name):
            EnvConfig(**kw)
    with pytest.raises(ValueError, match="not an evaluation seed"):
        CuriosityEnv(EnvConfig(mode="eval", eval_seeds=(-5,)), scenes=scenes)
    with pytest.raises(ValueError, match="eval_seeds is empty"):
        CuriosityEnv(EnvConfig(mode="eval", eval_seeds=()), scenes=scenes)


def test_a_step_sets_the_thread_counts_once_and_restores_them(scenes):
    # the env's trainee computes on one BLAS thread; a step makes several compute calls (a
    # round, an AP pass, a detection) and sets and restores the counts once for all of them
    import threadpoolctl
    import torch
    env = make(scenes)
    blas = env.trainee.thread_limits._blas
    assert blas and env.trainee.cfg.blas_threads == 1
    before = [lib.get_num_threads() for lib in blas], torch.get_num_threads()
    calls = []
    try:
        for lib in threadpoolctl.ThreadpoolController().lib_controllers:
            if lib.user_api == "blas":
                lib.set_num_threads(2)
        torch.set_num_threads(2)
        for lib in blas:                  # count this env's calls (the instance attribute shadows the method)
            lib.set_num_threads = (lambda n, _set=lib.set_num_threads: (calls.append(n), _set(n))[1])
        _, info = visible_start(env)
        trained = 0
        for action in [REQUEST] + [STAY] * 5 + [LEFT] * 5:
            calls.clear()
            _, _, _, _, info = env.step(action)
            trained += info["trained"]
            assert calls == [1] * len(blas) + [2] * len(blas), calls    # set once for the step, restored once
            assert torch.get_num_threads() == 2 and all(lib.get_num_threads() == 2 for lib in blas)
        assert trained >= 6                                # the steps ran rounds and AP passes
    finally:
        for lib in blas:
            del lib.set_num_threads
        for lib, n in zip(blas, before[0]):
            lib.set_num_threads(n)
        torch.set_num_threads(before[1])


def test_prefetched_scenes_give_the_same_episodes(scenes, tmp_path):
    """The worker's scenes (rendered into a fresh cache there) equal the ones made in process."""
    fresh = SceneSupply(84, memory_scenes=2, cache_dir=tmp_path)
    a = CuriosityEnv(EnvConfig(n_train_scenes=6, memory_scenes=2, max_steps=8, prefetch=True), scenes=fresh)
    b = make(scenes, n_train_scenes=6, memory_scenes=2, max_steps=8)
    try:
        for episode in range(5):
            oa, ia = a.reset(seed=4) if episode == 0 else a.reset()
            ob, ib = b.reset(seed=4) if episode == 0 else b.reset()
            assert ia == ib and np.array_equal(oa["view"], ob["view"])
            for act in (REQUEST, LEFT, STAY, FORWARD):
                oa, ra, *_, ia = a.step(act)
                ob, rb, *_, ib = b.step(act)
                assert ra == rb and ia == ib and np.array_equal(oa["view"], ob["view"])
        assert a._prefetch.stats["taken"] >= 2 and not a._prefetch.errors
    finally:
        a.close()
    assert a._prefetch._proc is None


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_vector_envs_run(mode):
    kwargs = {"vector_kwargs": {"context": "spawn"}} if mode == "async" else {}
    envs = gym.make_vec("curiosity/Disk-v0", num_envs=2, vectorization_mode=mode, n_train_scenes=2,
                        prefetch=False, **kwargs)
    try:
        obs, info = envs.reset(seed=0)
        assert obs["view"].shape == (2, 84, 84, 5)
        for _ in range(5):
            obs, r, term, trunc, info = envs.step(np.array([REQUEST, LEFT]))
        assert r.shape == (2,) and np.isfinite(r).all() and list(info["clicks"]) == [5, 0]
    finally:
        envs.close()
