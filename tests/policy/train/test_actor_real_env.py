"""An actor on the real CuriosityEnv, checkpointed in the middle of an episode and restored on a
fresh env (one without the scene prefetcher), plays on exactly as the original does, into the
next episode (the restore replays the episode's actions; episodes are cut at 40 steps here);
and the w_n-conditioned actor's reward is the env's step at the episode's own w_n."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from flight.timing import REQUEST, STAY
from policy.env import CuriosityEnv, EnvConfig
from policy.reward import RewardConfig, step_reward
from policy.train.actors import Actor
from policy.train.config import TrainConfig


def _cfg(**kw):
    return TrainConfig(**{"network": "tiny", "n_train_scenes": 1, "max_episode_steps": 40, "n_actors": 1, "burn_in": 4, "train_len": 8,
                          "n_step": 3, "batch_size": 1, "learn_start": 1, "replay_capacity": 4, **kw})


def _play(actor, n):
    seqs, episodes = [], []
    for _ in range(n):
        s, e = actor.step(eps=0.5, demo_prob=0.5)
        seqs += s
        episodes += [e] if e else []
    return seqs, episodes


def test_actor_resumes_mid_episode_on_the_real_env():
    cfg = _cfg(wn_range=(0.0, 0.6))
    original = Actor(cfg, 0)                                                # with its scene prefetcher
    restored = Actor(cfg, 0, env=CuriosityEnv(EnvConfig(n_train_scenes=1, max_steps=40, prefetch=False)))
    try:
        _play(original, 30)
        while original.ep is None:                                          # just ended: into the next one
            _play(original, 1)
        state = original.state_dict()
        assert state["ep"] is not None and len(state["ep"]["actions"]) > 0   # in the middle of an episode
        restored.load_state_dict(state)
        restored.net.load_state_dict(original.net.state_dict())            # the phase's parameters
        np.testing.assert_array_equal(restored.obs["view"], original.obs["view"])
        a, b = _play(original, 40), _play(restored, 40)
        assert len(a[0]) == len(b[0]) > 0
        for x, y in zip(a[0], b[0]):
            for name in x:
                np.testing.assert_array_equal(x[name], y[name], err_msg=name)
        assert a[1] == b[1] and len(a[1]) >= 1                               # a new episode began after
        assert original.rng.bit_generator.state == restored.rng.bit_generator.state
    finally:
        original.close()
        restored.close()


def test_conditioned_reward_is_the_step_at_the_episodes_w_n():
    env = SimpleNamespace(cfg=EnvConfig(reward=RewardConfig(w_n=0.0)), prefetcher=None)
    actor = Actor(_cfg(wn_range=(0.0, 0.6)), 0, env=env)
    actor.ep = {"wn": 0.6, "prev_ap": 0.20}
    info = {"ap": 0.25, "p0": 0.1, "t_i": 1.205}
    for action in (REQUEST, STAY):
        want = step_reward(RewardConfig(w_n=0.6), action=action, ap=0.25, ap_prev=0.20, p0=0.1, t_i_s=1.205).total
        assert actor._reward(action, reward=-99.0, info=info) == pytest.approx(want)
    fixed = Actor(_cfg(), 0, env=env)
    assert fixed._reward(REQUEST, reward=-0.5, info=info) == -0.5           # a fixed-w_n agent: the env's own


def test_the_actor_hands_each_steps_mission_time_to_the_builder():
    actor = Actor(_cfg(discount_time_s=1.0), 0, env=CuriosityEnv(EnvConfig(n_train_scenes=1, max_steps=40, prefetch=False)))
    try:
        times = []
        real_step = actor.env.step

        def step(action):
            out = real_step(action)
            times.append(out[4]["t_i"])
            return out

        actor.env.step = step
        _play(actor, 5)
        entries = actor.builder._entries
        assert len(entries) == len(times) == 5 and all(t > 0 for t in times)
        assert [e["t"] for e in entries] == times
    finally:
        actor.close()


def test_a_masked_actor_never_idles_and_records_where_the_stay_was_allowed():
    import torch

    from flight.timing import STAY
    from policy.agent import stay_allowed

    actor = Actor(_cfg(mask_idle_stay=True), 0, env=CuriosityEnv(EnvConfig(n_train_scenes=1, max_steps=40, prefetch=False)))
    try:
        with torch.no_grad():                                # the stay is always its favourite
            actor.net.advantage.weight.zero_()
            actor.net.advantage.bias.copy_(torch.tensor([1.0, 0.5, 0.0, -0.1, -0.2, -0.3]))
        chosen, real_add = [], actor.builder.add

        def add(obs, state, action, reward, terminal, t_s=0.0, stay_ok=True):
            chosen.append((action, stay_allowed(obs["view"]), stay_ok))
            return real_add(obs, state, action, reward, terminal, t_s, stay_ok)

        actor.builder.add = add
        for eps in (0.0, 1.0):
            for _ in range(25):
                actor.step(eps=eps, demo_prob=0.0)
        assert len(chosen) == 50 and all(seen == recorded for _, seen, recorded in chosen)   # what the actor saw
        assert not any(a == STAY and not ok for a, ok, _ in chosen)          # no idle stay, greedy or random
        assert any(not ok for _, ok, _ in chosen) and any(a == STAY for a, ok, _ in chosen if ok)
    finally:
        actor.close()


def test_a_handover_actor_demonstrates_the_teachers_first_seconds_and_resumes_exactly():
    """demonstrator "handover": a demonstration episode's first seconds are the privileged
    teacher's (it looks ahead on the actor's own env, which it leaves as it found it), and a
    checkpoint taken in the teacher's part restores on a fresh env, replaying the teacher's choices,
    and plays on as the original does."""
    from policy.teacher import HandoverPolicy
    cfg = _cfg(demonstrator="handover", handover_s=6.0)
    original = Actor(cfg, 0, env=CuriosityEnv(EnvConfig(n_train_scenes=1, max_steps=40, prefetch=False)))
    restored = Actor(cfg, 0, env=CuriosityEnv(EnvConfig(n_train_scenes=1, max_steps=40, prefetch=False)))
    try:
        assert isinstance(original.demonstrator, HandoverPolicy)
        chosen = []
        for _ in range(3):
            elapsed = original.env.t_elapsed if original.ep is not None else 0.0
            original.step(eps=1.0, demo_prob=1.0)
            chosen.append((elapsed, original.demonstrator.last))
        assert all(last is not None for t, last in chosen if t < 6.0) and chosen[0][1] is not None
        assert [last.action for _, last in chosen] == original.ep["actions"][:3]
        assert original.env.t_elapsed < 6.0                                 # still in the teacher's part
        state = original.state_dict()
        restored.load_state_dict(state)
        restored.net.load_state_dict(original.net.state_dict())
        a, b = _play(original, 12), _play(restored, 12)
        for x, y in zip(a[0], b[0]):
            for name in x:
                np.testing.assert_array_equal(x[name], y[name], err_msg=name)
        assert original.ep["actions"] == restored.ep["actions"]
    finally:
        original.close()
        restored.close()
    with pytest.raises(ValueError, match="demonstrator must be one of"):
        _cfg(demonstrator="teacher")
    with pytest.raises(ValueError, match="needs env='curiosity'"):
        _cfg(demonstrator="handover", env="debug")


def test_a_priced_demonstrator_plays_each_episode_at_its_w_n_and_resumes_so():
    """demonstrator "priced": each episode's heuristic asks again after 2 + round(w_n / 0.075)
    moves at that episode's w_n, and an actor restored mid-episode on a fresh env prices its
    demonstrator as the original did (its replay of the demonstrations would not hold otherwise)."""
    from policy.baselines import HeuristicConfig
    cfg = _cfg(demonstrator="priced", wn_range=(0.0, 0.6), max_episode_steps=8)
    original = Actor(cfg, 0, env=CuriosityEnv(EnvConfig(n_train_scenes=1, max_steps=8, prefetch=False)))
    restored = Actor(cfg, 0, env=CuriosityEnv(EnvConfig(n_train_scenes=1, max_steps=8, prefetch=False)))
    try:
        priced = []
        for _ in range(4):                                                  # four episodes
            original.step(eps=0.0, demo_prob=1.0)
            priced.append((original.ep["wn"], original.demonstrator.cfg.refresh_moves))
            while original.ep is not None and len(original.ep["actions"]) < 8:
                original.step(eps=0.0, demo_prob=1.0)
            if original.ep is not None:
                original.step(eps=0.0, demo_prob=1.0)
        assert all(refresh == 2 + round(wn / 0.075) for wn, refresh in priced)
        assert len({refresh for _, refresh in priced}) > 1, priced
        _play(original, 3)
        assert original.ep is not None and original.ep["actions"]
        restored.load_state_dict(original.state_dict())
        assert restored.demonstrator.cfg == HeuristicConfig.priced("A", original.ep["wn"]) == original.demonstrator.cfg
        restored.net.load_state_dict(original.net.state_dict())
        a, b = _play(original, 6), _play(restored, 6)
        assert original.ep is None or original.ep["actions"] == restored.ep["actions"]
        assert a[1] == b[1]
    finally:
        original.close()
        restored.close()


def test_a_demonstrator_that_steps_inward_sooner_keeps_it_when_priced_and_restored():
    """demo_orbit_steps: the demonstrating heuristic takes a radial step after that many orbital
    steps, in a plain and a priced demonstration alike, each episode and after a restore (a
    pricing that rebuilt the platform's settings would put its 4 back)."""
    import dataclasses
    from policy.baselines import HeuristicConfig
    plain = Actor(_cfg(demo_orbit_steps=2), 0, env=CuriosityEnv(EnvConfig(n_train_scenes=1, max_steps=8, prefetch=False)))
    try:
        assert plain.demonstrator.cfg == dataclasses.replace(HeuristicConfig.for_platform("A"), orbit_steps=2)
    finally:
        plain.close()
    cfg = _cfg(demonstrator="priced", demo_orbit_steps=2, wn_range=(0.0, 0.6), max_episode_steps=8)
    original = Actor(cfg, 0, env=CuriosityEnv(EnvConfig(n_train_scenes=1, max_steps=8, prefetch=False)))
    restored = Actor(cfg, 0, env=CuriosityEnv(EnvConfig(n_train_scenes=1, max_steps=8, prefetch=False)))
    try:
        for _ in range(3):
            original.step(eps=0.0, demo_prob=1.0)
            wn = original.ep["wn"]
            assert original.demonstrator.cfg == dataclasses.replace(HeuristicConfig.priced("A", wn), orbit_steps=2)
            while original.ep is not None and len(original.ep["actions"]) < 8:
                original.step(eps=0.0, demo_prob=1.0)
            if original.ep is not None:
                original.step(eps=0.0, demo_prob=1.0)
        _play(original, 3)
        restored.load_state_dict(original.state_dict())
        assert restored.demonstrator.cfg.orbit_steps == 2 == original.demonstrator.cfg.orbit_steps
    finally:
        original.close()
        restored.close()
