"""The flight gap (hil.flight_gap): its pure split, pinned by hand, and its replays against the real
environment (evaluation mode, short episodes on the first evaluation scene). The "flight" of the
end-to-end test is made from an environment episode with longer steps, since a SITL mission takes
minutes; the missions themselves are tests/hil/test_flight_check.py's."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from flight.timing import LEFT, REQUEST, STAY
from hil.flight_compare import FlightTrace
from hil.flight_gap import (FACTORS, TRACES, extra_tuple, gap_row, replay, retimed, run_flight_gap, same_episode,
                            step_extras, with_step_extras)
from policy.metrics import Trace
from tests.policy.test_evaluate import _trace      # (seed, p0, [(t_elapsed_s, ap, action)])


def test_the_extras_are_the_flights_mean_excess_per_kind_and_never_negative_in_the_env():
    f1 = FlightTrace(_trace(0, 0.1, [(1, .2, LEFT), (2, .2, STAY), (3, .3, REQUEST)]), [3.0, 0.5, 1.5], [2.7, 0.3, 1.2])
    f2 = FlightTrace(_trace(1, 0.1, [(1, .2, LEFT)]), [2.4], [2.5])
    x = step_extras([f1, f2])
    assert x["Motion"] == pytest.approx((0.3 - 0.1) / 2) and x["Don't Move"] == pytest.approx(0.2)
    assert x["Request"] == pytest.approx(0.3)
    assert step_extras([f2])["Request"] == 0.0                               # no request flown
    assert extra_tuple({"Motion": -0.1, "Don't Move": 0.2, "Request": 0.3}) == (0.0, 0.2, 0.3)


def test_the_factors_multiply_to_flight_over_env_and_an_uncovered_window_is_left_out():
    def tr(ap60, ap300, last=300.0):
        return _trace(7, 0.1, [(30.0, ap60, LEFT), (last, ap300, STAY)])
    traces = {"env": [tr(0.5, 0.8)], "timed": [tr(0.4, 0.8)], "replay_model": [tr(0.45, 0.7, last=250.0)],
              "replay": [tr(0.3, 0.7)], "flight": [tr(0.25, 0.72)]}
    g = gap_row(traces, 300.0)
    m, f = g["1min"]["itb_t"], g["1min"]["factors"]
    assert m["env"] == pytest.approx(0.4 / 60) and m["flight"] == pytest.approx(0.15 / 60)
    assert f["timing"] == pytest.approx(0.3 / 0.4) and f["actions"] == pytest.approx(0.2 / 0.3)
    assert f["perception"] == pytest.approx(0.15 / 0.2)
    assert f["timing"] * f["actions"] * f["perception"] == pytest.approx(f["total"])
    assert f["actions_at_model_time"] == pytest.approx(0.35 / 0.4)
    assert g["all"]["itb_t"]["replay_model"] is None                        # its steps end at 250 s
    assert g["1min"]["per_scene"]["timed"] == [pytest.approx(0.3 / 60)]
    assert g["all"]["factors"]["actions_at_model_time"] is None and g["all"]["factors"]["perception"] is not None
    assert set(FACTORS) >= {"timing", "actions", "perception", "total"} and len(TRACES) == 5
    with pytest.raises(ValueError, match="same scenes"):
        gap_row({**traces, "flight": [_trace(8, 0.1, [(1.0, 0.2, LEFT)])]}, 300.0)
    with pytest.raises(ValueError, match="needs the traces"):
        gap_row({k: v for k, v in traces.items() if k != "timed"}, 300.0)


def test_retiming_keeps_the_steps_and_an_extra_ends_the_episode_where_the_env_would():
    tr = _trace(3, 0.1, [(2.0, .2, LEFT), (2.5, .3, STAY), (4.0, .4, REQUEST), (6.0, .5, LEFT)])
    np.testing.assert_allclose(with_step_extras(tr, (0.5, 0.1, 0.2), 100.0).t_elapsed_s, [2.5, 3.1, 4.8, 7.3])
    cut = with_step_extras(tr, (0.5, 0.1, 0.2), 4.8)          # the step that reaches 4.8 s is the last
    assert cut.ap == [.2, .3, .4] and cut.action == [LEFT, STAY, REQUEST]
    assert with_step_extras(tr, (0.0, 0.0, 0.0), 100.0).t_elapsed_s == pytest.approx(tr.t_elapsed_s)
    with pytest.raises(ValueError, match="elapsed times"):
        retimed(tr, [1.0, 2.0])


# ------------------------------------------------------------------------- the real environment

def _env(seconds, extra=(0.0, 0.0, 0.0), platform="A"):
    from policy.env import CuriosityEnv, EnvConfig
    return CuriosityEnv(EnvConfig(platform=platform, mode="eval", eval_seconds=seconds, eval_seeds=(0,),
                                  step_extra_s=extra, prefetch=False, memory_scenes=1))


def _episode(env):
    from policy.baselines import make_policy
    from policy.rollout import run_episode
    return run_episode(env, make_policy("heuristic", platform=env.cfg.platform), 0)


@pytest.fixture(scope="module")
def plain_episode():
    env = _env(40.0)
    try:
        yield _episode(env)
    finally:
        env.close()


def test_a_retimed_episode_is_the_one_the_env_plays_with_the_extras(plain_episode):
    extra = (0.31, 0.07, 0.23)
    env = _env(30.0, extra)
    try:
        timed = _episode(env)
    finally:
        env.close()
    mine = with_step_extras(plain_episode, extra, 30.0)
    assert (mine.action, mine.ap, mine.p0) == (timed.action, timed.ap, timed.p0)
    np.testing.assert_allclose(mine.t_elapsed_s, timed.t_elapsed_s, rtol=0, atol=1e-9)
    assert timed.t_elapsed_s[-1] >= 30.0 > timed.t_elapsed_s[-2]


def test_a_replay_of_an_episodes_own_actions_is_that_episode_bit_for_bit(plain_episode):
    steps = np.diff(plain_episode.t_elapsed_s, prepend=0.0)
    flight = FlightTrace(retimed(plain_episode, np.cumsum(steps + 0.1)), list(steps + 0.1), list(steps))
    env = _env(4000.0)
    seen = []
    try:
        model, flown = replay(env, flight, each_step=lambda e, info: seen.append((e.steps, info["ap"])))
    finally:
        env.close()
    assert same_episode(model, plain_episode)
    assert seen == [(i + 1, ap) for i, ap in enumerate(plain_episode.ap)]     # after every step, in order
    assert flown.ap == plain_episode.ap and flown.t_elapsed_s == flight.trace.t_elapsed_s
    short = _env(5.0)
    try:
        with pytest.raises(ValueError, match="ended the replay"):
            replay(short, flight)
    finally:
        short.close()


def test_the_gap_of_a_folder_splits_a_slower_flight_and_refuses_stale_episodes(tmp_path, plain_episode, capsys):
    """A flight check's folder with one row on one scene: the environment's episode (run as the flight
    check runs it) and a "flight" that is that episode with every move 0.4 s longer. Then the
    flight's actions replayed in the environment are the flight, so perception is exactly 1; timing
    carries the rest, and actions are 1 in the first minute (the same steps at the same times)."""
    from hil.cli import main
    from hil.flight_check import record_path
    from policy.evaluate import ROW_BY_KEY, load_agents, run_env_episodes

    out, seconds = tmp_path / "check", 40.0
    run_env_episodes(out / "env", [ROW_BY_KEY["heuristic_A"]], (0,), seconds, load_agents("policy/checkpoints"),
                     jobs=1, progress=False)
    env_trace = Trace.from_json(json.loads((out / "env/episodes/heuristic_A/scene_0.json").read_text())["trace"])
    assert same_episode(env_trace, plain_episode)        # the flight check's own run of it is the same episode
    model = np.diff(env_trace.t_elapsed_s, prepend=0.0)
    flown = model + np.array([0.4 if a not in (STAY, REQUEST) else 0.0 for a in env_trace.action])
    flight = FlightTrace(retimed(env_trace, np.cumsum(flown)), list(flown), list(model))
    rec = record_path(out, "heuristic_A", 0)
    rec.parent.mkdir(parents=True)
    rec.write_text(json.dumps({"config": {}, "status": "flown", "flight": flight.to_json()}))
    (out / "flight.json").write_text(json.dumps({"seeds": [0], "seconds": seconds, "speed": 3.0,
                                                 "rows": {"heuristic_A": {"status": "ran"}}}))
    g = run_flight_gap(out, evaluation=None, progress=False)["rows"]["heuristic_A"]
    assert g["step_extra_s"]["Motion"] == pytest.approx(0.4) and g["step_extra_s"]["Request"] == pytest.approx(0.0)
    f = g["1min"]["factors"]
    assert f["perception"] == 1.0 and f["actions"] == pytest.approx(1.0)
    assert f["timing"] == pytest.approx(f["total"])
    assert g["1min"]["itb_t"]["env"] == pytest.approx(env_trace.itb_t(40.0))
    md = (out / "gap.md").read_text()
    assert "Heuristic w/ A's params" in md and (out / "gap.json").exists()
    assert f"| A | Heuristic w/ A's params | 0 | first min | {1e3 * env_trace.itb_t(40.0):.2f} |" in md

    # through the command: the same page printed
    assert main(["evaluate", "--flight", "--gap", "--out", str(out)]) == 0
    assert "timing" in capsys.readouterr().out

    # an environment episode on disk that today's code would not play is refused, naming what to do
    path = out / "env/episodes/heuristic_A/scene_0.json"
    saved = json.loads(path.read_text())
    changed = {**saved, "trace": {**saved["trace"], "ap": [saved["trace"]["ap"][0] + 0.01] + saved["trace"]["ap"][1:]}}
    path.write_text(json.dumps(changed))                     # its identity kept, its trace not the env's
    with pytest.raises(ValueError, match="bit for bit"):
        run_flight_gap(out, evaluation=None, progress=False)
    saved["config"]["trainee_sha256"] = "0" * 64
    path.write_text(json.dumps(saved))
    with pytest.raises(ValueError, match="curiosity evaluate --flight"):
        run_flight_gap(out, evaluation=None, progress=False)
    assert main(["evaluate", "--gap"]) == 2
    assert math.isfinite(g["all"]["itb_t"]["flight"])
