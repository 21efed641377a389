"""CuriosityEnv against Algorithm 1, the time model and the Gymnasium contract.

Real parts throughout: scenes rendered by MuJoCo, the shipped trainee, the OpenCV tracker. Scenes
are cached on disk in a per-session temporary directory.
"""
import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import policy  # noqa: F401  (registers curiosity/Disk-v0)
from flight.geometry import DEFAULT_DISK, DiskConfig
from flight.timing import BACKWARD, FORWARD, LEFT, REQUEST, RIGHT, STAY
from policy.env import CuriosityEnv, EnvConfig
from policy.reward import RewardConfig
from policy.scenes import SceneSupply

DR, DA = DEFAULT_DISK.dr_m, DEFAULT_DISK.dalpha_deg


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    return SceneSupply(84, memory_scenes=8, cache_dir=tmp_path_factory.mktemp("scenes"))


def make(scenes, **kw):
    kw.setdefault("n_train_scenes", 3)
    return CuriosityEnv(EnvConfig(**kw), scenes=scenes)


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


def _visible_start(env, scenes):
    """Reset on a training scene where the subject is visible from the start view."""
    for s in range(20):
        obs, info = env.reset(seed=s)
        if env.views.visible[env.view_index]:
            return obs, info
    pytest.fail("no training scene among 20 shows the subject from the start view")


def test_algorithm_1_request_stay_and_moves(scenes):
    env = make(scenes)
    obs, info = _visible_start(env, scenes)
    assert (env.k, env.j) == (5, 0) and not info["tracking"] and not obs["view"][..., 3].any()
    t_train = env.timing.t_train_s
    # A stay with nothing tracked: no training round, the idle time, AP unchanged.
    _, r, _, _, info = env.step(STAY)
    assert not info["trained"] and info["t_i"] == pytest.approx(t_train) and info["ap"] == info["p0"]
    # A request where the subject is visible: t_click + t_train, a training round, tracking starts.
    obs, r, _, _, info = env.step(REQUEST)
    assert info["trained"] and info["annotated"] and info["clicks"] == 1
    assert info["t_i"] == pytest.approx(0.9 + t_train) and info["r_behave"] == -1.0
    assert info["tracking"] == obs["view"][..., 3].any()
    # Moves: left raises α, right lowers it, wrapping at 360°.
    env.step(RIGHT)
    assert env.j == 29 and obs is not None
    _, _, _, _, info = env.step(LEFT)
    assert env.j == 0
    assert info["t_i"] >= 2 * np.pi * DEFAULT_DISK.r_max_m * DA / 360 / 2.5 - 1e-9


def test_edge_rules_cost_a_radial_step(scenes):
    env = make(scenes)
    env.reset(seed=3)
    _, _, _, _, info = env.step(BACKWARD)            # at r_max: does not move
    assert env.k == 5 and info["t_i"] >= DR / 2.5 - 1e-9
    for _ in range(5):
        env.step(FORWARD)
    assert env.k == 0
    _, _, _, _, info = env.step(FORWARD)             # at r_min: does not move
    assert env.k == 0 and info["t_i"] >= DR / 2.5 - 1e-9
    obs, *_ = env.step(STAY)
    assert obs["position"][1] == pytest.approx(DEFAULT_DISK.r_min_m / DEFAULT_DISK.r_max_m)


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
    assert info["t_i"] == pytest.approx(0.9) and info["clicks"] == 1


def test_win_terminates_with_reward_one_and_truncation(scenes):
    env = make(scenes, reward=RewardConfig(win_ap=1e-9))
    env.reset(seed=0)
    _, r, terminated, truncated, info = env.step(STAY)
    assert terminated and not truncated and r == 1.0 and info["win"]
    env = make(scenes, max_steps=5)
    env.reset(seed=0)
    flags = [env.step(LEFT)[3] for _ in range(5)]
    assert flags == [False] * 4 + [True]


def test_eval_mode_ends_on_elapsed_time(scenes):
    from perception.world import seeds
    env = CuriosityEnv(EnvConfig(mode="eval", eval_seconds=20.0, eval_seeds=(int(seeds.EVAL_SEEDS[0]),)), scenes=scenes)
    env.reset(seed=0)
    assert len(env.reward_views) == 180
    t, done = 0.0, False
    while not done:
        _, _, terminated, done, info = env.step(LEFT)
        assert not terminated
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


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_vector_envs_run(mode):
    kwargs = {"vector_kwargs": {"context": "spawn"}} if mode == "async" else {}
    envs = gym.make_vec("curiosity/Disk-v0", num_envs=2, vectorization_mode=mode, n_train_scenes=2, **kwargs)
    try:
        obs, info = envs.reset(seed=0)
        assert obs["view"].shape == (2, 84, 84, 5)
        for _ in range(5):
            obs, r, term, trunc, info = envs.step(np.array([REQUEST, LEFT]))
        assert r.shape == (2,) and np.isfinite(r).all()
    finally:
        envs.close()
