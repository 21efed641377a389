"""The agent network, its checkpoint file and its greedy policy; ``curiosity rollout --policy PATH``."""
from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from policy.agent import (AgentCheckpointError, AgentConfig, AgentPolicy, CuriosityNet, load_agent, save_agent,
                          track_summary)
from policy.baselines import make_policy


def _inputs(b=2, t=5, seed=0):
    g = torch.Generator().manual_seed(seed)
    view = torch.randint(0, 256, (b, t, 84, 84, 5), generator=g, dtype=torch.uint8)
    position = torch.rand((b, t, 2), generator=g)
    return view, position


def _net(seed=0, **cfg):
    torch.manual_seed(seed)
    return CuriosityNet(AgentConfig(**cfg)).eval()


def test_shapes_dueling_and_stepwise_equals_sequence():
    net = _net()
    view, position = _inputs()
    with torch.no_grad():
        q, (h, c) = net(view, position)
        assert q.shape == (2, 5, 6) and h.shape == c.shape == (1, 2, 512)
        # dueling: the mean over actions of Q is the value stream
        feats, _ = net.lstm(torch.zeros(1, 1, 512))
        qq = net.value(feats) + net.advantage(feats) - net.advantage(feats).mean(-1, keepdim=True)
        assert torch.allclose(qq.mean(-1), net.value(feats)[..., 0], atol=1e-6)
        # one step at a time, carrying the state, gives the sequence's Q-values
        state, steps = None, []
        for t in range(5):
            q_t, state = net(view[:, t:t + 1], position[:, t:t + 1], state)
            steps.append(q_t)
        assert torch.allclose(torch.cat(steps, 1), q, atol=1e-5)


def test_checkpoint_round_trip(tmp_path):
    net = _net(1, lstm_hidden=64, fused_fc=(128,))
    path = save_agent(tmp_path / "a" / "agent.pt", net, meta={"steps": 12})
    loaded, meta = load_agent(path)
    assert meta == {"steps": 12} and loaded.cfg == net.cfg
    view, position = _inputs(1, 3)
    with torch.no_grad():
        assert torch.equal(loaded(view, position)[0], net(view, position)[0])


def test_bad_checkpoints_raise_naming_the_file_and_the_problem(tmp_path):
    with pytest.raises(AgentCheckpointError, match=r"nope\.pt: no such file"):
        load_agent(tmp_path / "nope.pt")
    bad = tmp_path / "corrupt.pt"
    bad.write_bytes(b"not a torch file")
    with pytest.raises(AgentCheckpointError, match=r"corrupt\.pt: corrupt or unreadable"):
        load_agent(bad)
    other = tmp_path / "other.pt"
    torch.save({"format": "curiosity-detector", "version": 1}, other)
    with pytest.raises(AgentCheckpointError, match="not a curiosity agent checkpoint"):
        load_agent(other)
    path = save_agent(tmp_path / "agent.pt", _net(lstm_hidden=32))
    payload = torch.load(path, weights_only=True)
    payload["config"]["lstm_hidden"] = 64                     # config and tensors disagree
    torch.save(payload, tmp_path / "mismatch.pt")
    with pytest.raises(AgentCheckpointError, match=r"mismatch\.pt: network\.lstm\.\S+ has shape"):
        load_agent(tmp_path / "mismatch.pt")
    payload = torch.load(path, weights_only=True)
    payload["state_dict"]["value.bias"] = torch.tensor([float("nan")])
    torch.save(payload, tmp_path / "nan.pt")
    with pytest.raises(AgentCheckpointError, match=r"value\.bias holds NaN"):
        load_agent(tmp_path / "nan.pt")
    payload["config"]["conv"] = [[32, 99, 4]]
    torch.save(payload, tmp_path / "cfg.pt")
    with pytest.raises(AgentCheckpointError, match="bad network config"):
        load_agent(tmp_path / "cfg.pt")


def test_bad_config_values_raise():
    with pytest.raises(ValueError, match="positive integer"):
        AgentConfig(lstm_hidden=0)
    with pytest.raises(ValueError, match="shrinks"):
        AgentConfig(conv=((32, 8, 4), (64, 8, 4), (64, 8, 4)))
    with pytest.raises(ValueError, match="prev_action_input must be True or False"):
        AgentConfig(prev_action_input=1)


def test_previous_action_input_enters_the_lstm_and_the_policy_feeds_its_own(tmp_path):
    """With ``prev_action_input`` the network needs the previous action (-1: none, all zeros); it
    changes the Q-values; stepping equals the sequence; a saved agent keeps the input; and the
    policy feeds the action it took at the step before (none after a reset)."""
    net = _net(5, lstm_hidden=32, fused_fc=(64,), prev_action_input=True)
    assert net.lstm.input_size == 64 + 6
    view, position = _inputs(1, 4, seed=6)
    prev = torch.tensor([[-1, 2, 2, 5]])
    with torch.no_grad():
        with pytest.raises(ValueError, match="previous action"):
            net(view, position)
        q, _ = net(view, position, prev_action=prev)
        assert not torch.allclose(q, net(view, position, prev_action=torch.tensor([[-1, 0, 0, 0]]))[0])
        state, steps = None, []
        for t in range(4):
            q_t, state = net(view[:, t:t + 1], position[:, t:t + 1], state, prev_action=prev[:, t:t + 1])
            steps.append(q_t)
        assert torch.allclose(torch.cat(steps, 1), q, atol=1e-5)
        x = net.encode(view[:, :1], position[:, :1], prev_action=torch.tensor([[-1]]))
        assert torch.count_nonzero(x[0, 0, -6:]) == 0                       # "none" is all zeros
    loaded, _ = load_agent(save_agent(tmp_path / "prev.pt", net))
    assert loaded.cfg.prev_action_input
    policy = AgentPolicy(loaded)
    obs = [{"view": view[0, t].numpy(), "position": position[0, t].numpy()} for t in range(4)]
    taken, seen = [], []
    for o in obs:
        taken.append(policy(o))
        seen.append(policy.q_values)
    with torch.no_grad():
        q_fed, _ = net(view, position, prev_action=torch.tensor([[-1, *taken[:-1]]]))
        q_none, _ = net(view, position, prev_action=torch.full((1, 4), -1))
    assert taken == [int(a) for a in q_fed[0].argmax(-1)]
    np.testing.assert_allclose(np.stack(seen), q_fed[0].numpy(), rtol=0, atol=1e-5)
    assert not np.allclose(np.stack(seen)[1:], q_none[0, 1:].numpy(), rtol=0, atol=1e-5)
    policy.reset()
    assert policy.prev_action == -1 and [policy(o) for o in obs] == taken


def test_track_summary_reads_the_tracked_box_as_the_heuristic_does():
    view = torch.zeros(3, 84, 84, 5)
    view[1, 10:20, 30:50, 3] = 1.0                         # a tracked box of 10 × 20 px
    view[1, 12, 40, 4], view[1, 60, 60, 4] = 0.7, 0.9      # a detection on it, a better one off it
    view[2, 0, 0, 3] = 0.5                                 # one tracked pixel, no detection
    np.testing.assert_allclose(track_summary(view).numpy(),
                               [[0, 0, 0], [1, 200 / 84 ** 2, 0.7], [1, 1 / 84 ** 2, 0]], rtol=1e-6)


def test_track_input_enters_the_lstm_and_survives_a_checkpoint(tmp_path):
    """With ``track_input`` the tracked box's summary joins the LSTM's input (the last three
    features); a box drawn into the view changes them; a saved agent keeps the input."""
    net = _net(3, lstm_hidden=32, fused_fc=(64,), track_input=True)
    assert net.lstm.input_size == 64 + 3
    view, position = _inputs(1, 2, seed=4)
    view[..., 3] = 0
    view[0, 1, 40:50, 40:50, 3] = 255
    with torch.no_grad():
        x = net.encode(view, position)
        expected = track_summary(view[0].float() / 255)
        torch.testing.assert_close(x[0, :, -3:], expected)
        assert x[0, 0, -3:].tolist() == [0, 0, 0] and x[0, 1, -3] == 1
    loaded, _ = load_agent(save_agent(tmp_path / "track.pt", net))
    assert loaded.cfg.track_input and not AgentConfig().track_input
    with torch.no_grad():
        torch.testing.assert_close(loaded(view, position)[0], net(view, position)[0])


def test_agent_policy_is_greedy_and_reset_clears_the_state(tmp_path):
    policy = make_policy(str(save_agent(tmp_path / "agent.pt", _net(2))))
    assert isinstance(policy, AgentPolicy)
    view, position = _inputs(1, 3, seed=4)
    obs = [{"view": view[0, t].numpy(), "position": position[0, t].numpy()} for t in range(3)]
    first = [policy(o) for o in obs]
    assert all(a == int(np.argmax(policy.q_values)) for a in first[-1:])
    assert policy.state is not None
    policy.reset()
    assert policy.state is None and policy.q_values is None
    assert [policy(o) for o in obs] == first                  # the same episode again
    with pytest.raises(ValueError, match="unknown policy"):
        make_policy(str(tmp_path / "missing.pt"))


def test_epsilon_greedy_takes_a_uniform_action_at_rate_epsilon_and_repeats_per_episode():
    net = _net(3)
    view, position = _inputs(1, 1, seed=5)
    obs = {"view": view[0, 0].numpy(), "position": position[0, 0].numpy()}
    greedy = AgentPolicy(net)
    best = greedy(obs)
    policy = AgentPolicy(net, epsilon=0.2, seed=7)
    first = [policy(obs) for _ in range(400)]
    share = np.mean([a != best for a in first])
    assert 0.2 * 5 / 6 - 0.06 < share < 0.2 * 5 / 6 + 0.06        # a uniform draw is the greedy one 1 in 6
    assert set(first) - {best}                                       # and others do come
    policy.reset()
    assert [policy(obs) for _ in range(400)] == first                # an episode's draws start again at reset
    assert [AgentPolicy(net, epsilon=0.0)(obs) for _ in range(3)] == [best] * 3
    for bad in (-0.1, 1.5, float("nan")):
        with pytest.raises(ValueError, match="epsilon must lie in"):
            AgentPolicy(net, epsilon=bad)


def test_rollout_cli_runs_an_agent_checkpoint(tmp_path, capsys):
    from hil.cli import main
    path = save_agent(tmp_path / "agent.pt", _net(3))
    rc = main(["rollout", "--policy", str(path), "--scenes", "1", "--seconds", "6",
               "--out", str(tmp_path / "out"), "--json"])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["episodes"] == 1 and summary["policy"] == str(path)
    trace = json.loads(next((tmp_path / "out").glob("episode_*.json")).read_text())
    assert trace["t_elapsed_s"][-1] >= 6.0 and len(trace["action"]) == len(trace["t_elapsed_s"])
    assert main(["rollout", "--policy", str(tmp_path / "nope.pt"), "--scenes", "1"]) == 2


def _stay_loving(mask: bool):
    """A tiny agent whose every Q-value favours the stay (its advantage layer: bias only)."""
    net = _net(mask_idle_stay=mask)
    with torch.no_grad():
        net.advantage.weight.zero_()
        net.advantage.bias.copy_(torch.tensor([1.0, 0.5, 0.0, -0.1, -0.2, -0.3]))
    return net


def test_a_masked_agent_never_stays_without_a_tracked_box(tmp_path):
    from flight.timing import REQUEST, STAY

    no_box = {"view": np.zeros((84, 84, 5), np.uint8), "position": np.array([0.1, 0.5], np.float32)}
    boxed = {"view": no_box["view"].copy(), "position": no_box["position"]}
    boxed["view"][30:40, 30:40, 3] = 255
    plain = AgentPolicy(_stay_loving(False))
    assert plain(no_box) == STAY                             # unmasked it idles: what the runs learned
    masked = AgentPolicy(_stay_loving(True))
    assert masked(no_box) == REQUEST and masked(boxed) == STAY   # the next best without a box; the stay with one
    wild = AgentPolicy(_stay_loving(True), epsilon=1.0, seed=3)
    assert STAY not in {wild(no_box) for _ in range(200)} and STAY in {wild(boxed) for _ in range(200)}
    path = save_agent(tmp_path / "masked.pt", _stay_loving(True))
    assert AgentPolicy.from_checkpoint(path)(no_box) == REQUEST   # the mask travels with the agent's file


def test_a_stay_cap_masks_the_stay_after_k_in_a_row_and_travels_on_the_card(tmp_path):
    from flight.timing import LEFT, REQUEST, STAY
    from policy.agent import act_max_stays

    obs = {"view": np.zeros((84, 84, 5), np.uint8), "position": np.array([0.1, 0.5], np.float32)}
    assert [AgentPolicy(_stay_loving(False))(obs) for _ in range(5)] == [STAY] * 5      # no cap: it idles on
    capped = AgentPolicy(_stay_loving(False), max_stays=3)
    run = [capped(obs) for _ in range(8)]
    assert run == [STAY, STAY, STAY, REQUEST, STAY, STAY, STAY, REQUEST]    # the count starts again after
    capped.reset()
    assert [capped(obs) for _ in range(4)] == run[:4]                       # and at a new episode
    mover = AgentPolicy(_stay_loving(False), max_stays=2, break_with="move")
    assert [mover(obs) for _ in range(6)] == [STAY, STAY, LEFT, STAY, STAY, LEFT]  # the best move, not the request
    wild = AgentPolicy(_stay_loving(False), max_stays=1, break_with="move", epsilon=1.0, seed=4)
    acts = [wild(obs) for _ in range(400)]
    after_stay = {b for a, b in zip(acts, acts[1:]) if a == STAY}
    assert after_stay == {LEFT, LEFT + 1, LEFT + 2, LEFT + 3} and REQUEST in acts   # exploring, still only moves
    with pytest.raises(ValueError, match="break_with"):
        AgentPolicy(_stay_loving(False), max_stays=2, break_with="request")
    path = save_agent(tmp_path / "agent.pt", _stay_loving(False))
    assert act_max_stays(path) == 0 and AgentPolicy.from_checkpoint(path).max_stays == 0
    card = path.with_suffix(".json")                 # save_agent writes no card: the export does
    card.write_text(json.dumps({"act_max_stays": 2}))
    from_card = AgentPolicy.from_checkpoint(path)
    assert [from_card(obs) for _ in range(3)] == [STAY, STAY, REQUEST]
    assert AgentPolicy.from_checkpoint(path, max_stays=0).max_stays == 0     # the caller's word wins
    card.write_text(json.dumps({"act_max_stays": 2, "act_stay_break": "move"}))
    from_card = AgentPolicy.from_checkpoint(path)
    assert [from_card(obs) for _ in range(3)] == [STAY, STAY, LEFT]         # the card's break travels too
    card.write_text(json.dumps({"act_max_stays": 2, "act_stay_break": "ask"}))
    with pytest.raises(ValueError, match="act_stay_break must be one of any, move, got 'ask'"):
        AgentPolicy.from_checkpoint(path)
    card.write_text(json.dumps({"act_max_stays": 2}))
    for bad in (-1, 2.5, True, "3"):
        card.write_text(json.dumps({**json.loads(card.read_text()), "act_max_stays": bad}))
        with pytest.raises(ValueError, match="act_max_stays must be an integer"):
            AgentPolicy.from_checkpoint(path)
        with pytest.raises(ValueError, match="max_stays must be an integer"):
            AgentPolicy(_stay_loving(False), max_stays=bad)


def test_an_agent_acts_on_one_torch_thread_and_gives_the_count_back():
    """Torch's default (a thread per core) made a flown decision wait for a loaded core; the
    forward runs on one thread, and the caller's count is restored after it."""
    net = _stay_loving(False)
    seen = []
    forward = net.forward
    net.forward = lambda *a, **k: (seen.append(torch.get_num_threads()), forward(*a, **k))[1]
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        obs = {"view": np.zeros((84, 84, 5), np.uint8), "position": np.array([0.1, 0.5], np.float32)}
        AgentPolicy(net)(obs)
        assert seen == [1] and torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)

