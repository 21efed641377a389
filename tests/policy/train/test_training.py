"""Whole training runs on the debug env (policy.train.debug_env: CuriosityEnv's spaces, one tiny
env where action 4 earns 1 and every other action 0): the agent learns to prefer that action; a
run stopped at a checkpoint and resumed ends exactly where an uninterrupted run does; actors in a
worker process give the same run as actors in this process; the CLI resumes and plots a run."""
from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from policy.train.checkpoint import load_checkpoint
from policy.train.config import TrainConfig
from policy.train.loop import WALL_KEYS, train


def tiny(**kw) -> TrainConfig:
    """A run of seconds: the small network, short sequences, two actors."""
    base = dict(env="debug", network="tiny", n_actors=2, actor_procs=0, phase_steps=10, batch_size=8,
                burn_in=4, train_len=8, n_step=3, learn_start=16, replay_capacity=200, target_period=20, lr=1e-3,
                eps_anneal_steps=300, demo_fraction=0.3, demo_fraction_final=0.3, eval_every=200, eval_scenes=2,
                checkpoint_every=100, log_every=100, steps=400)
    return TrainConfig(**{**base, **kw})


def metrics(run_dir: Path) -> list[dict]:
    lines = (Path(run_dir) / "metrics.jsonl").read_text().splitlines()
    return [{k: v for k, v in json.loads(line).items() if k not in WALL_KEYS} for line in lines]


def assert_same(a, b, where="state"):
    if isinstance(a, dict):
        assert sorted(a) == sorted(b), where
        for k in a:
            assert_same(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same(x, y, f"{where}[{i}]")
    elif isinstance(a, torch.Tensor):
        assert torch.equal(a, b), where
    elif isinstance(a, np.ndarray):
        np.testing.assert_array_equal(a, b, err_msg=where)
    else:
        assert a == b or (a != a and b != b), f"{where}: {a!r} != {b!r}"


def final_state(run_dir: Path) -> tuple[dict, dict]:
    state, arrays = load_checkpoint(run_dir)
    state.pop("_dir")
    for key in ("wall_s", "metrics_bytes"):         # the machine's speed, and the log's length in bytes
        state["loop"].pop(key)
    return state, arrays


def test_learns_to_prefer_the_best_action(tmp_path):
    """Pure RL (no demonstrations): after 48 updates the greedy agent plays action 4 nearly always
    (it did for seeds 0, 1 and 2)."""
    cfg = tiny(demo_fraction=0.0, demo_fraction_final=0.0, steps=720, eval_every=720, updates_per_phase=2,
               phase_steps=12, checkpoint_every=720)
    summary = train(cfg, tmp_path / "run", progress=False)
    assert summary["updates"] >= 40
    ev = [r for r in metrics(tmp_path / "run") if r["kind"] == "eval"][-1]
    assert ev["agent"]["best_share"] >= 0.9, ev
    assert ev["agent"]["return"] > 2 * ev["random"]["return"]
    from policy.agent import load_agent
    from policy.train.debug_env import DebugEnv
    net, _ = load_agent(tmp_path / "run" / "agent.pt")
    obs, _ = DebugEnv().reset(seed=123)
    with torch.no_grad():
        q = net(torch.from_numpy(obs["view"])[None, None], torch.from_numpy(obs["position"])[None, None])[0][0, 0]
    assert int(q.argmax()) == 4 and float(q[4] - q.topk(2).values[1]) > 0.3


def test_best_is_chosen_by_the_figure_eval_score_names(tmp_path, monkeypatch):
    """``eval_score`` picks the ITB_t that chooses best.pt: the first minute by default, the whole
    check episode with "itb_t"; a name it does not know is refused."""
    from policy.train import loop
    from policy.train.evaluation import Validator
    summary = {"w_n=0": {"itb_t": 2e-3, "itb_t_1min": 5e-3}, "w_n=0.3": {"itb_t": 1e-3, "itb_t_1min": 3e-3}}
    assert Validator.score(summary) == pytest.approx(4e-3)
    assert Validator.score(summary, "itb_t") == pytest.approx(1.5e-3)
    assert Validator.score({"agent": {"return": 2.5}}, "itb_t") == 2.5          # the debug env's figure
    with pytest.raises(ValueError, match="eval_score must be one of"):
        tiny(eval_score="itb_t_5min")
    keys = []
    real = Validator.score
    monkeypatch.setattr(loop.Validator, "score", staticmethod(lambda s, key="itb_t_1min": (keys.append(key), real(s, key))[1]))
    train(tiny(steps=200, eval_every=100, eval_score="itb_t"), tmp_path / "run", progress=False)
    assert keys == ["itb_t"] * 2                       # each check scored by the configured figure


def test_resumed_run_continues_bit_exactly(tmp_path):
    """Stopped at 200 steps (in the middle of episodes; its closing validation is written after the
    last checkpoint, so the resumed run drops it and redoes it later) and resumed to 400."""
    whole, halves = tmp_path / "whole", tmp_path / "halves"
    train(tiny(eval_every=300), whole, progress=False)
    first = train(tiny(steps=200, eval_every=300), halves, progress=False)
    assert first["env_steps"] == 200 and first["updates"] > 0
    mid, _ = load_checkpoint(halves)
    assert any(a["ep"] is not None and len(a["ep"]["actions"]) > 0 for a in mid["actors"])   # mid-episode
    assert any(a["ep"] is not None and a["ep"]["demo"] for a in mid["actors"]) or \
        any(r.get("demo_episodes") for r in metrics(halves))                                  # demonstrations ran
    assert [r["env_steps"] for r in metrics(halves) if r["kind"] == "eval"] == [200]
    train(tiny(eval_every=300), halves, resume=True, progress=False)
    a_state, a_arrays = final_state(whole)
    b_state, b_arrays = final_state(halves)
    # the code of each sitting is recorded: one sitting against two, else the same
    assert [c["env_steps"] for c in a_state["loop"].pop("commits")] == [0]
    assert [c["env_steps"] for c in b_state["loop"].pop("commits")] == [0, 200]
    assert_same(a_state, b_state)
    assert_same(a_arrays, b_arrays, "replay")
    assert metrics(whole) == metrics(halves)
    assert [r["env_steps"] for r in metrics(whole) if r["kind"] == "eval"] == [300, 400]
    # every evaluated agent is kept; the dropped validation's snapshot stays, named by its step
    from policy.agent import load_agent
    kept = sorted(p.name for p in (whole / "snapshots").glob("*.pt"))
    assert kept == ["step_0000300.pt", "step_0000400.pt"]
    assert sorted(p.name for p in (halves / "snapshots").glob("*.pt")) == ["step_0000200.pt", *kept]
    for name in kept:
        a, b = load_agent(whole / "snapshots" / name)[0], load_agent(halves / "snapshots" / name)[0]
        assert all(torch.equal(x, y) for x, y in zip(a.state_dict().values(), b.state_dict().values())), name
    last = load_agent(whole / "agent.pt")[0].state_dict()
    assert all(torch.equal(x, last[k]) for k, x in load_agent(whole / "snapshots" / kept[-1])[0].state_dict().items())


def test_actors_in_a_worker_process_give_the_same_run(tmp_path):
    train(tiny(steps=200), tmp_path / "here", progress=False)
    train(tiny(steps=200, actor_procs=1), tmp_path / "worker", progress=False)
    a_state, a_arrays = final_state(tmp_path / "here")
    b_state, b_arrays = final_state(tmp_path / "worker")
    a_state["config"].pop("actor_procs"), b_state["config"].pop("actor_procs")
    assert_same(a_state, b_state)
    assert_same(a_arrays, b_arrays, "replay")
    assert metrics(tmp_path / "here") == metrics(tmp_path / "worker")


def test_cli_resumes_and_plots_a_run(tmp_path, capsys):
    from hil.cli import main
    run = tmp_path / "run"
    train(tiny(steps=100), run, progress=False)
    assert main(["train", "--resume", str(run), "--steps", "200", "--no-progress", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["env_steps"] == 200
    card = json.loads((run / "agent.json").read_text())
    assert card["platform"] == "A" and card["env_steps"] == 200 and card["network"] == "tiny"
    assert main(["train", "plot", str(run)]) == 0 and (run / "training.png").stat().st_size > 10_000
    assert main(["train", "--resume", str(run), "--network", "paper", "--no-progress"]) == 2
    assert "network: the checkpoint has 'tiny', this run asks for 'paper'" in capsys.readouterr().err
    assert main(["train", "--wn", "0"]) == 2                               # a new run needs --platform
    with pytest.raises(ValueError, match="already holds a training run"):
        train(tiny(), run, progress=False)
    shutil.rmtree(run / "checkpoint")
    assert main(["train", "--resume", str(run), "--no-progress"]) == 2    # nothing to resume
    assert "manifest.json: no such file" in capsys.readouterr().err


def cli_argv(cfg: TrainConfig, out: Path) -> list[str]:
    """``curiosity train`` arguments for a new run of ``cfg`` in ``out``: its options where it has
    them, ``--set`` for the other fields that differ from the defaults."""
    flags = {"platform": "--platform", "network": "--network", "n_actors": "--actors", "actor_procs": "--actor-procs",
             "steps": "--steps", "eval_every": "--eval-every", "checkpoint_every": "--checkpoint-every"}
    argv = ["train", "--no-progress", "--out", str(out), "--platform", cfg.platform]
    for field, value in cfg.to_dict().items():
        if value != getattr(TrainConfig(), field):
            argv += [flags[field], str(value)] if field in flags else ["--set", f"{field}={value}"]
    return argv


def test_cli_set_gives_the_run_any_config_field(tmp_path, capsys):
    """``--set FIELD=VALUE`` reaches TrainConfig: a CLI run given tiny()'s fields that way logs the
    same metrics as tiny() run through the API; a bad field, value or repeat is a usage error."""
    from hil.cli import main
    from policy.train.loop import read_run_config
    cfg = tiny(steps=100)
    argv = cli_argv(cfg, tmp_path / "cli")
    assert "--set" in argv and main(argv) == 0
    assert read_run_config(tmp_path / "cli") == cfg
    train(cfg, tmp_path / "api", progress=False)
    assert metrics(tmp_path / "cli") == metrics(tmp_path / "api")
    capsys.readouterr()
    for setting, message in (("updates_per_phase=two", "--set updates_per_phase= takes a int, got 'two'"),
                             ("no_such_field=1", "FIELD one of TrainConfig's"),
                             ("snapshots=maybe", "--set snapshots= takes a bool, got 'maybe'")):
        with pytest.raises(SystemExit) as exit_:                       # argparse's own usage error
            main(["train", "--platform", "A", "--set", setting])
        assert exit_.value.code == 2 and message in capsys.readouterr().err
    assert main(["train", "--platform", "A", "--steps", "5", "--set", "steps=6"]) == 2
    assert "--set steps= is given twice" in capsys.readouterr().err
    assert main(["train", "--platform", "A", "--set", "demo_fraction=1.5"]) == 2
    assert "demo_fraction must lie in [0, 1], got 1.5" in capsys.readouterr().err


def test_sigterm_stops_a_cli_run_at_a_checkpoint_it_resumes_from(tmp_path):
    """A run sent SIGTERM (kill, systemd) ends as after Ctrl-C: at the end of its phase, with a
    checkpoint, exit code 130, and its worker process gone without an error; resume goes on."""
    import os
    import signal
    import subprocess
    import sys
    import time
    from policy.train.loop import read_run_config
    run = tmp_path / "run"
    cfg = tiny(steps=1_000_000, actor_procs=1, checkpoint_every=1_000_000, log_every=20)
    argv = [sys.executable, "-c", "import sys; from hil.cli import main; sys.exit(main())", *cli_argv(cfg, run)]
    proc = subprocess.Popen(argv, cwd=Path(__file__).resolve().parents[3], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    log = run / "metrics.jsonl"
    deadline = time.monotonic() + 120
    while not (log.exists() and len(log.read_text().splitlines()) >= 3) and time.monotonic() < deadline:
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.2)
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "Fatal Python error" not in err, err
    state, _ = load_checkpoint(run)
    steps = state["loop"]["env_steps"]
    assert 0 < steps < cfg.steps and read_run_config(run) == cfg
    assert train(dataclasses.replace(cfg, steps=steps + 2 * cfg.n_actors * cfg.phase_steps), run, resume=True,
                 progress=False)["env_steps"] == steps + 2 * cfg.n_actors * cfg.phase_steps


def test_a_previous_action_run_resumes_bit_exactly_and_replays_the_actors_previous_actions(tmp_path):
    """``prev_action`` (the LSTM also sees the last action): the replay holds each entry's previous
    action, equal to the action stored one entry before wherever both lie in the same episode; a
    run stopped mid-way and resumed ends where an uninterrupted one does; the agent keeps the input."""
    whole, halves = tmp_path / "whole", tmp_path / "halves"
    train(tiny(steps=240, prev_action=True), whole, progress=False)
    train(tiny(steps=120, prev_action=True), halves, progress=False)
    train(tiny(steps=240, prev_action=True), halves, resume=True, progress=False)
    a_state, a_arrays = final_state(whole)
    b_state, b_arrays = final_state(halves)
    a_state["loop"].pop("commits"), b_state["loop"].pop("commits")
    assert_same(a_state, b_state)
    assert_same(a_arrays, b_arrays, "replay")
    prev, action = a_arrays["prev_action"], a_arrays["action"]
    valid, acted = a_arrays["valid"], a_arrays["acted"]
    follows = valid[:, 1:] & acted[:, :-1] & valid[:, :-1]
    assert follows.sum() > 100
    np.testing.assert_array_equal(prev[:, 1:][follows], action[:, :-1][follows])
    assert ((prev == -1) & valid).any() and (prev[~valid] == -1).all()
    from policy.agent import load_agent
    assert load_agent(whole / "agent.pt")[0].cfg.prev_action_input


def test_train_checks_reads_a_runs_validation_against_its_heuristic(tmp_path, capsys):
    """``curiosity train checks DIR``: every check and w_n a row, ITB_t as multiples of the
    baselines of the run's first check (the loop computes them once), the reward's objective."""
    from hil.cli import main
    fig = lambda itb_t, itb_1, clicks, p: {"itb_t": itb_t, "itb_t_1min": itb_1, "itb_u": 0.01, "clicks": clicks,
                                           "p_final": p}
    records = [{"kind": "train", "env_steps": 10},
               {"kind": "eval", "env_steps": 100, "updates": 8, "best": True, "w_n=0": fig(1e-3, 4e-3, 10, 0.5),
                "w_n=0.6": fig(2e-3, 1e-3, 20, 0.7), "heuristic": fig(2e-3, 2e-3, 40, 0.8),
                "random": fig(1e-3, 1e-3, 20, 0.4)},
               {"kind": "eval", "env_steps": 200, "updates": 16, "best": False, "w_n=0": fig(3e-3, 1e-3, 30, 0.9)}]
    run = tmp_path / "run"
    run.mkdir()
    (run / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
    assert main(["train", "checks", str(run), "--json"]) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [(r["env_steps"], r["w_n"]) for r in rows] == [(100, 0.0), (100, 0.6), (200, 0.0)]
    assert rows[0]["itb_t_vs_heuristic"] == 0.5 and rows[0]["itb_t_1min_vs_heuristic"] == 2.0
    assert rows[2]["itb_t_vs_heuristic"] == 1.5 and rows[2]["itb_t_vs_random"] == 3.0     # the first check's baselines
    assert rows[1]["objective"] == pytest.approx(5 * 0.7 - 0.5 * 0.6 * 20)
    assert main(["train", "checks", str(run)]) == 0
    table = capsys.readouterr().out.splitlines()
    assert len(table) == 4 and table[1].split()[3:5] == ["0.50x", "2.00x"] and table[1].endswith("*")
    (run / "metrics.jsonl").write_text(json.dumps(records[0]) + "\n")
    assert main(["train", "checks", str(run)]) == 2 and "no validation check yet" in capsys.readouterr().err
