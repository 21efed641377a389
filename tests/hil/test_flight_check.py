"""The flight check (``curiosity evaluate --flight``, hil.flight_check): the comparison by hand, the
resume plan, the errors, and one real short mission through the three real processes, its step
times checked against the log read with the ``mcap`` library's own reader."""
from __future__ import annotations

import json
import math
import random
from pathlib import Path

import numpy as np
import pytest

from hil.cli import main
from hil.flight_check import FlightCheckConfig, judge_mission, mission_identity, plan_missions, record_path
from hil.flight_compare import compare_row, flight_trace
from perception.trainee import TraineeConfig
from policy.evaluate import ROW_BY_KEY, AgentSet
from tests.policy.test_evaluate import _trace as _env    # (seed, p0, [(t_elapsed_s, ap, action)])
from tests.scripts import load_script


def _steps(p0, rows):
    """/policy/step messages: (action, t_i_s, t_model_s, t_elapsed_s, ap)."""
    return [{"index": i, "action": a, "t_i_s": ti, "t_model_s": tm, "t_elapsed_s": te, "ap": ap, "p0": p0}
            for i, (a, ti, tm, te, ap) in enumerate(rows)]


def test_the_comparison_matches_a_hand_computed_case():
    one = _steps(0.1, [(1, 1.5, 1.205, 1.5, 0.2), (2, 4.0, 3.6, 5.5, 0.3), (0, 0.5, 0.305, 6.0, 0.4)])
    random.Random(0).shuffle(one)                                  # read back in any order: sorted by index
    two = _steps(0.2, [(4, 3.0, 3.464, 3.0, 0.2), (1, 2.0, 1.205, 5.0, 0.5)])
    flights = [flight_trace(one, 7), flight_trace(two, 8)]
    env = {7: _env(7, 0.1, [(1.2, 0.25, 1), (1.5, 0.35, 0), (5.5, 0.45, 2)]),
           8: _env(8, 0.2, [(3.464, 0.3, 5), (4.669, 0.4, 1)]),
           9: _env(9, 0.0, [(0.5, 1.0, 0)])}                      # not flown: left out of the environment's side
    c = compare_row(flights, env, seconds=6.0)
    assert c["missions"] == 2 and c["scenes"] == [7, 8]
    # ITB_t over 6 s: flight (0.4 - 0.1)/6 and (0.5 - 0.2)/6; environment (0.45 - 0.1)/6 and (0.4 - 0.2)/6
    assert c["itb_t_all"]["flight"] == pytest.approx(0.05)
    assert c["itb_t_all"]["env"] == pytest.approx((0.35 / 6 + 0.2 / 6) / 2)
    assert c["itb_t_all"]["ratio"] == pytest.approx(0.05 / ((0.35 / 6 + 0.2 / 6) / 2))
    assert c["itb_t_1min"] == c["itb_t_all"]                       # a 6-s mission's first minute is all of it
    # P_telapsed per 1-s bin (the step at 6.0 s lies past the last bin); gap over bins 1, 3, 5
    nan = math.nan
    np.testing.assert_allclose(c["p_telapsed"]["flight"], [nan, 0.2, nan, 0.2, nan, (0.3 + 0.5) / 2])
    np.testing.assert_allclose(c["p_telapsed"]["env"], [nan, 0.3, nan, 0.3, 0.4, 0.45])
    assert c["p_telapsed"]["gap"] == pytest.approx((-0.1 - 0.1 - 0.05) / 3)
    # step times: the mean over every step of a kind, pooled over missions; the environment's from its elapsed times
    st = c["step_time_s"]
    assert (st["Motion"]["flight_steps"], st["Motion"]["env_steps"]) == (2, 2)
    assert st["Motion"]["flight_mean_s"] == pytest.approx(3.5) and st["Motion"]["env_mean_s"] == pytest.approx(3.732)
    assert st["Motion"]["flight_model_mean_s"] == pytest.approx(3.532)
    assert st["Request"]["flight_mean_s"] == pytest.approx(1.75) and st["Request"]["env_mean_s"] == pytest.approx(1.2025)
    assert st["Request"]["ratio"] == pytest.approx(1.75 / 1.2025)
    assert st["Don't Move"]["flight_mean_s"] == pytest.approx(0.5) and st["Don't Move"]["env_mean_s"] == pytest.approx(0.3)
    assert st["Don't Move"]["flight_over_model"] == pytest.approx(0.5 / 0.305)
    assert c["actions"]["flight"] == pytest.approx({"Motion": 0.4, "Don't Move": 0.2, "Request": 0.4})
    assert c["steps_per_mission"] == pytest.approx({"flight": 2.5, "env": 2.5, "ratio": 1.0})
    with pytest.raises(ValueError, match=r"no environment episode for the flown scenes \[8\]"):
        compare_row(flights, {7: env[7]}, seconds=6.0)


def test_the_parts_of_the_flights_step_times_are_averaged_per_kind_where_the_logs_have_them():
    from hil.flight_compare import FlightTrace
    rows = [(2, 4.0, 3.6, 4.0, 0.2), (3, 3.0, 2.6, 7.0, 0.3), (1, 1.5, 1.205, 8.5, 0.4)]
    parts = [(0.0, 0.1, 3.9), (0.2, 0.1, 2.7), (0.3, 0.0, 1.2)]
    steps = [{**s, "t_parts_s": dict(zip(("frame_wait", "decide", "act"), p))} for s, p in zip(_steps(0.1, rows), parts)]
    env = {7: _env(7, 0.1, [(3.6, 0.25, 2), (6.2, 0.35, 3), (7.4, 0.45, 1)])}
    flown = flight_trace(steps, 7)
    assert FlightTrace.from_json(json.loads(json.dumps(flown.to_json()))).t_parts_s == flown.t_parts_s
    st = compare_row([flown], env, seconds=8.0)["step_time_s"]
    assert st["Motion"]["parts_mean_s"] == pytest.approx({"frame_wait": 0.1, "decide": 0.1, "act": 3.3})
    assert st["Request"]["parts_mean_s"] == pytest.approx({"frame_wait": 0.3, "decide": 0.0, "act": 1.2})
    assert all(math.isnan(v) for v in st["Don't Move"]["parts_mean_s"].values())     # no stay flown
    old = flight_trace(_steps(0.1, rows), 7)                        # a log from before the parts
    assert old.t_parts_s is None and "t_parts_s" not in old.to_json()
    assert compare_row([flown, old], env | {7: env[7]}, seconds=8.0)["step_time_s"]["Motion"]["parts_mean_s"] is None


def test_a_mission_counts_only_when_flown_to_its_end():
    assert judge_mission(0, [], True, 12, 300.4, 300.0) is None
    assert "exited 1" in judge_mission(1, [], True, 12, 300.4, 300.0)
    assert "sitl" in judge_mission(0, ["sitl"], True, 12, 300.4, 300.0)
    assert "not closed" in judge_mission(0, [], False, 12, 300.4, 300.0)
    assert "no /policy/step" in judge_mission(0, [], True, 0, 0.0, 300.0)
    assert "ended early, at 120.0 of 300 s" in judge_mission(0, [], True, 12, 120.0, 300.0)


def test_the_plan_skips_only_missions_flown_with_the_same_configuration(tmp_path):
    cfg = FlightCheckConfig(out=tmp_path, scenes=2, seconds=30.0, speed=3.0)
    agents = AgentSet({}, [], [], {}, {}, "w1", "t1")
    rows = (ROW_BY_KEY["heuristic_A"], ROW_BY_KEY["heuristic_B"])

    def saved(row, seed, status="flown", **change):
        ident = mission_identity(ROW_BY_KEY[row], seed, 30.0, 3.0, 0.9, None, "w1", "t1") | change
        path = record_path(tmp_path, row, seed)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps({"config": ident, "status": status}))

    saved("heuristic_A", 0)                                  # kept
    saved("heuristic_A", 1, speed=6.0)                       # another speed: flown again
    saved("heuristic_B", 0, status="failed")                 # failed: flown again
    record_path(tmp_path, "heuristic_B", 1).write_text("{")  # unreadable: flown again
    saved("heuristic_A", 2)                                  # kept
    saved("heuristic_B", 2, trainee={**TraineeConfig().describe(), "ema_decay": 0.0})  # an earlier trainee: again
    records, todo = plan_missions(cfg, rows, (0, 1, 2), agents)
    assert list(records) == [("heuristic_A", 0), ("heuristic_A", 2)]
    assert [(r.key, s) for r, s, _ in todo] == [("heuristic_A", 1), ("heuristic_B", 0), ("heuristic_B", 1),
                                                ("heuristic_B", 2)]
    assert todo[0][2]["speed"] == 3.0


def _run(args, capsys) -> tuple[int, str, str]:
    rc = main(["evaluate", *args])
    got = capsys.readouterr()
    return rc, got.out, got.err


def test_errors_name_the_problem_and_a_missing_agent_is_named(tmp_path, capsys):
    out = str(tmp_path / "out")
    for args, says in ((["--rows", "agent_A_cond_wn0_on_A"], "cannot be flown"),
                       (["--rows", "agent_Z"], "unknown row 'agent_Z'"),
                       (["--jobs", "2"], "--jobs and --ray are not for it"),
                       (["--speed", "50"], "--speed must be in [0.5, 20]"),
                       (["--scenes", "0"], "--scenes must be in 1..")):
        rc, _, stderr = _run(["--flight", "--out", out, *args], capsys)
        assert rc == 2 and says in stderr, (args, stderr)
    rc, _, stderr = _run(["--speed", "3", "--out", out], capsys)
    assert rc == 2 and "use it with --flight" in stderr
    empty = tmp_path / "agents"
    empty.mkdir()
    rc, stdout, stderr = _run(["--flight", "--scenes", "1", "--rows", "agent_A_on_A", "--agents", str(empty),
                               "--out", out, "--seconds", "20"], capsys)
    assert rc == 0 and "agent_A_wn0.pt" in stderr and "agent_B_wn0.pt" not in stderr
    assert "| A | Agent A | not shipped |" in stdout and "0 missions flown now" in stdout
    assert not (tmp_path / "out" / "missions").exists()


def _mcap_steps(path: Path) -> list[dict]:
    from mcap.reader import make_reader
    with open(path, "rb") as f:                    # the mcap library's seeking reader, not logs.reader
        return [json.loads(m.data) for _, _, m in make_reader(f).iter_messages(topics=["/policy/step"])]


@pytest.mark.slow
def test_a_short_real_mission_is_flown_compared_and_not_flown_again(tmp_path, capsys):
    out = tmp_path / "flight"
    args = ["--flight", "--scenes", "1", "--rows", "heuristic_A", "--seconds", "20", "--speed", "6", "--out", str(out)]
    rc, stdout, stderr = _run(args, capsys)
    assert rc == 0, stdout[-2000:] + stderr[-3000:]
    assert "1 missions flown now (0 failed), 0 already on disk" in stdout
    for name in ("flight.md", "flight.json", "flight_p_telapsed.png", "flights/heuristic_A/scene_0.json",
                 "env/episodes/heuristic_A/scene_0.json"):
        assert (out / name).stat().st_size > 0, name
    assert (out / "flight_p_telapsed.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    mission = out / "missions" / "heuristic_A" / "scene_0"
    for name in ("daemon.log", "sitl.log", "operator-auto.log", "stats.json"):
        assert (mission / name).is_file(), name
    (log,) = mission.glob("mission-*.mcap")
    summary = json.loads((out / "flight.json").read_text())
    row = summary["rows"]["heuristic_A"]
    assert row["status"] == "ran" and (row["missions_flown"], row["failures"]) == (1, 0)
    assert summary["missions"][0]["record"] == "flights/heuristic_A/scene_0.json"
    md = (out / "flight.md").read_text()
    assert "| A | Heuristic w/ A's params | 1 | 0 |" in md and "| A | Heuristic w/ A's params | Motion |" in md

    # the flight's side of the comparison is what the log says
    steps = sorted(_mcap_steps(log), key=lambda s: s["index"])
    assert steps[-1]["t_elapsed_s"] >= 20.0
    c = row["comparison"]
    kinds = {"Motion": (2, 3, 4, 5), "Don't Move": (0,), "Request": (1,)}
    for kind, actions in kinds.items():
        t = [s["t_i_s"] for s in steps if s["action"] in actions]
        assert c["step_time_s"][kind]["flight_steps"] == len(t)
        if t:
            assert c["step_time_s"][kind]["flight_mean_s"] == pytest.approx(sum(t) / len(t), rel=1e-12)
    assert sum(c["step_time_s"][k]["flight_steps"] for k in kinds) == len(steps)
    for kind in kinds:                       # the parts of a kind's mean add up to it (the daemon logs them)
        t = c["step_time_s"][kind]
        if t["flight_steps"]:
            assert sum(t["parts_mean_s"].values()) == pytest.approx(t["flight_mean_s"], abs=1e-9)
    assert "### Where the flight's step time went" in md
    ap_end = [s["ap"] for s in steps if s["t_elapsed_s"] <= 20.0][-1]
    assert c["itb_t_all"]["flight"] == pytest.approx((ap_end - steps[0]["p0"]) / 20.0, rel=1e-12)
    env = json.loads((out / "env/episodes/heuristic_A/scene_0.json").read_text())["trace"]
    t_env = np.diff(env["t_elapsed_s"], prepend=0.0)
    motion = [t for t, a in zip(t_env, env["action"]) if a >= 2]
    assert c["step_time_s"]["Motion"]["env_mean_s"] == pytest.approx(np.mean(motion))

    # the gap page: the real mission's actions replayed in the environment, which still plays its episode
    gap = json.loads((out / "gap.json").read_text())["rows"]["heuristic_A"]
    assert "where the flight parts from the environment" in stdout and (out / "gap.md").is_file()
    moves = [(s["t_i_s"] - s["t_model_s"]) for s in steps if s["action"] >= 2]
    assert gap["step_extra_s"]["Motion"] == pytest.approx(float(np.mean(moves)) if moves else 0.0, abs=1e-9)
    assert gap["all"]["itb_t"]["flight"] == pytest.approx(c["itb_t_all"]["flight"])
    assert gap["all"]["itb_t"]["env"] == pytest.approx(c["itb_t_all"]["env"])

    # scripts/capture_offset.py on the real log: every step after the first, taken near its grid point
    got = load_script("capture_offset").offsets(str(log))
    assert len(got) == len(steps) - 1 and all(0.0 <= d < 3.0 for d, _ in got)
    assert [a for _, a in got] == [s["action"] for s in steps[:-1]]
    # scripts/flight_tracker_iou.py: its IoU by hand, and one value per decision that tracked, from the real log
    tracker = load_script("flight_tracker_iou")
    assert tracker.iou([0, 0, 2, 2], [1, 1, 3, 3]) == pytest.approx(1 / 7) and tracker.iou([0, 0, 1, 1], None) == 0.0
    assert tracker.iou([0, 0, 2, 2], [0, 0, 2, 2]) == 1.0 and tracker.iou([0, 0, 1, 1], [np.nan] * 4) == 0.0
    ious = tracker.flight_ious(str(log))
    assert 0 < len(ious) <= len(steps) and all(0.0 <= v <= 1.0 for v in ious)
    # scripts/flight_replica.py: the daemon's rounds made again from the log give its logged AP exactly
    replica = load_script("flight_replica").replicate(str(log), "A", 0, 25)
    assert replica["rounds"] > 0 and replica["max_abs_diff_logged"] == 0.0
    assert len(replica["ap"]["env"]) == replica["rounds"] and len(replica["box_iou"]) == replica["rounds"]

    # a rerun finds the mission on disk and flies nothing
    log_mtime = log.stat().st_mtime_ns
    rc, stdout, _ = _run(args, capsys)
    assert rc == 0 and "0 missions flown now (0 failed), 1 already on disk" in stdout
    assert (out / "flight.md").read_text() == md and log.stat().st_mtime_ns == log_mtime


def test_a_capped_agents_missions_are_flown_again_and_an_uncapped_ones_kept():
    row = ROW_BY_KEY["agent_A_on_A"]
    plain = mission_identity(row, 0, 30.0, 3.0, 0.9, "sha", "w1", "t1", 0.0)
    assert "agent_max_stays" not in plain and plain == mission_identity(row, 0, 30.0, 3.0, 0.9, "sha", "w1", "t1", 0.0, 0)
    assert mission_identity(row, 0, 30.0, 3.0, 0.9, "sha", "w1", "t1", 0.0, 10)["agent_max_stays"] == 10
