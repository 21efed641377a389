"""The trained agent as a file: half precision, its card, the w_n-conditioned network run at a
chosen w_n, and ``curiosity rollout`` taking the card's platform."""
from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from policy.agent import AgentPolicy, CuriosityNet, load_agent, network_config, read_card
from policy.train.export import export_agent


def _obs(seed=0):
    g = np.random.default_rng(seed)
    return {"view": g.integers(0, 256, (84, 84, 5), dtype=np.uint8), "position": np.array([0.2, 1.0], np.float32)}


def test_half_precision_file_with_card(tmp_path):
    torch.manual_seed(0)
    net = CuriosityNet(network_config("small")).eval()
    full = export_agent(tmp_path / "full.pt", net, {"platform": "B", "w_n": 0.3, "env_steps": 5})
    half = export_agent(tmp_path / "half.pt", net, {"platform": "B", "w_n": 0.3, "env_steps": 5}, half=True)
    assert half.stat().st_size < 0.6 * full.stat().st_size
    loaded, meta = load_agent(half)
    assert meta == {"platform": "B", "w_n": 0.3, "env_steps": 5}
    assert all(p.dtype == torch.float32 for p in loaded.parameters())
    a, b = AgentPolicy(net), AgentPolicy(loaded)
    a(_obs()), b(_obs())
    np.testing.assert_allclose(a.q_values, b.q_values, atol=2e-2)
    assert read_card(half) == {"platform": "B", "w_n": 0.3, "env_steps": 5}
    (tmp_path / "half.json").write_text("[1, 2]")
    with pytest.raises(ValueError, match=r"half\.json: an agent card must be a JSON object"):
        read_card(half)


def test_conditioned_network_runs_at_the_w_n_it_is_given(tmp_path):
    torch.manual_seed(1)
    net = CuriosityNet(network_config("tiny", wn_input=True)).eval()
    assert net.position_fc.in_features == 3
    with pytest.raises(ValueError, match="takes w_n as an input"):
        net(torch.zeros(1, 1, 84, 84, 5, dtype=torch.uint8), torch.zeros(1, 1, 2))
    q = {}
    for w in (0.0, 0.6):
        policy = AgentPolicy(net, w_n=w)
        policy(_obs())
        q[w] = policy.q_values
    assert not np.allclose(q[0.0], q[0.6])
    path = export_agent(tmp_path / "agent.pt", net, {"platform": "B", "w_n": 0.6, "wn_range": [0.0, 0.6]})
    assert AgentPolicy.from_checkpoint(path).w_n == 0.6                     # the card's w_n by default
    assert AgentPolicy.from_checkpoint(path, w_n=0.3).w_n == 0.3


def test_rollout_takes_the_cards_platform_and_runs_a_conditioned_agent(tmp_path):
    from policy.rollout import RolloutConfig, run_rollout
    torch.manual_seed(2)
    path = export_agent(tmp_path / "agent.pt", CuriosityNet(network_config("tiny", wn_input=True)),
                        {"platform": "B", "wn_range": [0.0, 0.6]})
    summary = run_rollout(RolloutConfig(policy=str(path), platform=None, w_n=0.3, seeds=(0,), seconds=6.0,
                                        out=tmp_path / "out", progress=False))
    assert summary["platform"] == "B" and summary["w_n"] == 0.3 and summary["episodes"] == 1
    trace = json.loads(next((tmp_path / "out").glob("episode_*.json")).read_text())
    assert trace["t_elapsed_s"][-1] >= 6.0


def test_ship_writes_the_runs_best_agent_in_half_precision_with_where_it_came_from(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    torch.manual_seed(3)
    run = tmp_path / "run"
    net = CuriosityNet(network_config("small")).eval()
    export_agent(run / "best.pt", net, {"platform": "A", "w_n": 0.0, "env_steps": 7, "validation": {"w_n=0": {}}})
    exe = str(Path(sys.executable).parent / "curiosity")
    r = subprocess.run([exe, "train", "ship", str(run), "--as", "A_wn0", "--ship-dir", str(tmp_path / "ship")],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    shipped = tmp_path / "ship" / "agent_A_wn0.pt"
    card = read_card(shipped)
    assert card["platform"] == "A" and card["env_steps"] == 7 and card["shipped"]["which"] == "best"
    assert card["shipped"]["from"] == str(run) and card["shipped"]["half"] is True
    # the run's card named no trainee (made before cards did): the defaults at shipping, said so
    assert card["trainee"]["scored_weights"] == "ema(0.85)" and card["trainee"]["replay_size"] == 7
    assert card["demonstrator"] is None and "defaults at shipping" in card["shipped"]["provenance"]
    assert shipped.stat().st_size < 0.6 * (run / "best.pt").stat().st_size       # float16 weights
    a, b = AgentPolicy(net), AgentPolicy.from_checkpoint(shipped)
    a(_obs()), b(_obs())
    np.testing.assert_allclose(a.q_values, b.q_values, atol=2e-2)
    r = subprocess.run([exe, "train", "ship", str(run), "--as", "x", "--which", "agent",
                        "--ship-dir", str(tmp_path / "ship")], capture_output=True, text=True)
    assert r.returncode == 2 and "agent.pt does not exist" in r.stderr
    r = subprocess.run([exe, "train", "ship", str(run)], capture_output=True, text=True)
    assert r.returncode == 2 and "--as A_wn0" in r.stderr


def test_ship_takes_a_snapshot_by_its_env_step_and_names_those_kept(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    from policy.train.export import snapshot_name
    torch.manual_seed(4)
    run = tmp_path / "run"
    for step, seed in ((4000, 0), (8000, 1)):
        torch.manual_seed(seed)
        export_agent(run / f"{snapshot_name(step)}.pt", CuriosityNet(network_config("tiny")).eval(),
                     {"platform": "B", "w_n": 0.0, "env_steps": step, "trainee": {"ema_decay": step / 1e4},
                      "demonstrator": "heuristic"})
    exe = str(Path(sys.executable).parent / "curiosity")
    r = subprocess.run([exe, "train", "ship", str(run), "--as", "B_x", "--which", "8000",
                        "--ship-dir", str(tmp_path / "ship")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "step_0008000.pt" in r.stdout
    card = read_card(tmp_path / "ship" / "agent_B_x.pt")
    assert card["env_steps"] == 8000 and card["shipped"]["which"] == "8000"
    assert card["trainee"] == {"ema_decay": 0.8} and card["demonstrator"] == "heuristic"  # the run's own
    assert "provenance" not in card["shipped"]
    from policy.agent import act_epsilon
    assert act_epsilon(tmp_path / "ship" / "agent_B_x.pt") == 0.0 and card["act_epsilon"] == 0.0
    r = subprocess.run([exe, "train", "ship", str(run), "--as", "B_e", "--which", "4000", "--epsilon", "0.05",
                        "--ship-dir", str(tmp_path / "ship")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    shipped = tmp_path / "ship" / "agent_B_e.pt"
    assert act_epsilon(shipped) == 0.05 and AgentPolicy.from_checkpoint(shipped).epsilon == 0.05
    assert AgentPolicy.from_checkpoint(shipped, epsilon=0.0).epsilon == 0.0
    r = subprocess.run([exe, "train", "ship", str(run), "--as", "B_e", "--which", "4000", "--epsilon", "2",
                        "--ship-dir", str(tmp_path / "ship")], capture_output=True, text=True)
    assert r.returncode == 2 and "epsilon must lie in [0, 1], got 2.0" in r.stderr
    card_file = shipped.with_suffix(".json")
    card_file.write_text(card_file.read_text().replace('"act_epsilon": 0.05', '"act_epsilon": "lots"'))
    with pytest.raises(ValueError, match=r"agent_B_e\.json: act_epsilon must be a number in \[0, 1\], got 'lots'"):
        AgentPolicy.from_checkpoint(shipped)
    r = subprocess.run([exe, "train", "ship", str(run), "--as", "B_x", "--which", "6000",
                        "--ship-dir", str(tmp_path / "ship")], capture_output=True, text=True)
    assert r.returncode == 2 and "keeps snapshots at env steps 4000, 8000" in r.stderr
    r = subprocess.run([exe, "train", "ship", str(run), "--as", "B_x", "--which", "newest",
                        "--ship-dir", str(tmp_path / "ship")], capture_output=True, text=True)
    assert r.returncode == 2 and "a snapshot's env step, got 'newest'" in r.stderr


def test_the_card_names_the_demonstrator_a_run_used():
    from policy.train.config import TrainConfig
    from policy.train.export import provenance
    assert provenance(TrainConfig().to_dict())["demonstrator"] == "heuristic"
    handover = TrainConfig(demonstrator="handover", handover_s=45.0).to_dict()
    assert provenance(handover)["demonstrator"] == "teacher for 45 s, then heuristic"
    capped = TrainConfig(demonstrator="handover", teacher_max_stays=1).to_dict()
    assert provenance(capped)["demonstrator"] == "teacher (at most 1 stay in a row) for 60 s, then heuristic"
    assert provenance({**handover, "demo_fraction": 0.0, "demo_fraction_final": 0.0})["demonstrator"] is None


def test_the_card_names_a_priced_demonstrator():
    from policy.train.config import TrainConfig
    from policy.train.export import provenance
    assert provenance(TrainConfig(demonstrator="priced").to_dict())["demonstrator"] == (
        "heuristic priced at the episode's w_n (asks again after 2 + round(w_n / 0.075) moves)")


def test_the_card_names_a_demonstrator_that_steps_inward_sooner():
    from policy.train.config import TrainConfig
    from policy.train.export import provenance
    assert provenance(TrainConfig(demo_orbit_steps=2).to_dict())["demonstrator"] == (
        "heuristic, a radial step after every 2 orbital steps")
    assert provenance(TrainConfig(demonstrator="priced", demo_orbit_steps=3).to_dict())["demonstrator"].endswith(
        "moves), a radial step after every 3 orbital steps")
    with pytest.raises(ValueError, match="demo_orbit_steps must be a non-negative integer"):
        TrainConfig(demo_orbit_steps=-1)


def test_cap_sets_a_shipped_agents_stay_cap_on_its_card_and_leaves_its_file(tmp_path):
    import hashlib
    import subprocess
    import sys
    from pathlib import Path

    torch.manual_seed(4)
    run = tmp_path / "run"
    export_agent(run / "best.pt", CuriosityNet(network_config("tiny")).eval(), {"platform": "A", "w_n": 0.3})
    exe = str(Path(sys.executable).parent / "curiosity")
    r = subprocess.run([exe, "train", "ship", str(run), "--as", "A_wn0.3", "--max-stays", "4",
                        "--ship-dir", str(tmp_path / "ship")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    shipped = tmp_path / "ship" / "agent_A_wn0.3.pt"
    assert read_card(shipped)["act_max_stays"] == 4 and AgentPolicy.from_checkpoint(shipped).max_stays == 4
    before = hashlib.sha256(shipped.read_bytes()).hexdigest()
    assert AgentPolicy.from_checkpoint(shipped).break_with == "any"
    r = subprocess.run([exe, "train", "cap", str(shipped), "--max-stays", "10", "--break-with", "move"],
                       capture_output=True, text=True)
    assert r.returncode == 0 and "act_max_stays 10, act_stay_break move" in r.stdout, r.stderr
    card = read_card(shipped)
    assert card["act_max_stays"] == 10 and card["act_changes"][-1]["act_max_stays"] == 10
    assert card["act_stay_break"] == "move" and card["act_changes"][-1]["act_stay_break"] == "move"
    policy = AgentPolicy.from_checkpoint(shipped)
    assert (policy.max_stays, policy.break_with) == (10, "move")
    assert hashlib.sha256(shipped.read_bytes()).hexdigest() == before          # the weights are not touched
    for args, said in ((["cap", str(shipped), "--max-stays", "-1"], "integer ≥ 0"),
                       (["cap", str(shipped)], "--max-stays K"),
                       (["cap", str(shipped), "--max-stays", "3", "--break-with", "ask"], "invalid choice"),
                       (["cap", str(tmp_path / "none.pt"), "--max-stays", "3"], "no agent file with its card")):
        r = subprocess.run([exe, "train", *args], capture_output=True, text=True)
        assert r.returncode == 2 and said in r.stderr, (args, r.stderr)
    assert read_card(shipped)["act_max_stays"] == 10                            # a refused change changes nothing
