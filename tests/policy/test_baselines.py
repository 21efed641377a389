"""The baselines see only the observation; the heuristic's rules on hand-made observations."""
import numpy as np

from flight.timing import FORWARD, LEFT, REQUEST, STAY
from policy.baselines import HeuristicConfig, HeuristicPolicy, RandomPolicy, make_policy


def obs(tracked=False, conf=0.0, r_frac=1.0):
    view = np.zeros((84, 84, 5), np.uint8)
    if tracked:
        view[30:50, 30:50, 3] = 255
        view[32:48, 32:48, 4] = int(255 * conf)
    return {"view": view, "position": np.array([0.0, r_frac], np.float32)}


def test_random_is_uniform_and_seeded():
    a = [RandomPolicy(3)(obs()) for _ in range(1)]
    p, q = RandomPolicy(3), RandomPolicy(3)
    seq = [p(obs()) for _ in range(600)]
    assert seq == [q(obs()) for _ in range(600)] and a[0] == seq[0]
    counts = np.bincount(seq, minlength=6)
    assert counts.min() > 60


def test_heuristic_rules():
    h = HeuristicPolicy(HeuristicConfig(confident=0.6, max_stays=2, orbit_steps=2, refresh_moves=2))
    assert h(obs()) == REQUEST                      # not tracking: ask
    assert h(obs()) == LEFT                         # the ask gave nothing to track: move, don't ask again
    assert h(obs()) == REQUEST
    assert h(obs(True, 0.1)) == STAY                # tracking, not confident: train here
    assert h(obs(True, 0.1)) == STAY
    assert h(obs(True, 0.1)) == LEFT                # max_stays reached: move on (training in transit)
    assert h(obs(True, 0.9, r_frac=0.83)) == FORWARD  # confident: move; every third move is radial, inward
    assert h(obs(True, 0.9, r_frac=0.83)) == REQUEST  # refresh_moves since the last box: ask again
    assert h(obs(True, 0.1, r_frac=0.17)) == STAY
    assert make_policy("heuristic", refresh_moves=5).cfg.refresh_moves == 5


def test_platform_settings():
    b = make_policy("heuristic", platform="B").cfg
    assert (b.refresh_moves, b.max_stays) == (2, 1)          # chosen on validation scenes
    assert make_policy("heuristic", platform="A").cfg == HeuristicConfig.for_platform("A")
    assert (HeuristicConfig.for_platform("A").refresh_moves, HeuristicConfig.for_platform("A").max_stays) == (2, 3)
    import pytest
    with pytest.raises(ValueError, match="platform 'C'"):
        make_policy("heuristic", platform="C")


def test_the_priced_heuristic_spaces_its_refresh_by_w_n():
    import pytest
    assert [HeuristicConfig.priced("A", w).refresh_moves for w in (0.0, 0.1, 0.3, 0.45, 0.6, 1.0)] == [2, 3, 6, 8, 10, 15]
    assert HeuristicConfig.priced("A", 0.0) == HeuristicConfig.for_platform("A")      # w_n 0: the heuristic itself
    assert HeuristicConfig.priced("B", 0.3).max_stays == 1                              # the rest stays B's
    for bad in (-0.1, 1.5, float("nan")):
        with pytest.raises(ValueError, match="w_n must lie in"):
            HeuristicConfig.priced("A", bad)


def test_make_policy_prices_the_heuristic_at_its_w_n():
    assert make_policy("priced", platform="A", w_n=0.3).cfg == HeuristicConfig.priced("A", 0.3)
    assert make_policy("priced", platform="B").cfg == HeuristicConfig.for_platform("B")       # no w_n: 0
    assert make_policy("priced", platform="A", w_n=0.6, max_stays=0).cfg.max_stays == 0


def test_the_stepping_heuristic_is_the_platform_s_with_a_radial_step_every_third_move():
    import dataclasses
    from flight.timing import BACKWARD, FORWARD
    for platform in ("A", "B"):
        stepping = make_policy("stepping", platform=platform)
        assert stepping.cfg == dataclasses.replace(HeuristicConfig.for_platform(platform), orbit_steps=2)
        moves = [stepping._move(np.array([0.0, 0.5])) for _ in range(9)]
        assert [i for i, m in enumerate(moves) if m in (FORWARD, BACKWARD)] == [2, 5, 8]
    assert make_policy("stepping", platform="A", orbit_steps=3).cfg.orbit_steps == 3      # settings still override
