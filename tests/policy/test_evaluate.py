"""``curiosity evaluate`` (policy.evaluate, policy.evaluate_report): the paper's experiments on a
tiny budget, with untrained tiny agents exported the way ``curiosity train`` exports them."""
from __future__ import annotations

import csv
import json
import math
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
import torch

from hil.cli import main
from perception.trainee import TraineeConfig
from policy.agent import CuriosityNet, network_config
from policy.evaluate import AGENT_FILES, ROWS
from policy.evaluate_report import bootstrap_mean, claims_markdown, p_telapsed_band, paired_ratio
from policy.metrics import Trace, p_telapsed
from policy.train.export import export_agent

SECONDS = "6"


def _agents(folder: Path, skip: tuple[str, ...] = ()) -> Path:
    for i, (key, name) in enumerate(AGENT_FILES.items()):
        if name in skip:
            continue
        torch.manual_seed(i)
        cond = key == "A_cond"
        card = {"platform": key[0], "network": "tiny"}
        card.update({"wn_range": [0.0, 0.6]} if cond else {"w_n": {"A_wn0.3": 0.3, "A_wn0.6": 0.6}.get(key, 0.0)})
        export_agent(folder / name, CuriosityNet(network_config("tiny", wn_input=cond)), card)
    return folder


def _trace(seed, p0, steps):
    tr = Trace(scene_seed=seed, p0=p0)
    for t, ap, a in steps:
        tr.add(t, ap, a, a == 1)
    return tr


def test_p_telapsed_bins_every_step_of_every_trace_by_the_second():
    one = _trace(0, 0.0, [(0.5, 0.1, 1), (0.9, 0.2, 0), (1.2, 0.3, 2)])
    two = _trace(1, 0.0, [(0.7, 0.4, 1), (2.5, 0.5, 3), (9.0, 0.9, 0)])       # 9.0 lies past a 4-s window
    bins = p_telapsed([one, two], 4.0)
    # bin 0 holds 0.1, 0.2 (first trace) and 0.4 (second): their mean, not the mean of the traces' means
    np.testing.assert_allclose(bins[:3], [(0.1 + 0.2 + 0.4) / 3, 0.3, 0.5])
    assert math.isnan(bins[3]) and len(bins) == 4
    mean, lo, hi = p_telapsed_band([one, two], 4.0, n_boot=2000)
    np.testing.assert_array_equal(mean, bins)
    assert lo[1] == pytest.approx(0.3) and hi[1] == pytest.approx(0.3)       # one step in the bin, whatever the draw
    assert lo[0] < bins[0] < hi[0]                                            # resampling the traces moves bin 0


def test_bootstrap_mean_is_seeded_and_leaves_out_nan_scenes():
    values = [0.1, 0.2, math.nan, 0.4, 0.3]
    m, lo, hi = bootstrap_mean(values, 5000)
    assert m == pytest.approx(0.25) and lo < m < hi and 0.1 <= lo and hi <= 0.4
    assert bootstrap_mean(values, 5000) == (m, lo, hi)
    assert bootstrap_mean([0.2, 0.2], 100) == (0.2, 0.2, 0.2)
    assert all(math.isnan(v) for v in bootstrap_mean([math.nan], 100))


def _flag_task(ident, seeds, flag):
    """A pool task (module level, so spawned workers can import it): "quick" returns at once;
    "slow" returns only once the parent has handed "quick"'s result on (the flag file exists)."""
    import time
    if ident == "slow":
        deadline = time.monotonic() + 30.0
        while not Path(flag).exists():
            if time.monotonic() > deadline:
                raise TimeoutError("the quick task's result was not handed on while the slow one ran")
            time.sleep(0.05)
    return {"who": ident}


def test_the_process_pool_hands_on_each_episode_as_it_ends(tmp_path):
    """Each finished episode is written at once (so an interrupted run keeps it, and the progress
    bar moves), not when the last episode of the run ends."""
    from policy.evaluate import _run_pool
    flag = tmp_path / "quick-done"
    got = []

    def done(ident, result):
        got.append(result["who"])
        if ident == "quick":
            flag.touch()
    _run_pool([("slow", (), str(flag)), ("quick", (), str(flag))], 2, done, task=_flag_task)
    assert got == ["quick", "slow"]


def test_paired_ratio_resamples_both_rows_by_the_same_scenes():
    # scenes differ a lot, but the first row is exactly twice the second on each: paired, the
    # ratio is 2 whatever scenes are drawn; unpaired resampling would spread it widely
    den = [0.001, 0.004, 0.010, 0.002, 0.007]
    assert paired_ratio([2 * v for v in den], den, 3000) == pytest.approx((2.0, 2.0, 2.0))
    r, lo, hi = paired_ratio([0.2, 0.1, 0.4, 0.3], [0.1, 0.1, 0.2, 0.2], 4000)
    assert r == pytest.approx(1.0 / 0.6) and lo < r < hi and lo >= 1.0 and hi <= 2.0   # per-scene ratios lie in [1, 2]
    assert paired_ratio([0.2, 0.1, 0.4, 0.3], [0.1, 0.1, 0.2, 0.2], 4000) == (r, lo, hi)            # seeded
    r, _, _ = paired_ratio([math.nan, 0.3, 0.6], [0.1, 0.1, 0.2], 100)        # a NaN scene leaves that row's mean
    assert r == pytest.approx(0.45 / (0.4 / 3))
    assert all(math.isnan(v) for v in paired_ratio([0.1, 0.2], [0.0, 0.0], 100))
    with pytest.raises(ValueError, match="same scenes"):
        paired_ratio([0.1, 0.2], [0.1], 10)
    md = claims_markdown({"agent_A_on_A": {"itb_t_1min": {0: 0.02, 1: 0.04}, "itb_t_5min": {0: 0.004, 1: 0.002}},
                          "random_A": {"itb_t_1min": {0: 0.01, 1: 0.02, 2: 9.0}, "itb_t_5min": {0: 0.002, 1: 0.001, 2: 9.0}}},
                         1000, 2)
    # only the scenes both rows played are compared; the paper's ratio is 8.52e-3 / 3.48e-3
    assert "| Agent A / Random, platform A | 2.00× [2.00, 2.00] | 2.45× | 2.00× [2.00, 2.00] | 1.08× |" in md
    assert "| Agent B / Random, platform B | not run | 1.55× | not run | 1.03× |" in md


def test_the_evaluation_scenes_have_the_papers_obstruction_count():
    from perception.world import generate_scene
    from perception.world.seeds import EVAL_SEEDS
    assert {generate_scene(s).n_obs for s in EVAL_SEEDS[:50]} <= set(range(20, 26))


def _read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _run(args, capsys) -> tuple[int, str, str]:
    rc = main(["evaluate", *args])
    got = capsys.readouterr()
    return rc, got.out, got.err


@pytest.mark.slow
def test_evaluate_five_scenes_writes_tables_figures_traces_and_resumes(tmp_path, capsys):
    agents = _agents(tmp_path / "agents", skip=("agent_A_wn0.6.pt",))
    out = tmp_path / "out"
    rc, stdout, stderr = _run(["--scenes", "5", "--seconds", SECONDS, "--out", str(out), "--agents", str(agents),
                               "--jobs", "2"], capsys)
    assert rc == 0
    assert "not shipped" in stderr and "agent_A_wn0.6.pt" in stderr and "agent_A_wn0.pt" not in stderr
    n_rows = len(ROWS) - 1
    assert f"{n_rows * 5} episodes run, 0 already on disk" in stdout
    for name in ("table1.md", "table2.md", "claims.md", "traces.csv", "p_telapsed.csv", "summary.json", "p_telapsed_A.png",
                 "p_telapsed_B.png", "p_telapsed_wn.png", "actions.png", "itb_tradeoff.png"):
        assert (out / name).stat().st_size > 0, name
    for png in out.glob("*.png"):
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    table1, table2 = (out / "table1.md").read_text(), (out / "table2.md").read_text()
    assert "| Agent A | " in table1 and "2.23e-3" in table1 and "Heuristic w/ B's params" in table1
    assert "| Heuristic stepping inward sooner w/ A's params (ours) | " in table1 and "stepping inward sooner w/ B's" in table1
    assert "| Agent A, w_n = 0.6 | not shipped | 2.04e-3 |" in table2
    assert "| Heuristic priced at w_n = 0.3 (ours) | " in table2 and "| Heuristic priced at w_n = 0.6 (ours) | " in table2
    assert "| Conditioned agent A, w_n = 0.3 (ours) | " in table2 and table2.count("not shipped") == 4
    claims = (out / "claims.md").read_text()
    assert "| Agent A w_n 0.6 / w_n 0 | not run | 8.02× | not run | 0.91× |" in claims     # not shipped
    rows = json.loads((out / "summary.json").read_text())["rows"]
    for label, num, den in (("Agent A / Random, platform A", "agent_A_on_A", "random_A"),
                            ("Agent B / heuristic, platform B (ours)", "agent_B_on_B", "heuristic_B"),
                            ("stepping heuristic / heuristic, platform A", "stepping_A", "heuristic_A")):
        ratio = rows[num]["itb_t_1min"]["mean"] / rows[den]["itb_t_1min"]["mean"]    # the tables' means
        line = next(x for x in claims.splitlines() if x.startswith(f"| {label} | "))
        assert line.split(" | ")[1].startswith(f"{ratio:.2f}× [" if math.isfinite(ratio) else "n/a"), line
    summary = json.loads((out / "summary.json").read_text())
    assert summary["missing_agents"] == ["agent_A_wn0.6.pt"]
    assert summary["rows"]["agent_A_wn0.6_on_A"]["status"] == "not shipped"
    ran = summary["rows"]["heuristic_B"]
    assert ran["status"] == "ran" and ran["episodes"] == 5
    assert ran["itb_t_5min"]["lo"] <= ran["itb_t_5min"]["mean"] <= ran["itb_t_5min"]["hi"]
    assert sum(ran["actions"].values()) == pytest.approx(1.0)

    # every trace as CSV, each episode running to the end of its elapsed time
    steps = _read_csv(out / "traces.csv")
    by_episode = defaultdict(list)
    for s in steps:
        by_episode[(s["row"], int(s["scene_seed"]))].append(s)
    assert len(by_episode) == n_rows * 5
    assert all(float(v[-1]["t_elapsed_s"]) >= float(SECONDS) for v in by_episode.values())
    assert {int(s) for _, s in by_episode} == {0, 1, 2, 3, 4}
    # P_telapsed from the CSV traces by hand: every step's AP into the bin of its elapsed second
    p = _read_csv(out / "p_telapsed.csv")
    for row in ("heuristic_A", "agent_B_on_B", "random_B"):
        sums, counts = defaultdict(float), defaultdict(int)
        for s in steps:
            if s["row"] == row and float(s["t_elapsed_s"]) < float(SECONDS):
                b = int(float(s["t_elapsed_s"]))
                sums[b] += float(s["ap"])
                counts[b] += 1
        for line in p:
            t = int(line["t_s"])
            if counts[t]:
                assert float(line[row]) == pytest.approx(sums[t] / counts[t], abs=1e-12)
            else:
                assert line[row] == ""

    # resumable: a rerun finds every episode on disk; one episode of another configuration is run again
    rc, stdout, _ = _run(["--scenes", "5", "--seconds", SECONDS, "--out", str(out), "--agents", str(agents)], capsys)
    assert rc == 0 and f"0 episodes run, {n_rows * 5} already on disk" in stdout
    assert (out / "table1.md").read_text() == table1
    episode = out / "episodes" / "random_A" / "scene_3.json"
    saved = json.loads(episode.read_text())
    saved["config"]["seconds"] = 5.0
    episode.write_text(json.dumps(saved))
    earlier_trainee = out / "episodes" / "heuristic_B" / "scene_1.json"     # run with another online learner
    saved = json.loads(earlier_trainee.read_text())
    assert saved["config"]["trainee"]["ema_decay"] == TraineeConfig().ema_decay
    saved["config"]["trainee"]["ema_decay"] = 0.0
    earlier_trainee.write_text(json.dumps(saved))
    rc, stdout, _ = _run(["--scenes", "5", "--seconds", SECONDS, "--out", str(out), "--agents", str(agents),
                          "--jobs", "1"], capsys)
    assert rc == 0 and f"2 episodes run, {n_rows * 5 - 2} already on disk" in stdout
    assert json.loads(episode.read_text())["config"]["seconds"] == float(SECONDS)
    assert json.loads(earlier_trainee.read_text())["config"]["trainee"] == TraineeConfig().describe()

    # the same seeds again, from scratch and with one process: the same tables to the last digit
    again = tmp_path / "again"
    rc, _, _ = _run(["--scenes", "5", "--seconds", SECONDS, "--out", str(again), "--agents", str(agents),
                     "--jobs", "1"], capsys)
    assert rc == 0
    assert (again / "table1.md").read_text() == table1 and (again / "table2.md").read_text() == table2
    assert (again / "claims.md").read_text() == claims
    assert (again / "traces.csv").read_text() == (out / "traces.csv").read_text()


def test_a_damaged_agent_is_refused_before_any_episode(tmp_path, capsys):
    agents = tmp_path / "agents"
    agents.mkdir()
    (agents / "agent_B_wn0.pt").write_bytes(b"not a checkpoint")
    rc, _, stderr = _run(["--scenes", "1", "--out", str(tmp_path / "out"), "--agents", str(agents)], capsys)
    assert rc == 2 and "agent_B_wn0.pt" in stderr
    assert not (tmp_path / "out" / "episodes").exists()
    rc, _, stderr = _run(["--rows", "agent_Z", "--out", str(tmp_path / "out")], capsys)
    assert rc == 2 and "unknown row 'agent_Z'" in stderr


@pytest.mark.slow
def test_ray_tasks_give_the_process_pools_traces(tmp_path, capsys):
    import ray  # noqa: F401  (pinned in the test extra: this test must run, not skip)
    agents = _agents(tmp_path / "agents", skip=tuple(n for n in AGENT_FILES.values() if n != "agent_B_wn0.pt"))
    args = ["--scenes", "1", "--seconds", SECONDS, "--agents", str(agents), "--rows", "agent_B_on_A,random_B",
            "--jobs", "2"]
    rc_pool, _, _ = _run([*args, "--out", str(tmp_path / "pool")], capsys)
    rc_ray, stdout, _ = _run([*args, "--out", str(tmp_path / "ray"), "--ray"], capsys)
    assert rc_pool == rc_ray == 0 and "2 episodes run" in stdout and "Ray tasks" in stdout
    for row in ("agent_B_on_A", "random_B"):
        pool = json.loads((tmp_path / "pool" / "episodes" / row / "scene_0.json").read_text())
        by_ray = json.loads((tmp_path / "ray" / "episodes" / row / "scene_0.json").read_text())
        assert by_ray == pool and len(pool["trace"]["ap"]) >= 2
    assert (tmp_path / "ray" / "traces.csv").read_text() == (tmp_path / "pool" / "traces.csv").read_text()


def test_an_agents_stay_cap_comes_from_its_card_and_is_part_of_each_episodes_identity(tmp_path):
    from policy.agent import AgentPolicy
    from policy.evaluate import ROW_BY_KEY, _policy, episode_identity, load_agents
    folder = _agents(tmp_path / "agents")
    card = folder / "agent_A_wn0.json"
    card.write_text(card.read_text().replace('"network"', '"act_max_stays": 5, "network"'))
    agents = load_agents(folder)
    assert agents.max_stays["A"] == 5 and agents.max_stays["B"] == 0
    row = ROW_BY_KEY["agent_A_on_A"]
    args = (row, 3, 6.0, agents.sha256["A"], agents.world_version, agents.trainee_sha256, 0.0)
    capped = episode_identity(*args, agents.max_stays["A"])
    assert capped["agent_max_stays"] == 5 and capped != episode_identity(*args)
    assert "agent_max_stays" not in episode_identity(*args, 0)      # an uncapped agent's episodes keep their identity
    policy = _policy(capped, str(agents.present["A"]), None)
    assert isinstance(policy, AgentPolicy) and policy.max_stays == 5
    assert _policy(episode_identity(*args), str(agents.present["A"]), None).max_stays == 0   # the identity's word
    assert "agent_stay_break" not in capped and _policy(capped, str(agents.present["A"]), None).break_with == "any"
    card.write_text(card.read_text().replace('"network"', '"act_stay_break": "move", "network"'))
    agents = load_agents(folder)
    assert agents.stay_break["A"] == "move" and agents.stay_break["B"] == "any"
    mover = episode_identity(*args, agents.max_stays["A"], agents.stay_break["A"])
    assert mover["agent_stay_break"] == "move" and mover != capped
    assert "agent_stay_break" not in episode_identity(*args, 0, "move")   # no cap: nothing to break
    assert _policy(mover, str(agents.present["A"]), None).break_with == "move"


def test_an_agent_acts_with_its_cards_epsilon_and_the_epsilon_is_part_of_each_episodes_identity(tmp_path):
    from policy.agent import AgentPolicy
    from policy.evaluate import ROW_BY_KEY, _policy, episode_identity, load_agents
    folder = _agents(tmp_path / "agents")
    card = folder / "agent_B_wn0.json"
    card.write_text(card.read_text().replace('"network"', '"act_epsilon": 0.05, "network"'))
    agents = load_agents(folder)
    assert agents.epsilon["B"] == 0.05 and agents.epsilon["A"] == 0.0
    row = ROW_BY_KEY["agent_B_on_B"]
    ident = episode_identity(row, 3, 6.0, agents.sha256["B"], agents.world_version, agents.trainee_sha256,
                             agents.epsilon["B"])
    assert ident["agent_epsilon"] == 0.05
    assert ident != episode_identity(row, 3, 6.0, agents.sha256["B"], agents.world_version, agents.trainee_sha256, 0.0)
    policy = _policy(ident, str(agents.present["B"]), None)
    assert isinstance(policy, AgentPolicy) and policy.epsilon == 0.05
