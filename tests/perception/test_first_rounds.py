"""The trainee's first rounds on real scenes (issue #9): AP must rise from the first click, not fall.

With plain Adam at the full rate (``warmup_rounds=0``) the first round lowered AP over the 180
views by 0.12–0.14 on both scenes below, and with the negatives at full weight (``neg_weight=1``)
the first ten rounds still fell 0.06–0.09 below P_0; either change alone turns this test red.
Both are validation scenes (never evaluation ones).
"""
from __future__ import annotations

import numpy as np
import pytest

from perception import study
from perception.trainee import Trainee, TraineeConfig

SEEDS = (10_003, 10_007)
TARGET_DIP = 0.02
"""Issue #9's target for the median dip (bench trainee's ``early_dip_median``), held here per scene."""


@pytest.fixture(scope="module")
def scenes() -> list[study.SceneData]:
    return list(study.load_scenes(SEEDS, progress=False))


def test_the_first_ten_oracle_rounds_do_not_fall_below_p0_and_then_rise(scenes):
    trainee = Trainee(TraineeConfig(blas_threads=1))
    for scene in scenes:
        cache = trainee.prepare_views(scene.rgb)
        aps = study.ap_at(trainee, cache, scene, study.oracle_schedule(scene, 10, 0), np.arange(11))
        p0 = aps[0]
        assert study.early_dip(aps[1:], p0) <= TARGET_DIP, (scene.seed, np.round(aps, 3))
        assert aps[10] >= p0 + 0.1, (scene.seed, np.round(aps, 3))


def test_early_dip_is_p0_minus_the_lowest_ap_or_zero():
    assert study.early_dip(np.array([0.3, 0.1, 0.4]), 0.25) == pytest.approx(0.15)
    assert study.early_dip(np.array([0.3, 0.5]), 0.25) == 0.0


def test_ap_at_gives_the_curve_at_the_asked_rounds(scenes):
    trainee = Trainee(TraineeConfig(blas_threads=1))
    scene = scenes[0]
    cache = trainee.prepare_views(scene.rgb)
    schedule = study.oracle_schedule(scene, 20, 0)
    curve = study.ap_curve(trainee, cache, scene, schedule, 10)
    np.testing.assert_array_equal(study.ap_at(trainee, cache, scene, schedule, [20, 0, 10]), curve[[2, 0, 1]])
    with pytest.raises(ValueError, match="at_rounds"):
        study.ap_at(trainee, cache, scene, schedule, [21])
